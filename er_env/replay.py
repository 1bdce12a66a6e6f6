"""The replay backend: a recording drives the env's windows, or a virtual gimbal looks around
inside it.

``mode: follow`` replays the recording as it was: its own attitude track places every
window, the policy's commands are kept in ``info["replay"]`` and move nothing. The detector,
the task book, the sectors, the latencies and the rewards run exactly as on the synthetic
backend, scored against the recording's truth where it has one. This is how a recorded field
session gets its per-sector latency evaluation, and how an episode written by the env
(``record_to=``) is replayed: window for window the detector sees the same events and the
same attitude samples, so it makes the same detections.

``mode: crop`` makes any wide recording an active-scan task: the env's camera is a narrower
one (:func:`er_core.reproject.crop_camera`: the recording's pixel scale, a smaller image)
on a virtual gimbal with the simulator's dynamics (:class:`er_core.sim.gimbal.GimbalModel`:
rate and acceleration limits, settling, encoder noise), which the policy points anywhere
the recording looked. Each window's events are re-projected from the recording's camera and
attitude into the virtual camera's true attitude (:func:`er_core.reproject.reproject_events`,
exact in bearing space) and the ones outside it are dropped; the detector gets the virtual
gimbal's encoder feedback as its pose track, as on a real gimbal.

Design notes. Events stream window by window (:class:`er_core.io.windows.EventWindows`),
so a recording larger than RAM replays in bounded memory; the attitude track and the truth
are read whole (they are small). Ground truth per window comes from ``truth.csv`` (what an
env episode recording stores: the live episode's own :class:`~er_env.types.Truth`, bit for
bit) or else from the drone rows of ``labels.csv`` (bearing from its ``az_rad``/``el_rad``
columns or the box centre through the attitude track; range from ``range_m``, unknown
otherwise, which the task book treats as "in range": watched in a sector, never a breach).
The windows a late real-time loop skipped (an env episode recording's ``actions.csv``
lists the windows the live episode processed) are skipped in follow mode too
(``info["replay"]["skipped_windows"]``), so the detector sees the same sequence of windows
as the live session. A bare event file
(``.raw``, ``.dat``, ``.db3``, ...) replays too, as a camera fixed at
``yaw_deg``/``pitch_deg`` with a pinhole calibration from ``hfov_deg`` and the header's
geometry. The field of regard of the env becomes the one the recording covers
(:attr:`ReplayBackend.field_deg`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any, ClassVar, Literal

import numpy as np

from er_core.camera import CameraModel
from er_core.io import RecordingError, open_events, read_meta
from er_core.io.recording import POSE_YP_COLUMNS, events_file, read_labels, read_poses, read_table
from er_core.io.windows import EventWindows
from er_core.pose import PoseTrack, bearing_of, gimbal_quat_xyzw, gimbal_R_WC, ray_of_bearing
from er_core.reproject import crop_camera, reproject_events
from er_core.sim.config import GimbalConfig
from er_core.sim.gimbal import GimbalModel
from er_env.types import (
    TRUTH_DTYPE,
    Frame,
    GimbalLimits,
    GimbalState,
    Truth,
    truth_from_rows,
)

MODES = ("follow", "crop")
END_OF_RECORDING = "end of recording"
_FOREVER_US = 10**13  # the end of a fixed camera's attitude track (116 days)


def _axis_bearings(R_WC: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth, elevation [rad] of the optical axes of (n, 3, 3) attitudes."""
    return bearing_of(R_WC[:, :, 2])


def truth_from_labels(labels: np.ndarray, camera: CameraModel, poses: PoseTrack) -> np.ndarray:
    """:data:`~er_env.types.TRUTH_DTYPE` rows of the drone rows of ``labels.csv``."""
    names = labels.dtype.names
    d = labels[labels["class"] == "drone"]
    rows = np.zeros(d.size, TRUTH_DTYPE)
    if not d.size:
        return rows
    rows["t_us"], rows["track_id"] = d["t_us"], d["track_id"]
    if "az_rad" in names and "el_rad" in names:
        rows["az_rad"], rows["el_rad"] = d["az_rad"], d["el_rad"]
    else:
        cx = 0.5 * (d["x0"] + d["x1"] - 1.0)
        cy = 0.5 * (d["y0"] + d["y1"] - 1.0)
        rays = np.einsum("nij,nj->ni", poses.at(d["t_us"]), camera.pixel_to_ray(cx, cy))
        rows["az_rad"], rows["el_rad"] = bearing_of(rays)
    rows["range_m"] = d["range_m"] if "range_m" in names else np.nan
    rows["in_view"] = d["visible"] if "visible" in names else d["x1"] > d["x0"]
    return rows


