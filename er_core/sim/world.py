"""The synthetic world: a frame-free event-camera simulator of long-range drones under
active scanning, one window at a time.

Usage::

    from er_core.sim import SyntheticWorld
    world = SyntheticWorld("default", seed=0)      # scenario name/path/config, camera, rng
    world.reset(seed=1)                            # same seed -> same events, bit for bit
    world.command(yaw_rad, pitch_rad)              # gimbal target (optional rate cap)
    step = world.step()                            # one window (scenario.window_us)
    # step.events: (n,) EVENTS_DTYPE, sorted, t in [t0, t0 + window)
    # step.poses:  PoseTrack of the gimbal *feedback* (encoder noise) at feedback_hz, t0..t1;
    #              step.feedback_t_us / step.feedback_rad: the same samples as yaw, pitch
    # step.truth:  Truth, the drones at the window's midpoint (bearing, range, in view)
    # step.record: WindowRecord: labels (LABELS_DTYPE, one row per object), true angles,
    #              event counts per source (types in er_core.sim.types)

Per window, the stages of ``step`` in order (each draws from the episode's streams in this
order, so reordering them changes every seeded result):

1. **gimbal motion** (``_gimbal_motion``): the gimbal model integrates toward its command;
   the true joint angles at the feedback instants drive the events, the noisy feedback
   becomes the returned pose track. If the camera moved, the window is cut into the
   coarsest power-of-two pieces (down to ``substep_us``) over which the motion is linear
   within a quarter pixel and turns by at most 1 deg (``SyntheticWorld.substeps``); in a
   dwell it is one piece;
2. **scene edges** (``_scene_events``, only the clouds in a dwell): per piece and edge (the
   site's segments, the sky gradient, cloud outlines) the expected count is ``swept area
   [px^2] x |dL| / C_lo`` and a Poisson count is drawn; then positions and times are
   sampled over the swept parallelogram (``edges.edge_events_kernel``), thinned by the
   per-pixel thresholds;
3. **object views** (``_spawn_insects``, ``_object_views``): every object's image track,
   apparent size and contrast, and its pulse trains (propellers, wing beats, flutter);
4. **object events** (``_object_events``): the outlines (ellipses,
   ``edges.silhouette_kernel``), then the pulse trains (``pulses.pulse_passes`` then
   ``pulses.pulse_kernel``);
5. **noise** (``_noise_events``): background activity and hot pixels;
6. **emission** (``_emit``): one sort of the packed events (a counting sort on integer
   microseconds above ~W/8 events, ``np.sort`` below; ties in a deterministic order), the
   pixels' dead time, the optional rate controller last;
7. **truth** (``_record``, ``truth_at``): the window's record and the drones at the
   window's midpoint (labels and truth are built on first access).

Randomness: one ``np.random.Generator`` per episode (``reset(seed)``), split by ``spawn``
into the gimbal's, the objects' (one child each), the insects' and the event stream's; the
fixed pattern of the sensor and the site layout have their own seeds in the scenario, so
hot pixels and buildings stay put across episodes. Random targets come from a
:class:`~er_core.sim.generator.DroneGenerator`; drones added at reset (``extra_targets``,
the env's intruders) may bring their own stream.

Design notes. Counts first and timestamps second keeps the cost proportional to the
events produced, never to the pixel count: a dwell costs the noise events plus a few
hundred per target. The price is the model: a pixel's multiple events per crossing are not
clustered (each event is an independent sample of the swept band; the dead time thins
them), and object edges are ellipses. Everything is in world bearings, so a static edge
lands at a fixed bearing when an event is rotated back with the (true) pose; the returned
pose track differs from the truth only by encoder noise (~0.1 px).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from functools import partial
from pathlib import Path

import numpy as np

from er_core.camera import (
    EVK4_HEIGHT,
    EVK4_PIXEL_UM,
    EVK4_WIDTH,
    CameraModel,
    pinhole_normalised,
    pinhole_pixels,
)
from er_core.events import EVENTS_DTYPE
from er_core.io.labels import LABELS_DTYPE
from er_core.pose import PoseTrack, bearing_of, gimbal_quat_xyzw, gimbal_R_WC, ray_of_bearing
from er_core.sim.config import CameraSection, ScenarioConfig, TargetConfig, load_scenario
from er_core.sim.edges import (
    TRIANGLE,
    edge_events_kernel,
    edge_jobs,
    silhouette_jobs,
    silhouette_kernel,
    swept_outline,
)
from er_core.sim.generator import DroneGenerator
from er_core.sim.gimbal import GimbalModel
from er_core.sim.movers import DISTRACTORS, Drone, Insect, Trains, WorldObject
from er_core.sim.pulses import pulse_kernel, pulse_passes
from er_core.sim.readout import counting_sort, refractory_pack_kernel
from er_core.sim.scene import Scene, Segments
from er_core.sim.sensor import SensorModel, lighting, rate_limit
from er_core.sim.types import Truth, WindowRecord, WorldStep

_MAX_SUBSTEP_RAD = math.radians(1.0)  # largest rotation per linear sub-step


def camera_for(cfg: CameraSection) -> CameraModel:
    """EVK4 HD behind ``focal_mm``; ``binning`` 2 gives 640x360 with the same field of view."""
    b = cfg.binning
    f = cfg.focal_mm * 1e3 / EVK4_PIXEL_UM / b
    w, h = EVK4_WIDTH // b, EVK4_HEIGHT // b
    return CameraModel(w, h, [[f, 0, (w - 1) / 2], [0, f, (h - 1) / 2], [0, 0, 1]])


def linear_substeps(true_rad: np.ndarray, min_stride: int, tol_rad: float) -> np.ndarray:
    """Sub-step boundaries of a moving window (indices into its feedback instants): the
    coarsest power-of-two split over which the true angles deviate from linear by <=
    ``tol_rad`` and turn by <= ``_MAX_SUBSTEP_RAD`` (keeps the perspective error of linear
    image motion small), in pieces of at least ``min_stride`` feedback samples.

    Args:
        true_rad: (n + 1, 2) true yaw, pitch at the feedback instants [rad].
        min_stride: the finest piece [feedback samples].
        tol_rad: the largest deviation from linear motion [rad].
    """
    n = true_rad.shape[0] - 1
    stride = n
    grid = np.arange(n + 1)
    while stride > max(1, min_stride):
        idx = np.unique(np.r_[np.arange(0, n + 1, stride), n])
        a = true_rad[idx]
        if np.abs(np.diff(a, axis=0)).max() <= _MAX_SUBSTEP_RAD:
            err = max(np.abs(np.interp(grid, idx, a[:, i]) - true_rad[:, i]).max() for i in (0, 1))
            if err <= tol_rad:
                return idx
        stride //= 2
    return np.unique(np.r_[np.arange(0, n + 1, max(1, min_stride)), n])


class _Buffer:
    """Growable buffer of one window's unsorted packed events (``readout.pack``)."""

    def __init__(self, n: int) -> None:
        self.keys = np.empty(n, np.uint64)
        self.n = 0

    def reserve(self, k: int) -> np.ndarray:
        """A view of ``k`` free slots (call ``commit`` with how many were filled)."""
        need = self.n + k
        if need > self.keys.size:
            new = np.empty(max(need, 2 * self.keys.size), np.uint64)
            new[: self.n] = self.keys[: self.n]
            self.keys = new
        return self.keys[self.n : need]

    def commit(self, m: int) -> None:
        self.n += m