@dataclass
class Session:
    """A recording opened for replay.

    Attributes:
        feedback: ``(t_us, yaw/pitch (k, 2))`` where ``poses.csv`` holds joint angles.
        raw_quat: the attitudes as computed from the joint angles (before the pose track's
            normalisation), so a window's track is built exactly as the live env built it.
        truth: :data:`~er_env.types.TRUTH_DTYPE` rows (None: the recording has no truth).
        bounded: the attitude track ends (a recording directory), else a fixed camera.
    """

    path: Path
    camera: CameraModel
    poses: PoseTrack
    feedback: tuple[np.ndarray, np.ndarray] | None
    raw_quat: np.ndarray | None
    truth: np.ndarray | None
    meta: dict[str, Any]
    windows: EventWindows
    bounded: bool
    window_ends: np.ndarray | None = None  # the live episode's window ends (actions.csv)

    @classmethod
    def open(
        cls,
        path: str | Path,
        *,
        hfov_deg: float | None = None,
        yaw_deg: float = 0.0,
        pitch_deg: float = 0.0,
    ) -> Session:
        path = Path(path)
        if path.is_dir():
            return cls._open_dir(path)
        if not path.exists():
            raise RecordingError(f"{path}: no such recording or event file")
        return cls._open_file(path, hfov_deg, yaw_deg, pitch_deg)

    @classmethod
    def _open_dir(cls, path: Path) -> Session:
        meta = read_meta(path)
        cam = CameraModel.from_dict(meta["camera"], source=f"{path}/meta.yaml: camera")
        windows = EventWindows(events_file(path, meta), cam.width, cam.height)
        poses, rows = read_poses(path / "poses.csv")
        feedback = raw = None
        if rows.dtype.names == POSE_YP_COLUMNS:
            feedback = (rows["t_us"].copy(), np.stack([rows["yaw_rad"], rows["pitch_rad"]], 1))
            raw = gimbal_quat_xyzw(rows["yaw_rad"], rows["pitch_rad"])
            poses = PoseTrack(rows["t_us"], raw)
        if (path / "truth.csv").exists():
            truth = read_table(path / "truth.csv", TRUTH_DTYPE)
        else:
            labels = read_labels(path)
            truth = None if labels is None else truth_from_labels(labels, cam, poses)
        ends = None
        if (path / "actions.csv").exists():
            ends = read_table(path / "actions.csv", np.dtype([("t_us", "<i8")]))["t_us"]
        return cls(path, cam, poses, feedback, raw, truth, meta, windows, True, ends)

    @classmethod
    def _open_file(cls, path: Path, hfov_deg, yaw_deg: float, pitch_deg: float) -> Session:
        with open_events(path) as stream:
            w, h = stream.width, stream.height
        if w is None or h is None:
            raise RecordingError(
                f"{path}: the file's header gives no sensor geometry; write a recording "
                "(meta.yaml camera) around it"
            )
        if hfov_deg is None:
            raise RecordingError(
                f"{path}: a bare event file has no calibration: pass hfov_deg= (the "
                "horizontal field of view) or replay a recording directory with meta.yaml"
            )
        cam = CameraModel.pinhole(w, h, float(hfov_deg))
        windows = EventWindows(path, w, h)
        t0 = windows.first_time_us()
        if t0 is None:
            raise RecordingError(f"{path}: holds no events")
        R = gimbal_R_WC(math.radians(yaw_deg), math.radians(pitch_deg))[0]
        poses = PoseTrack.constant(t0, t0 + _FOREVER_US, R)
        meta = {"camera": cam.to_dict(), "source": str(path)}
        return cls(path, cam, poses, None, None, None, meta, windows, False)

    def start_us(self, window_us: int) -> int:
        """The first window's start: 0 for an env episode recording (its episode clock),
        else the attitude track's start, or the first event where the events begin a
        window or more later."""
        if self.window_ends is not None and "reset" in self.meta:
            return 0
        first = self.windows.first_time_us()
        t0 = self.poses.t0_us
        return t0 if first is None or first - t0 < window_us else first

    def truth_in(self, t0_us: int, t1_us: int) -> Truth | None:
        """The drones of the window ``[t0_us, t1_us)`` at its midpoint (per drone, the row
        nearest to it), None where the recording has no truth."""
        if self.truth is None:
            return None
        t_mid = (t0_us + t1_us) // 2
        rows = self.truth[(self.truth["t_us"] >= t0_us) & (self.truth["t_us"] < t1_us)]
        if rows.size:
            order = np.lexsort((np.abs(rows["t_us"] - t_mid), rows["track_id"]))
            rows = rows[order]
            rows = rows[np.r_[True, rows["track_id"][1:] != rows["track_id"][:-1]]]
        return truth_from_rows(t_mid, rows)

    def window_poses(self, t0_us: int, t1_us: int) -> tuple[PoseTrack, GimbalState]:
        """The attitude samples covering ``[t0_us, t1_us]`` and the gimbal state at its end:
        the recorded samples themselves where both ends are samples (as the live env had
        them), an interpolated slice otherwise."""
        if self.feedback is not None:
            t, ang = self.feedback
            i0, i1 = np.searchsorted(t, [t0_us, t1_us], side="left")
            if i1 < t.size and t[i0] == t0_us and t[i1] == t1_us:
                sl = slice(i0, i1 + 1)
                poses = PoseTrack(t[sl], self.raw_quat[sl])
                return poses, GimbalState.from_feedback(t[sl], ang[sl])
        poses = self.poses.slice(t0_us, t1_us)
        az, el = _axis_bearings(poses.at(poses.t_us))
        return poses, GimbalState.from_feedback(poses.t_us, np.stack([az, el], 1))

    def next_window(self, t_us: int, window_us: int) -> int:
        """The start of the next window at or after ``t_us``: ``t_us`` itself, or, in an
        env episode recording, the next window the live episode processed (its
        ``actions.csv`` lists their ends; a real-time loop skips late windows and never
        queues them, ``eventradar drive``)."""
        if self.window_ends is None:
            return t_us
        k = int(np.searchsorted(self.window_ends, t_us + window_us, side="left"))
        if k >= self.window_ends.size:
            return t_us
        return max(t_us, int(self.window_ends[k]) - window_us)

    def reach_rad(self) -> tuple[tuple[float, float], tuple[float, float]]:
        """Azimuth and elevation ranges [rad] of the recording's optical axis."""
        t = self.poses.t_us if self.bounded else self.poses.t_us[:1]
        az, el = _axis_bearings(self.poses.at(t))
        return (float(az.min()), float(az.max())), (float(el.min()), float(el.max()))