@dataclass(frozen=True)
class GimbalMotion:
    """The gimbal over one window ``[t0_us, t1_us]``: stage 1 of ``SyntheticWorld.step``."""

    t0_us: int
    t1_us: int
    t_fb_us: np.ndarray  # (k + 1,) int64 feedback instants t0_us..t1_us
    true_rad: np.ndarray  # (k + 1, 2) true yaw, pitch there (they drive the events)
    feedback_rad: np.ndarray  # (k + 1, 2) encoder readings (the returned pose track)
    moving: bool  # the camera turned during the window
    t_sub_us: np.ndarray  # (K + 1,) int64 linear sub-step boundaries
    t_rel_us: np.ndarray  # (K + 1,) int64 the same, from t0_us
    ang_rad: np.ndarray  # (K + 1, 2) true yaw, pitch at the boundaries
    R_WC: np.ndarray  # (K + 1, 3, 3) camera-to-world rotations at the boundaries

    @property
    def window_us(self) -> int:
        return self.t1_us - self.t0_us

    def reference_angles(self) -> tuple[int, float, float]:
        """The window's reference time (its midpoint) [us] and the true yaw, pitch of the
        first feedback instant at or after it [rad]."""
        t_mid = (self.t0_us + self.t1_us) // 2
        j = int(np.searchsorted(self.t_fb_us, t_mid))
        yaw, pitch = self.true_rad[min(j, len(self.t_fb_us) - 1)]
        return t_mid, yaw, pitch


@dataclass(frozen=True)
class ObjectViews:
    """Every object as the camera sees it in one window (struct of arrays, one row per
    object in ``SyntheticWorld.objects`` order): stage 3 of ``SyntheticWorld.step``."""

    centre_px: np.ndarray  # (n, K + 1, 2) at the sub-step boundaries [px]
    axes_px: np.ndarray  # (n, 2) silhouette semi-axes incl. blur [px]
    dL: np.ndarray  # (n,) log contrast of the silhouette step [log_e], >= 0
    dark: np.ndarray  # (n,) bool, darker than the background
    range_m: np.ndarray  # (n,) [m] (image-plane objects: 2 m)
    in_front: np.ndarray  # (n,) bool, in front of the camera all window
    trains: list[tuple[int, Trains]]  # (object index, its pulse trains this window)
    world_idx: list[int]  # objects with world positions (not image-plane)
    P_world_m: np.ndarray | None  # (len(world_idx), K + 1, 3) their positions [m]


class SyntheticWorld:
    """Scene + targets + distractors + sensor + gimbal; steps one window at a time.

    Args:
        scenario: a :class:`ScenarioConfig`, or a scenario name / YAML path.
        camera: the camera (default: from ``scenario.camera``).
        rng: a Generator, or a seed; :meth:`reset` without a seed draws child streams of it.
        seed: the first episode's seed (see :meth:`reset`).
        generator: draws the random targets of every episode (default: from
            ``scenario.random_targets``).

    Attributes:
        substeps: ``substeps(true_rad, min_stride) -> idx``, the linear sub-steps of a moving
            window (:func:`linear_substeps` within a quarter pixel); assign another to force
            a split (``bench/clutter_spectrum.py``). Kept across :meth:`reset`.
    """

    def __init__(
        self,
        scenario: ScenarioConfig | str | Path = "default",
        camera: CameraModel | None = None,
        rng: np.random.Generator | int | None = None,
        *,
        seed: int | None = None,
        generator: DroneGenerator | None = None,
    ) -> None:
        self.cfg = scenario if isinstance(scenario, ScenarioConfig) else load_scenario(scenario)
        self.camera = camera if camera is not None else camera_for(self.cfg.camera)
        if self.camera.has_distortion:
            raise ValueError("the synthetic world projects with a pinhole model: no distortion")
        self.generator = generator or DroneGenerator.from_config(
            self.cfg.random_targets, manoeuvres=True
        )
        self.light = lighting(self.cfg.lighting)
        self.sensor = SensorModel(self.cfg.sensor, self.camera, self.light)
        self.scene = Scene(self.cfg.scene, self.light.contrast_scale)
        self.substeps = partial(linear_substeps, tol_rad=0.25 * self.camera.ifov_rad)
        self._root = rng if isinstance(rng, np.random.Generator) else np.random.default_rng(rng)
        self._hfov, self._vfov = self.camera.hfov_rad, self.camera.vfov_rad
        K = self.camera.K
        self._fx, self._fy, self._s, self._cx, self._cy = (
            K[0, 0],
            K[1, 1],
            K[0, 1],
            K[0, 2],
            K[1, 2],
        )
        self._k = {
            "contrast_scale": self.light.contrast_scale,
            "bandwidth_gain": self.light.bandwidth_gain,
            "visibility_m": self.cfg.visibility_m,
            "propeller_gain": self.cfg.propeller_gain,
            "c_mean": 0.5 * (self.cfg.sensor.contrast_on + self.cfg.sensor.contrast_off),
        }
        self.reset(seed)

    # ----------------------------------------------------------------- episode
    def reset(
        self,
        seed: int | None = None,
        *,
        extra_targets: Sequence[TargetConfig] = (),
        extra_rng: np.random.Generator | None = None,
    ) -> None:
        """Start an episode at t = 0 (gimbal at rest at its initial attitude).

        Args:
            seed: the episode's seed (None: a child stream of the constructor's ``rng``).
            extra_targets: drones added after the scenario's objects, track ids following
                theirs (the env's intruders, drawn by a :class:`DroneGenerator`).
            extra_rng: the stream the extra drones take their own streams from, one
                ``spawn`` each in order (default: the episode's object stream).
        """
        rng = np.random.default_rng(seed) if seed is not None else self._root.spawn(1)[0]
        self.seed = seed
        g_gimbal, self.rng, g_obj, self._g_insect = rng.spawn(4)
        self.t_us = 0
        self.gimbal = GimbalModel(self.cfg.gimbal, g_gimbal)
        self.sensor.reset()
        self.objects: list[WorldObject] = self._episode_objects(
            g_obj, extra_targets, g_obj if extra_rng is None else extra_rng
        )
        self._next_insect_id = 1000
        self._buf = _Buffer(1 << 16)
        self._hist = np.zeros(self.cfg.window_us + 1, np.int32)  # counting-sort scratch

    def _episode_objects(
        self, g_obj: np.random.Generator, extra: Sequence[TargetConfig], g_extra
    ) -> list[WorldObject]:
        """Targets, random targets, distractors, extra drones; track ids 0, 1, ... and one
        child stream each (the random targets' draws have a child stream of their own)."""
        objects: list[WorldObject] = []

        def add(make, cfgs, parent: np.random.Generator) -> None:
            for c in cfgs:
                objects.append(make(c, len(objects), parent.spawn(1)[0]))

        add(Drone, self.cfg.targets, g_obj)
        if self.generator.count:
            add(Drone, self.generator(g_obj.spawn(1)[0]), g_obj)
        for dc in self.cfg.distractors:
            add(DISTRACTORS[dc.kind], [dc], g_obj)
        add(Drone, extra, g_extra)
        return objects

    def command(self, yaw_rad: float, pitch_rad: float, rate_rad_s: float | None = None) -> None:
        """Gimbal target attitude [rad] (clipped to the joint limits), optional rate cap."""
        self.gimbal.command(yaw_rad, pitch_rad, rate_rad_s)

    @property
    def targets(self) -> list[Drone]:
        return [o for o in self.objects if isinstance(o, Drone)]

    def truth_at(self, t_us: int, yaw_rad: float, pitch_rad: float) -> Truth:
        """The drones at ``t_us`` [us] seen from the gimbal attitude (yaw, pitch) [rad]:
        world bearing, range, and whether each lands on the sensor."""
        return self._truth_of(self.targets, t_us, yaw_rad, pitch_rad)

    def _truth_of(self, drones: list[Drone], t_us: int, yaw_rad, pitch_rad) -> Truth:
        # a drone's track is fixed at construction, so a step's truth may be built later
        if not drones:
            e = np.zeros(0)
            return Truth(t_us, np.zeros(0, np.int64), e, e.copy(), e.copy(), np.zeros(0, bool))
        P = np.stack([d.position_m(np.array([t_us * 1e-6]))[0] for d in drones])  # (n, 3)
        rng_m = np.linalg.norm(P, axis=1)
        az, el = bearing_of(P / rng_m[:, None])
        rays_C = P @ gimbal_R_WC(yaw_rad, pitch_rad)[0]  # rows: R_WC^T p
        _, _, valid = self.camera.ray_to_pixel(rays_C / rng_m[:, None])
        return Truth(
            t_us,
            np.array([d.track_id for d in drones], np.int64),
            np.asarray(az, float),
            np.asarray(el, float),
            rng_m,
            np.asarray(valid, bool)
            & (rays_C[:, 2] > 0)
            & np.array([t_us >= d.appear_us for d in drones], bool),
        )

    # ----------------------------------------------------------------- step
    def step(self, window_us: int | None = None) -> WorldStep:
        """Advance one window; the numbered stages are the module docstring's."""
        motion = self._gimbal_motion(self._window_length(window_us))  # 1
        fb = motion.feedback_rad
        poses = PoseTrack(motion.t_fb_us, gimbal_quat_xyzw(fb[:, 0], fb[:, 1]))
        buf = self._buf
        buf.n = 0
        counts = self._scene_events(motion, buf)  # 2
        counts["static"] = buf.n
        self._spawn_insects(motion.t0_us, motion.window_us)  # 3
        views = self._object_views(motion.t_sub_us, motion.R_WC)
        sil, pulses = self._object_events(views, motion, buf)  # 4
        counts["objects"] = buf.n - counts["static"]
        counts["noise"] = self._noise_events(motion.window_us, buf)  # 5
        events = self._emit(buf, motion.t0_us, motion.window_us)  # 6
        counts["generated"], counts["emitted"] = buf.n, int(events.size)
        record = self._record(motion, views, sil, pulses, counts)  # 7
        truth = partial(self._truth_of, self.targets, *motion.reference_angles())
        self._drop_departed_insects(views)
        self.t_us = motion.t1_us
        return WorldStep(
            motion.t0_us, motion.t1_us, events, poses, motion.t_fb_us, fb, record, truth
        )

    def _window_length(self, window_us: int | None) -> int:
        cfg = self.cfg
        W = int(cfg.window_us if window_us is None else window_us)
        period = self.gimbal.period_us
        if W <= 0 or W % period or (W % cfg.substep_us and cfg.substep_us < W):
            raise ValueError(f"window_us={W} must be a positive multiple of {period} us")
        return W

    # ----------------------------------------------------------------- 1: gimbal motion
    def _gimbal_motion(self, window_us: int) -> GimbalMotion:
        """Advance the gimbal over the window; feedback, true angles, linear sub-steps."""
        period = self.gimbal.period_us
        t0 = self.t_us
        n_fb = window_us // period
        true = self.gimbal.advance(n_fb)  # (n_fb + 1, 2)
        fb = self.gimbal.feedback_samples(true)
        t_fb = t0 + period * np.arange(n_fb + 1, dtype=np.int64)
        moving = bool(np.abs(true - true[0]).max() > 1e-10)
        stride = self.cfg.substep_us // period
        idx = self.substeps(true, stride) if moving else np.array([0, n_fb])
        t_sub = t_fb[idx]
        ang = true[idx]
        R_WC = gimbal_R_WC(ang[:, 0], ang[:, 1])  # (K+1, 3, 3)
        return GimbalMotion(
            t0, t0 + window_us, t_fb, true, fb, moving, t_sub, t_sub - t0, ang, R_WC
        )

    # ----------------------------------------------------------------- 2: scene edges
    def _scene_events(self, motion: GimbalMotion, buf: _Buffer) -> dict[str, int]:
        """Static structure and the sky gradient (only while turning), drifting clouds;
        events generated per source."""
        counts: dict[str, int] = {}
        if motion.moving:
            n = self._structure_events(motion, buf)
            if n is not None:
                counts["scene"] = n
            n = self._sky_events(motion, buf)
            if n is not None:
                counts["sky"] = n
        n = self._cloud_events(motion, buf)
        if n is not None:
            counts["clouds"] = n
        return counts

    def _structure_events(self, motion: GimbalMotion, buf: _Buffer) -> int | None:
        ang, sc = motion.ang_rad, self.scene
        half = 0.5 * self._hfov / math.cos(min(1.4, np.abs(ang[:, 1]).max() + 0.2))
        sel = sc.structure_near(ang[:, 0].min() - half - 0.01, ang[:, 0].max() + half + 0.01)
        if not sel.size:
            return None
        P, front = self._segment_pixels(sc.structure, sel, motion.R_WC, None, False)
        s = sc.structure
        jobs = self._edge_jobs(P, front, s.dL[sel], -s.bright[sel], s.blur_px[sel], motion.t_rel_us)
        return self._run_jobs(jobs, buf, motion.window_us)

    def _sky_events(self, motion: GimbalMotion, buf: _Buffer) -> int | None:
        """The sky brightness gradient in elevation: the whole sky brightens or darkens."""
        ang, sc, t_rel = motion.ang_rad, self.scene, motion.t_rel_us
        d_el = np.diff(ang[:, 1])
        if not (sc.sky_gradient_per_rad and np.any(d_el)):
            return None
        el_h = float(sc.horizon_el(ang[:, 0].mean()))
        y_h = self._cy - self._fy * math.tan(el_h - ang[:, 1].mean())
        y_h = float(np.clip(y_h, -0.5, self.camera.height - 0.5))
        if not y_h > 0:
            return None
        w = self.camera.width
        K = d_el.size
        seg = np.tile([-0.5, -0.5, w - 0.5, -0.5, -0.5, y_h, w - 0.5, y_h], (K, 1))
        pol = (d_el * sc.sky_gradient_per_rad < 0).astype(np.uint8)
        c_lo = np.where(pol == 1, self.sensor.c_lo_on, self.sensor.c_lo_off)
        lam = w * (y_h + 0.5) * np.abs(d_el * sc.sky_gradient_per_rad) / c_lo
        jobs = (
            seg.astype(float), t_rel[:-1].astype(float),
            np.diff(t_rel).astype(float), lam, pol, np.zeros(K), np.zeros(K),
        )  # fmt: skip
        free = self.cfg.sky_timing == "independent"
        return self._run_jobs(jobs, buf, motion.window_us, t_free=free)

    def _cloud_events(self, motion: GimbalMotion, buf: _Buffer) -> int | None:
        """Cloud outlines: they drift, so they fire in a dwell too, slowly."""
        sc, ang = self.scene, motion.ang_rad
        cl = sc.clouds
        if not cl.size:
            return None
        half = 0.5 * self._hfov + math.radians(3.0)
        half_el = 0.5 * self._vfov + math.radians(0.5)
        mid_az = sc.cloud_az + cl.drift_rad_s * (0.5 * (motion.t0_us + motion.t1_us) * 1e-6)
        mid_el = sc.cloud_el
        sel = np.flatnonzero(
            (mid_az > ang[:, 0].min() - half - 0.05)
            & (mid_az < ang[:, 0].max() + half + 0.05)
            & (mid_el > ang[:, 1].min() - half_el)
            & (mid_el < ang[:, 1].max() + half_el)
        )
        if not sel.size:
            return None
        P, front = self._segment_pixels(cl, sel, motion.R_WC, motion.t_sub_us * 1e-6, True)
        jobs = self._edge_jobs(
            P, front, cl.dL[sel], -cl.bright[sel], cl.blur_px[sel], motion.t_rel_us
        )
        return self._run_jobs(jobs, buf, motion.window_us)

    # ----------------------------------------------------------------- geometry
    def _project(self, rays_C: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Pinhole pixels (..., 2) of camera rays (..., 3) and in-front mask (...)."""
        z = rays_C[..., 2]
        front = z > 1e-9
        zs = np.where(front, z, 1.0)
        # normalised coordinates first (w = 1): the simulator's rounding order
        xn, yn = rays_C[..., 0] / zs, rays_C[..., 1] / zs
        u, v = pinhole_pixels(xn, yn, 1.0, self._fx, self._s, self._cx, self._fy, self._cy)
        return np.stack([u, v], -1), front

    def _edge_jobs(self, P, front, dL, bright_img, blur_px, t_rel):
        """Jobs for segments whose end points are P (K+1, S, 2, 2) at the boundaries."""
        return edge_jobs(
            P, front, dL, bright_img, blur_px, t_rel, self.camera.width, self.camera.height,
            self.sensor.c_lo_on, self.sensor.c_lo_off, self.cfg.sensor.psf_sigma_px,
        )  # fmt: skip

    def _run_jobs(self, jobs, buf: _Buffer, window_us: int, t_free: bool = False) -> int:
        """Draw and place the events of edge jobs; ``t_free``: the jobs are areas that
        change brightness at once (their events' times are independent of position);
        otherwise their times follow ``edge_timing``."""
        seg, t_a, dt, lam, pol, blur, levels = jobs
        if lam.size == 0:
            return 0
        counts = self.rng.poisson(lam).astype(np.int64)
        total = int(counts.sum())
        if total == 0:
            return 0
        free = np.full(counts.size, np.uint8(t_free))
        raw = self.rng.bit_generator.random_raw(total * (2 if t_free else 1))
        out = buf.reserve(total)
        kept = np.zeros(counts.size, np.int64)
        if t_free or self.cfg.edge_timing == "uniform":
            levels = np.zeros(counts.size)
        m = edge_events_kernel(
            np.ascontiguousarray(seg), t_a, dt, counts, pol, blur, free, levels, raw,
            self.sensor.acc_on, self.sensor.acc_off, self.sensor.jitter_us, float(window_us),
            out, kept,
        )  # fmt: skip
        buf.commit(m)
        return m

    def _segment_pixels(self, segs: Segments, sel: np.ndarray, R_WC, t_sub_s, drift: bool):
        if drift:
            az, el = segs.az[sel], segs.el[sel]
            dr = segs.drift_rad_s[sel, None]
            rays = np.stack([ray_of_bearing(az + dr * t, el).reshape(-1, 3) for t in t_sub_s])
            rays_C = np.einsum("kmi,kij->kmj", rays, R_WC)
        else:
            rays = self.scene.structure_rays(sel).reshape(-1, 3)
            rays_C = np.matmul(rays[None], R_WC)  # rows: R_WC^T ray
        px, front = self._project(rays_C)
        k1 = R_WC.shape[0]
        return px.reshape(k1, -1, 2, 2), front.reshape(k1, -1, 2)

    # ----------------------------------------------------------------- 3: object views
    def _spawn_insects(self, t0_us: int, window_us: int) -> None:
        ic = self.cfg.insects
        if ic.rate_hz <= 0:
            return
        for _ in range(int(self._g_insect.poisson(ic.rate_hz * window_us * 1e-6))):
            self.objects.append(
                Insect(
                    ic,
                    self._next_insect_id,
                    self._g_insect.spawn(1)[0],
                    t0_us,
                    self.camera.width,
                    self.camera.height,
                )
            )
            self._next_insect_id += 1

    def _object_views(self, t_sub_us: np.ndarray, R_WC: np.ndarray) -> ObjectViews:
        """Silhouettes and pulse trains of all objects for one window (vectorised)."""
        objs = self.objects
        n, k1 = len(objs), t_sub_us.size
        f_px = self.camera.focal_px
        psf = self.cfg.sensor.psf_sigma_px
        centre = np.empty((n, k1, 2))
        size = np.empty((n, 2))  # full width, height [px]
        rng_m = np.empty(n)
        front = np.ones(n, bool)
        c0 = np.array([o.contrast0 for o in objs]) * self.light.contrast_scale
        world_idx = [i for i, o in enumerate(objs) if not o.image_plane]
        P = self._world_views(world_idx, t_sub_us, R_WC, centre, size, rng_m, front, c0)
        front &= np.array([int(t_sub_us[0]) >= o.appear_us for o in objs], bool)
        for i, o in enumerate(objs):
            if o.image_plane:
                centre[i] = o.centre_px(t_sub_us)
                size[i] = o.size_px()
                rng_m[i] = 2.0
        ab = 0.5 * size
        axes = np.sqrt(ab * ab + psf * psf)
        c_pix = c0 * (ab[:, 0] * ab[:, 1]) / (axes[:, 0] * axes[:, 1])
        dL = np.abs(np.log1p(c_pix))
        t0, t1 = int(t_sub_us[0]), int(t_sub_us[-1])
        trains = []
        for i, o in enumerate(objs):
            if front[i]:
                tr = o.trains(t0, t1, float(rng_m[i]), f_px, self._k)
                if tr is not None:
                    trains.append((i, tr))
        return ObjectViews(centre, axes, dL, c0 < 0, rng_m, front, trains, world_idx, P)

    def _world_views(self, world_idx, t_sub_us, R_WC, centre, size, rng_m, front, c0):
        """Fill the rows ``world_idx`` (objects with world positions) of the view arrays in
        place: centre track, size, range, in front, attenuated contrast; returns their
        positions (m, K+1, 3) [m], or None without any."""
        if not world_idx:
            return None
        objs, k1 = self.objects, t_sub_us.size
        t_s = t_sub_us * 1e-6
        t_mid_s = 0.5 * (t_s[0] + t_s[-1])
        P = np.stack([objs[i].position_m(t_s) for i in world_idx])  # (m, K+1, 3)
        rays_C = np.einsum("kji,mkj->mki", R_WC, P)
        px, fr = self._project(rays_C)
        centre[world_idx] = px
        front[world_idx] = fr.all(axis=1)
        r = np.linalg.norm(P[:, k1 // 2], axis=1)
        rng_m[world_idx] = r
        wh = np.array([objs[i].size_m(t_mid_s) for i in world_idx])
        size[world_idx] = wh * (self.camera.focal_px / r)[:, None]
        c0[world_idx] *= np.exp(-r / self.cfg.visibility_m)
        return P

    # ----------------------------------------------------------------- 4: object events
    def _object_events(
        self, views: ObjectViews, motion: GimbalMotion, buf: _Buffer
    ) -> tuple[np.ndarray, np.ndarray]:
        """Moving outlines, then pulse trains; (n,) events generated per object of each."""
        v = views
        sil = self._silhouettes(
            v.centre_px, v.axes_px, v.dL, v.dark, v.in_front, motion.t_rel_us, buf
        )
        return sil, self._pulses(views, motion, buf)

    def _silhouettes(self, centre, axes, dL, dark, front, t_rel, buf: _Buffer) -> np.ndarray:
        """Moving-outline events of every object; returns events kept per object.

        Expected events per half outline ``|d| W dL / C_lo``
        (:func:`~er_core.sim.edges.swept_outline`), leading half darkening for a dark object
        (OFF), trailing half brightening (ON).
        """
        sil = np.zeros(centre.shape[0], np.int64)
        draw = np.flatnonzero((dL > 0) & front)
        if draw.size == 0:
            return sil
        d, swept = swept_outline(centre[draw], axes[draw], dL[draw])  # (m, K, 2), (m, K)
        if not (swept > 0).any():  # nothing moves (a dwell on hovering targets): no draws,
            return sil  # and poisson(0) consumes no random bits, so the stream is unchanged
        m_, K = swept.shape
        lead_pol = np.where(dark[draw], 0, 1).astype(np.uint8)  # leading half: covered
        pol = np.stack(
            [
                np.broadcast_to(lead_pol[:, None], (m_, K)),
                np.broadcast_to(1 - lead_pol[:, None], (m_, K)),
            ],
            -1,
        )  # (m, K, 2)
        c_lo = np.where(pol == 1, self.sensor.c_lo_on, self.sensor.c_lo_off)
        counts = self.rng.poisson((swept[..., None] / c_lo).ravel()).astype(np.int64)
        total = int(counts.sum())
        if total == 0:
            return sil
        side = np.broadcast_to(np.array([1, 0], np.uint8), (m_, K, 2)).ravel()
        blur = np.full(counts.size, TRIANGLE * self.cfg.sensor.psf_sigma_px)
        levels = np.zeros(counts.size)
        if self.cfg.edge_timing == "crossing":
            levels = (np.broadcast_to(dL[draw, None, None], c_lo.shape) / c_lo).ravel()
        kept = np.zeros(counts.size, np.int64)
        raw = self.rng.bit_generator.random_raw(total)
        m = silhouette_kernel(
            silhouette_jobs(centre[draw], d, axes[draw], t_rel), side, pol.ravel().copy(),
            counts, blur, levels, raw, self.sensor.acc_on, self.sensor.acc_off,
            self.sensor.jitter_us, float(t_rel[-1] - t_rel[0]), buf.reserve(total), kept,
        )  # fmt: skip
        buf.commit(m)
        sil[draw] = kept.reshape(m_, -1).sum(axis=1)
        return sil

    def _pulses(self, views: ObjectViews, motion: GimbalMotion, buf: _Buffer) -> np.ndarray:
        """Pulse-train events (propellers, wing beats, flutter); (n,) per object."""
        per_obj = np.zeros(views.range_m.size, np.int64)
        if not views.trains:
            return per_obj
        t0, t1 = motion.t0_us, motion.t1_us
        t_pass, pc, tid, par, first_off, owner = pulse_passes(views.trains, t1, self.rng)
        total = int(pc.sum())
        if total:
            raw = self.rng.bit_generator.random_raw(4 * total).reshape(total, 4)
            m = pulse_kernel(
                t_pass, pc, tid, par, first_off, owner, views.centre_px,
                motion.t_sub_us.astype(float), self.sensor.jitter_us,
                self.cfg.sensor.psf_sigma_px, t0, t1, self.camera.width, self.camera.height,
                raw, buf.reserve(total), per_obj,
            )  # fmt: skip
            buf.commit(m)
        return per_obj

    # ----------------------------------------------------------------- 5, 6: noise, emission
    def _noise_events(self, window_us: int, buf: _Buffer) -> int:
        """Background activity and hot pixels; how many."""
        n_noise = self.sensor.noise_count(self.rng, window_us)
        self.sensor.noise_into(self.rng, n_noise, window_us, buf.reserve(n_noise))
        buf.commit(n_noise)
        return n_noise

    def _emit(self, buf: _Buffer, t0_us: int, window_us: int) -> np.ndarray:
        """One sort, the pixels' dead time, the rate controller: the window's events."""
        W, n = window_us, buf.n
        if self._hist.size < W + 1:
            self._hist = np.zeros(W + 1, np.int32)
        # a plain sort wins below ~W/8 events (the counting sort is O(n + W))
        small = n < W // 8
        keys = np.sort(buf.keys[:n]) if small else counting_sort(buf.keys[:n], W, self._hist)
        out = np.empty(n, EVENTS_DTYPE)
        m = refractory_pack_kernel(
            keys, t0_us, self.cfg.sensor.refractory_us, self.camera.width, self.sensor.last_t,
            out["t"], out["x"], out["y"], out["p"],
        )  # fmt: skip
        events = out[:m]
        sc_ = self.cfg.sensor
        if sc_.rate_limit_ev_s > 0:
            events = rate_limit(events, self.rng, sc_.rate_limit_ev_s, sc_.rate_limit_slice_us)
        return events

    # ----------------------------------------------------------------- 7: truth
    def _record(
        self, motion: GimbalMotion, views: ObjectViews, sil, pulses, counts: dict[str, int]
    ) -> WindowRecord:
        """The window's record; its labels are formatted on first access."""
        objs = self.objects
        split = {o.track_id: (int(sil[i]), int(pulses[i])) for i, o in enumerate(objs)}
        info = [(o.track_id, o.kind, o.freq_hz(), o.rotor_hz(), o.state, o.model) for o in objs]
        labels = partial(
            self._labels, motion.t0_us, motion.t1_us, motion.t_sub_us, motion.ang_rad,
            views.centre_px, views.axes_px, views.range_m, views.in_front, sil + pulses, info,
            (views.world_idx, views.P_world_m),
        )  # fmt: skip
        return WindowRecord(labels, motion.t_fb_us, motion.true_rad, motion.moving, counts, split)

    def _drop_departed_insects(self, views: ObjectViews) -> None:
        """Insects that left the image for good."""
        self.objects = [
            o for i, o in enumerate(self.objects)
            if not o.image_plane or self._insect_alive(views.centre_px[i, -1], views.axes_px[i])
        ]  # fmt: skip

    def _insect_alive(self, centre: np.ndarray, axes: np.ndarray) -> bool:
        w, h = self.camera.width, self.camera.height
        m = 2 * axes.max() + 10
        return bool(-m < centre[0] < w + m and -m < centre[1] < h + m)

    def _labels(
        self, t0, t1, t_sub, ang, centre, axes, rng_m, front, n_events, info, P_world
    ) -> np.ndarray:
        rows = np.zeros(len(info), LABELS_DTYPE)
        if not info:
            return rows
        t_mid = (t0 + t1) // 2
        tt = t_sub.astype(float)
        j = int(np.clip(np.searchsorted(tt, t_mid, side="right") - 1, 0, len(tt) - 2))
        f = (t_mid - tt[j]) / (tt[j + 1] - tt[j])
        w, h = self.camera.width, self.camera.height
        c = centre[:, j] * (1 - f) + centre[:, j + 1] * f  # (n, 2)
        visible = front & (c[:, 0] >= -0.5) & (c[:, 0] < w - 0.5)
        visible &= (c[:, 1] >= -0.5) & (c[:, 1] < h - 0.5)
        lo = np.floor(c - axes + 0.5)
        hi = np.floor(c + axes + 0.5) + 1
        box = np.stack([lo[:, 0], lo[:, 1], hi[:, 0], hi[:, 1]], 1)
        box = np.clip(box, 0, [w, h, w, h]).astype(np.int32) * visible[:, None]
        # bearings: world objects from their positions, image-plane ones through the pose
        a_mid = ang[j] * (1 - f) + ang[j + 1] * f
        R_mid = gimbal_R_WC(a_mid[0], a_mid[1])[0]
        xn, yn = pinhole_normalised(
            c[:, 0], c[:, 1], self._fx, self._s, self._cx, self._fy, self._cy
        )
        rays = np.stack([xn, yn, np.ones_like(xn)], 1) @ R_mid.T  # (n, 3)
        world, P = P_world
        if world:
            rays[world] = P[:, j] * (1 - f) + P[:, j + 1] * f
            rng_m = rng_m.copy()
            rng_m[world] = np.linalg.norm(rays[world], axis=1)
        az, el = bearing_of(rays)
        rows["t_us"] = t_mid
        track_id, kind, freq, rotor, state, model = zip(*info, strict=True)
        rows["track_id"] = track_id
        for k, name in enumerate(("x0", "y0", "x1", "y1")):
            rows[name] = box[:, k]
        rows["class"] = kind
        rows["range_m"] = rng_m
        rows["freq_hz"] = freq
        rows["visible"] = visible
        rows["az_rad"], rows["el_rad"] = az, el
        rows["rotor_hz"] = rotor
        rows["state"] = state
        rows["model"] = model
        rows["n_events"] = n_events
        rows["window_us"] = t1 - t0
        return rows