class ReplayBackend:
    """Events, attitudes and truth from a recording (see the module docstring).

    Args:
        recording: a recording directory (``meta.yaml`` + ``events.*`` + ``poses.csv``
            [+ ``labels.csv`` | ``truth.csv``]) or a bare event file.
        mode: ``follow`` or ``crop``.
        crop: crop mode: the virtual camera's ``(width, height)`` [px] (default: half the
            recording's, rounded down to even), at the recording's pixel scale.
        gimbal: crop mode: overrides of the virtual gimbal's
            :class:`~er_core.sim.config.GimbalConfig` (the default scenario's dynamics;
            its limits are the recording's reach).
        hfov_deg, yaw_deg, pitch_deg: a bare event file's field of view and fixed attitude.
        start_s, duration_s: the span replayed, from the recording's first window [s].
        tol_px: crop mode: rotation error allowed in the re-projection [px].
    """

    def __init__(
        self,
        recording: str | Path,
        mode: Literal["follow", "crop"] = "follow",
        *,
        crop: tuple[int, int] | None = None,
        gimbal: dict[str, Any] | None = None,
        hfov_deg: float | None = None,
        yaw_deg: float = 0.0,
        pitch_deg: float = 0.0,
        start_s: float = 0.0,
        duration_s: float | None = None,
        tol_px: float = 0.25,
    ) -> None:
        if mode not in MODES:
            raise ValueError(f"mode={mode!r} must be one of {MODES}")
        if start_s < 0 or (duration_s is not None and duration_s <= 0):
            raise ValueError(f"{start_s=} must be >= 0 and {duration_s=} > 0")
        self.mode = mode
        self.session = Session.open(
            recording, hfov_deg=hfov_deg, yaw_deg=yaw_deg, pitch_deg=pitch_deg
        )
        self.follows_commands = mode == "crop"
        self._start_s, self._duration_s, self._tol_px = start_s, duration_s, tol_px
        rec = self.session.camera
        (az0, az1), (el0, el1) = self.session.reach_rad()
        if mode == "follow":
            self.camera = rec
            self._view = None
            spread_az, spread_el = 0.0, 0.0
        else:
            w, h = crop or (rec.width // 4 * 2, rec.height // 4 * 2)
            self.camera = crop_camera(rec, int(w), int(h))
            spread_az = 0.5 * (rec.hfov_rad - self.camera.hfov_rad)
            spread_el = 0.5 * (rec.vfov_rad - self.camera.vfov_rad)
            g = GimbalConfig.default().replace(**(gimbal or {}))
            g = g.replace(
                yaw_limits_deg=(math.degrees(az0 - spread_az), math.degrees(az1 + spread_az)),
                pitch_limits_deg=(math.degrees(el0 - spread_el), math.degrees(el1 + spread_el)),
                initial_yaw_deg=math.degrees(0.5 * (az0 + az1)),
                initial_pitch_deg=math.degrees(0.5 * (el0 + el1)),
            )
            self._view = GimbalModel(g, np.random.default_rng(0))
        half_az, half_el = 0.5 * self.camera.hfov_rad, 0.5 * self.camera.vfov_rad
        self.field_deg = (
            (math.degrees(az0 - spread_az - half_az), math.degrees(az1 + spread_az + half_az)),
            (math.degrees(el0 - spread_el - half_el), math.degrees(el1 + spread_el + half_el)),
        )
        """The field of regard the recording covers, ``((az0, az1), (el0, el1))`` [deg]; in
        follow mode an env episode recording's own (``meta.yaml`` ``env.field_deg``)."""
        recorded = self.session.meta.get("env", {}).get("field_deg")
        if mode == "follow" and recorded is not None:
            self.field_deg = (tuple(recorded[0]), tuple(recorded[1]))
        rate = self._view.vmax if self._view is not None else math.pi
        self.limits = GimbalLimits(
            (az0 - spread_az, az1 + spread_az), (el0 - spread_el, el1 + spread_el), rate
        )
        self._command = (0.5 * (az0 + az1), 0.5 * (el0 + el1))
        self._t_us: int | None = None

    info_key: ClassVar[str] = "replay"

    # ----------------------------------------------------------------- episode
    def reset(self, seed: int | None = None) -> GimbalState:
        s = self.session
        s.windows.restart()
        self._t_us = None
        self._ended = False
        self._skipped = 0
        self._seed = seed
        if self._view is not None:
            self._view.rng = np.random.default_rng(seed)
            self._view.reset()
            yaw, pitch = (float(a) for a in self._view.angles)
            self._command = (yaw, pitch)
            return GimbalState(yaw, pitch, 0.0, 0.0)
        recorded = s.meta.get("reset", {}).get("gimbal_rad")  # an env episode recording's
        if recorded is not None and self._start_s == 0:
            return GimbalState(float(recorded[0]), float(recorded[1]), 0.0, 0.0)
        az, el = _axis_bearings(s.poses.at(s.poses.t0_us))
        return GimbalState(float(az[0]), float(el[0]), 0.0, 0.0)

    def command(self, yaw_rad: float, pitch_rad: float) -> None:
        if not (math.isfinite(yaw_rad) and math.isfinite(pitch_rad)):
            raise ValueError(f"gimbal command must be finite, got {yaw_rad=}, {pitch_rad=}")
        self._command = (float(yaw_rad), float(pitch_rad))
        if self._view is not None:
            self._view.command(yaw_rad, pitch_rad)

    def _span_us(self, window_us: int) -> tuple[int, int]:
        """The replayed span ``[start, end]`` [us] for windows of ``window_us``."""
        s = self.session
        start = s.start_us(window_us) + round(self._start_s * 1e6)
        end = s.poses.t1_us if s.bounded else start + _FOREVER_US
        if self._duration_s is not None:
            end = min(end, start + round(self._duration_s * 1e6))
        if start + window_us > end:
            raise RecordingError(
                f"{s.path}: the replayed span [{start}, {end}] us is shorter than one "
                f"window ({window_us} us)"
            )
        return start, end

    def read(self, window_us: int) -> Frame:
        if self._t_us is None:
            self._start_us, self._end_us = self._span_us(window_us)
            self._t_us = self._start_us
        if self._ended:
            raise RuntimeError(f"{self.session.path}: the replay has ended; call reset()")
        t0 = self.session.next_window(self._t_us, window_us)
        self._skipped += (t0 - self._t_us) // window_us
        t1 = t0 + window_us
        self._t_us = t1
        source = self.session.windows.take(t0, t1)
        if self._view is None:
            events = source
            poses, gimbal = self.session.window_poses(t0, t1)
            truth = self.session.truth_in(t0, t1)
            feedback = None if self.session.feedback is None else self._feedback_slice(t0, t1)
        else:
            events, poses, gimbal, truth, feedback = self._crop_window(source, t0, t1)
        end = t1 + window_us > self._end_us or (
            not self.session.bounded and self.session.windows.exhausted
        )
        self._ended = end
        info = {
            "mode": self.mode,
            "recording": str(self.session.path),
            "t_us": t1,
            "commands_move_view": self.follows_commands,
            "command_rad": self._command,
            "source_events": int(source.size),
            "events": int(events.size),
            "skipped_windows": self._skipped,
        }
        return Frame(
            events,
            poses,
            t0,
            t1,
            gimbal,
            truth,
            feedback=feedback,
            info={self.info_key: info},
            stop=END_OF_RECORDING if end else None,
        )

    def _feedback_slice(self, t0: int, t1: int) -> tuple[np.ndarray, np.ndarray]:
        t, ang = self.session.feedback
        i0, i1 = np.searchsorted(t, [t0, t1], side="left")
        return t[i0 : i1 + 1], ang[i0 : i1 + 1]

    def _crop_window(self, source: np.ndarray, t0: int, t1: int):
        view = self._view
        n = (t1 - t0) // view.period_us
        if n * view.period_us != t1 - t0:
            raise ValueError(
                f"window {t1 - t0} us is not a multiple of the virtual gimbal's feedback "
                f"period {view.period_us} us"
            )
        true = view.advance(n)
        fb = view.feedback_samples(true)
        t_fb = t0 + view.period_us * np.arange(n + 1, dtype=np.int64)
        seen = PoseTrack(t_fb, gimbal_quat_xyzw(true[:, 0], true[:, 1]))
        events = reproject_events(
            source, t0, t1, self.session.camera, self.session.poses, self.camera, seen,
            tol_px=self._tol_px,
        )  # fmt: skip
        poses = PoseTrack(t_fb, gimbal_quat_xyzw(fb[:, 0], fb[:, 1]))
        truth = self.session.truth_in(t0, t1)
        if truth is not None and truth.track_id.size:
            R = seen.at(truth.t_us)[0]
            rays_C = ray_of_bearing(truth.az_rad, truth.el_rad) @ R  # rows: R^T p
            _, _, valid = self.camera.ray_to_pixel(rays_C)
            truth = dataclasses.replace(truth, in_view=np.asarray(valid, bool))
        return events, poses, GimbalState.from_feedback(t_fb, fb), truth, (t_fb, fb)

    def truth_at_reset(self) -> Truth | None:
        """The drones at the first truth instant of the replay (None without truth)."""
        s = self.session
        if s.truth is None:
            return None
        start = s.poses.t0_us + round(self._start_s * 1e6)
        later = s.truth["t_us"][s.truth["t_us"] >= start]
        if not later.size:
            return truth_from_rows(start, s.truth[:0])
        t = int(later.min())
        return s.truth_in(t, t + 1)

    def close(self) -> None:
        self.session.windows.close()
