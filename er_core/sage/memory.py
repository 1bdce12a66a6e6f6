"""SAGE scene memory: events anchored to world bearings, persistence, candidate proposal.

Design notes. Under active scanning a static edge fires whenever the camera sweeps across it
and stays quiet in a dwell, while a drone fires in dwells too (propellers) and is new or
moving relative to the memory. The memory therefore keeps, per equal-area bearing cell, a
ring of short time bins in which the cell fired, and compares it with the bins in which the
cell was *observed while the camera moved* (kept on the coarse coverage grid). The
**persistence ratio** is ``|fired & observed_moving| / |observed_moving|`` over the recent scan
window: a swept background bearing scores near 1 on every pass; a bearing a target has left,
or has never occupied, scores low. An event is *explained* by the memory only when its cell's
ratio (from windows before this one) reaches ``background_ratio`` with enough observations,
the camera is moving at that instant (static structure cannot fire otherwise), and the cell
is not protected. Consequences:

* in a dwell nothing is explained, so a hovering drone is proposed (hot pixels are removed by
  the image-plane map instead);
* the events of proposed candidates are *not* written into the background bits, and their
  cells stay protected for ``protect_hold_us``; :meth:`SceneMemory.protect` extends that to
  confirmed tracks, so a target that keeps being proposed is never absorbed;
* in the very first pass over a region nothing is known yet; extended structure is then
  rejected by the proposal's size gate, and absorbed into the memory for the next window.

Cost per event: one ray-table gather, one rotation per sub-window (error bound in
``er_core.pose``), arctan2/arcsin, and a few gathers/scatters into flat cell arrays; no
per-event Python and no per-event slerp.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from er_core.camera import CameraModel
from er_core.events import validate_events
from er_core.pose import PoseTrack, bearing_of, ray_of_bearing, sub_window_us
from er_core.sage.config import SageConfig
from er_core.sage.grid import PolarGrid, SphereGrid
from er_core.sage.hotpixels import HotPixelMap
from er_core.sage.proposal import find_components, project_pinhole

READOUT_CHANNELS = ("events", "persistence", "transient", "since_observed_s", "observed")
"""Polar readout channels: decayed event rate [events/s/cell], fraction of those events that
the memory explained as background (0..1), decayed candidate (transient) support
[events/s/cell], time since the cell was last in view [s] (capped), and whether it has ever
been in view (0/1)."""

_NEVER = np.int32(-(2**30))


@dataclass
class Candidate:
    """A transient, supported event cluster proposed by SAGE for one window."""

    bbox: tuple[int, int, int, int]  # (x0, y0, x1, y1) [px] at t_us, x1/y1 exclusive
    az_rad: float  # bearing of the support's mean ray
    el_rad: float
    t_us: int  # reference time: the window's midpoint
    support: int  # events in the ROI
    persistence: float  # mean prior persistence of the ROI's cells (0..1)
    roi_t_us: np.ndarray = field(repr=False)  # (support,) int64, sorted
    event_index: np.ndarray = field(repr=False)  # (support,) indices into the window's events
    extent_px: int = 0  # larger bbox side [px]

    @property
    def center_px(self) -> tuple[float, float]:
        x0, y0, x1, y1 = self.bbox
        return (0.5 * (x0 + x1 - 1), 0.5 * (y0 + y1 - 1))


def _aligned(bits: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """Shift bin bitmasks by ``lag`` bins (bit k = k bins before the reference bin); bins that
    fall out of the 32-bin ring drop off."""
    lag = np.clip(lag, 0, 32).astype(np.uint64)
    return ((bits.astype(np.uint64) << lag) & np.uint64(0xFFFFFFFF)).astype(np.uint32)


@dataclass
class WindowStats:
    """What the last :meth:`SceneMemory.process` call saw (for diagnostics and benches)."""

    n_events: int = 0
    n_in_field: int = 0
    n_hot: int = 0
    n_explained: int = 0
    n_proposal: int = 0
    sub_us: int = 0
    rate_rad_s: float = 0.0


class SceneMemory:
    """Bearing-indexed scene memory over a field of regard, and SAGE candidate proposal.

    Args:
        camera: the calibrated camera.
        config: SAGE parameters (defaults: ``configs/pipeline/default.yaml``).
    """

    def __init__(self, camera: CameraModel, config: SageConfig | None = None) -> None:
        self.camera = camera
        self.cfg = config or SageConfig()
        g = self.cfg.grid
        az = tuple(math.radians(a) for a in g.field_az_deg)
        el = tuple(math.radians(e) for e in g.field_el_deg)
        self.grid = SphereGrid(az, el, math.radians(g.cell_deg))
        self.coarse = PolarGrid(az, el, math.radians(g.coarse_deg))
        self._flat_rays = camera.ray_table.reshape(-1, 3)
        self._half_diag_rad = 0.5 * math.hypot(camera.hfov_rad, camera.vfov_rad)
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget everything (a new episode)."""
        n, nc = self.grid.size, self.coarse.size
        # (cells,) bins in which the cell fired: bit k = k bins before _last_bin
        self._fired = np.zeros(n, np.uint32)
        self._last_bin = np.full(n, _NEVER, np.int32)  # (cells,) newest bin in _fired
        self._count = np.zeros(n, np.float32)  # (cells,) decayed event count
        self._protect_until = np.full(n, _NEVER, np.int32)  # (cells,) bin
        # (coarse,) bins observed while moving: bit k = k bins before _bin_done
        self._obs = np.zeros(nc, np.uint32)
        self._last_observed_us = np.full(nc, np.iinfo(np.int64).min, np.int64)  # (coarse,)
        self._rd_events = np.zeros(nc, np.float32)
        self._rd_background = np.zeros(nc, np.float32)
        self._rd_transient = np.zeros(nc, np.float32)
        self._rd_t_us: int | None = None
        self._t_origin_us: int | None = None
        self._bin_done: int | None = None  # newest bin whose coverage is booked
        self.hot = HotPixelMap(self.camera.width, self.camera.height, self.cfg.hot_pixels)
        self.stats = WindowStats()
        self.t_us: int | None = None

    def _bin(self, t_us: np.ndarray | int) -> np.ndarray:
        return (np.asarray(t_us, np.int64) - self._t_origin_us) // self.cfg.persistence.bin_us

    # ----------------------------------------------------------------- one window
    def process(
        self,
        events: np.ndarray,
        poses: PoseTrack,
        *,
        t0_us: int | None = None,
        t1_us: int | None = None,
    ) -> list[Candidate]:
        """Anchor one window's events, propose candidates, then update the memory.

        Args:
            events: time-sorted :data:`~er_core.events.EVENTS_DTYPE` packet of the window.
            poses: camera-to-world attitudes covering the window.
            t0_us, t1_us: window bounds [us] (default: the events' span; needed for empty
                windows, whose coverage is still booked).

        Returns:
            Candidates ranked by support (largest first).
        """
        cam, pc = self.camera, self.cfg.persistence
        validate_events(events, cam.width, cam.height)
        if t0_us is None:
            t0_us = int(events["t"][0]) if events.size else poses.t0_us
        if t1_us is None:
            t1_us = int(events["t"][-1]) + 1 if events.size else poses.t1_us
        t0_us, t1_us = int(t0_us), int(max(t1_us, t0_us + 1))
        if self._t_origin_us is None:
            self._t_origin_us = t0_us - t0_us % pc.bin_us
        if self._bin_done is not None and t0_us < self._bin_done * pc.bin_us + self._t_origin_us:
            pass  # overlapping windows are allowed; coverage is booked per bin once
        t_ref = (t0_us + t1_us) // 2
        R_ref = poses.at([min(max(t_ref, poses.t0_us), poses.t1_us)])[0]
        self.t_us = t_ref

        # --- anchor: pixel -> ray (table) -> world (one rotation per sub-window) -> cell
        rate = poses.max_rate_rad_s(t0_us, t1_us)
        max_err = self.cfg.max_rotation_err_px * cam.ifov_rad
        sub_us = sub_window_us(rate, max_err, t1_us - t0_us)
        t = events["t"]
        pix = events["y"].astype(np.int64) * cam.width + events["x"]
        rays_C = np.take(self._flat_rays, pix, axis=0)
        rays_W = poses.rays_to_world(rays_C, t, sub_us=sub_us)
        az, el = bearing_of(rays_W)
        cells = self.grid.index(az, el)
        coarse = self.coarse.index(az, el)
        b_first, b_last = int(self._bin(t0_us)), int(self._bin(t1_us - 1))
        ev_bin = self._bin(t)

        # --- explanation by the prior memory
        in_field = cells >= 0
        c_safe = np.where(in_field, cells, 0)
        hot = self.hot.is_hot(pix)
        moving_bins = self._moving_bins(poses, b_first, b_last)  # (nb,) bool
        moving = moving_bins[np.clip(ev_bin - b_first, 0, moving_bins.size - 1)]
        p_prior, known = self._persistence(c_safe, np.where(coarse >= 0, coarse, 0), b_first - 1)
        protected = self._protect_until[c_safe] >= ev_bin
        explained = (
            in_field & known & (p_prior >= pc.background_ratio) & moving & ~protected & ~hot
        )
        prop = np.flatnonzero(~explained & ~hot)

        # --- proposal on a motion-compensated image
        uv = project_pinhole(rays_W[prop], R_ref, cam.K)
        comps = find_components(uv, cam.width, cam.height, self.cfg.proposal)
        candidates: list[Candidate] = []
        in_cand = np.zeros(events.size, bool)
        for comp in comps:
            idx = prop[comp.members]
            in_cand[idx] = True
            ray = rays_W[idx].astype(np.float64).sum(axis=0)
            c_az, c_el = bearing_of(ray / np.linalg.norm(ray))
            candidates.append(
                Candidate(
                    bbox=comp.bbox,
                    az_rad=float(c_az),
                    el_rad=float(c_el),
                    t_us=t_ref,
                    support=int(idx.size),
                    persistence=float(np.mean(np.where(known[idx], p_prior[idx], 0.0))),
                    roi_t_us=t[idx].copy(),
                    event_index=idx,
                    extent_px=comp.extent_px,
                )
            )

        # --- memory update (candidate and protected events stay out of the background)
        hold = pc.bin_us and max(1, self.cfg.proposal.protect_hold_us // pc.bin_us)
        if candidates:
            cc = cells[in_cand & in_field]
            self._protect_until[cc] = np.maximum(self._protect_until[cc], b_last + hold)
        absorb = in_field & ~hot & ~in_cand & ~protected
        self._update_cells(cells[absorb], ev_bin[absorb], b_first, b_last)
        self._book_coverage(poses, b_first, b_last, moving_bins)
        self._update_readout(t1_us, coarse, explained, in_cand, ~hot)
        if rate * (t1_us - t0_us) * 1e-6 >= self.cfg.hot_pixels.min_motion_px * cam.ifov_rad:
            self.hot.update(pix)
        self.stats = WindowStats(
            n_events=int(events.size),
            n_in_field=int(in_field.sum()),
            n_hot=int(hot.sum()),
            n_explained=int(explained.sum()),
            n_proposal=int(prop.size),
            sub_us=int(sub_us),
            rate_rad_s=float(rate),
        )
        return candidates

    # ----------------------------------------------------------------- internals
    def _moving_bins(self, poses: PoseTrack, b_first: int, b_last: int) -> np.ndarray:
        """(nb,) bool: the camera's angular rate over each bin exceeds the moving rate."""
        pc = self.cfg.persistence
        edges = self._t_origin_us + pc.bin_us * np.arange(b_first, b_last + 2, dtype=np.int64)
        edges = np.clip(edges, poses.t0_us, poses.t1_us)
        if poses.t1_us <= poses.t0_us:
            return np.zeros(b_last - b_first + 1, bool)
        R = poses.rotations
        from scipy.spatial.transform import Slerp

        if len(poses) < 2:
            return np.zeros(b_last - b_first + 1, bool)
        rot = Slerp(poses.t_us.astype(float), R)(edges.astype(float))
        ang = (rot[:-1].inv() * rot[1:]).magnitude()
        dt = np.maximum(np.diff(edges), 1) * 1e-6
        return ang / dt >= math.radians(pc.moving_rate_deg_s)

    def _persistence(
        self, cells: np.ndarray, coarse: np.ndarray, b_now: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Prior persistence ratio (n,) float32 and trust flag (n,) bool at bin ``b_now``."""
        pc = self.cfg.persistence
        lag = b_now - self._last_bin[cells].astype(np.int64)
        fired = _aligned(self._fired[cells], lag)
        obs = _aligned(self._obs[coarse], np.full(1, b_now - (self._bin_done or 0)))
        obs &= np.uint32((1 << pc.n_bins) - 1)
        n_obs = np.bitwise_count(obs)
        p = np.bitwise_count(fired & obs).astype(np.float32) / np.maximum(n_obs, 1)
        return p, n_obs >= pc.min_observed_bins

    def _update_cells(
        self, cells: np.ndarray, ev_bin: np.ndarray, b_first: int, b_last: int
    ) -> None:
        if cells.size == 0:
            return
        pc = self.cfg.persistence
        lo = int(cells.min())
        counts = np.bincount(cells - lo)
        touched = np.flatnonzero(counts) + lo
        lb = self._last_bin[touched].astype(np.int64)
        self._fired[touched] = _aligned(self._fired[touched], b_last - lb)
        decay = np.exp(-np.clip(b_last - lb, 0, None) * (pc.bin_us * 1e-6 / pc.count_tau_s))
        self._count[touched] = self._count[touched] * decay.astype(np.float32) + counts[
            touched - lo
        ].astype(np.float32)
        self._last_bin[touched] = b_last
        # OR this window's bins in, one contiguous (time-sorted) slice per bin
        bounds = np.searchsorted(ev_bin, np.arange(b_first, b_last + 2), side="left")
        for k in np.flatnonzero(bounds[1:] > bounds[:-1]):
            lag = b_last - (b_first + int(k))
            if lag < 32:
                self._fired[cells[bounds[k] : bounds[k + 1]]] |= np.uint32(1 << lag)

    def _book_coverage(
        self, poses: PoseTrack, b_first: int, b_last: int, moving_bins: np.ndarray
    ) -> None:
        """Mark coarse cells fully in view during each bin (observed; observed while moving)."""
        pc, cam = self.cfg.persistence, self.camera
        start = b_first if self._bin_done is None else max(b_first, self._bin_done + 1)
        if start > b_last:
            return
        if self._bin_done is not None:  # age the ring to the bin before `start`
            self._obs = _aligned(self._obs, np.full(1, start - 1 - self._bin_done))
        mids = self._t_origin_us + pc.bin_us * np.arange(start, b_last + 1) + pc.bin_us // 2
        mids = np.clip(mids, poses.t0_us, poses.t1_us)
        R = poses.at(mids)  # (nb, 3, 3)
        axis = R[:, :, 2].mean(axis=0)
        axis /= np.linalg.norm(axis)
        spread = float(np.arccos(np.clip(R[:, :, 2] @ axis, -1, 1)).max())
        margin = 1.5 * (self.coarse.d_az + self.coarse.d_el)
        near = np.flatnonzero(
            self.coarse.rays_W @ axis >= math.cos(self._half_diag_rad + spread + margin)
        )
        rays = self.coarse.rays_W[near]
        K = cam.K
        # a coarse cell counts as in view when any part of it is (centre within half a cell)
        pad = -0.5 * self.coarse.d_az * cam.focal_px
        for i, b in enumerate(range(start, b_last + 1)):
            if i or self._bin_done is not None:
                self._obs <<= np.uint32(1)
            rc = rays @ R[i]
            z = rc[:, 2]
            with np.errstate(divide="ignore", invalid="ignore"):
                u = K[0, 0] * rc[:, 0] / z + K[0, 2]
                v = K[1, 1] * rc[:, 1] / z + K[1, 2]
            vis = (z > 0) & (u >= pad) & (u <= cam.width - 1 - pad)
            vis &= (v >= pad) & (v <= cam.height - 1 - pad)
            seen = near[vis]
            self._last_observed_us[seen] = int(mids[i])
            if moving_bins[b - b_first]:
                self._obs[seen] |= np.uint32(1)
        self._bin_done = b_last

    def _update_readout(
        self,
        t_us: int,
        coarse: np.ndarray,
        explained: np.ndarray,
        in_cand: np.ndarray,
        valid: np.ndarray,
    ) -> None:
        tau = self.cfg.persistence.readout_tau_s
        dt = 0.0 if self._rd_t_us is None else max(0.0, (t_us - self._rd_t_us) * 1e-6)
        f = np.float32(math.exp(-dt / tau))
        gain = np.float32(1.0 / tau)  # decayed sums of events become rates [events/s]
        ok = (coarse >= 0) & valid
        n = self.coarse.size
        for arr, sel in (
            (self._rd_events, ok),
            (self._rd_background, ok & explained),
            (self._rd_transient, ok & in_cand),
        ):
            arr *= f
            arr += gain * np.bincount(coarse[sel], minlength=n).astype(np.float32)
        self._rd_t_us = t_us

    # ----------------------------------------------------------------- feedback and queries
    def protect(self, az_rad: float, el_rad: float, radius_rad: float, until_us: int) -> None:
        """Keep the cells within ``radius_rad`` of a bearing out of the background (e.g. a
        confirmed track) until ``until_us``."""
        if self._t_origin_us is None:
            return
        n = max(3, int(math.ceil(2 * radius_rad / self.grid.cell_rad)) * 2 + 1)
        d = np.linspace(-radius_rad, radius_rad, n)
        daz, del_ = np.meshgrid(d / max(math.cos(el_rad), 1e-6), d)
        inside = (daz * math.cos(el_rad)) ** 2 + del_**2 <= radius_rad**2
        idx = self.grid.index(az_rad + daz[inside], el_rad + del_[inside])
        idx = np.unique(idx[idx >= 0])
        until = np.int32(self._bin(until_us))
        self._protect_until[idx] = np.maximum(self._protect_until[idx], until)

    def release(self, candidate: Candidate) -> None:
        """Let a rejected candidate's cells be absorbed as background from now on."""
        if self.t_us is None:
            return
        idx = self.grid.index(*self._ray_bearing_box(candidate))
        self._protect_until[idx[idx >= 0]] = _NEVER

    def _ray_bearing_box(self, c: Candidate) -> tuple[np.ndarray, np.ndarray]:
        r = max(c.extent_px, 1) * self.camera.ifov_rad
        d = np.linspace(-r, r, 2 * int(r / self.grid.cell_rad + 1) + 1)
        daz, del_ = np.meshgrid(d / max(math.cos(c.el_rad), 1e-6), d)
        return c.az_rad + daz.ravel(), c.el_rad + del_.ravel()

    def persistence_at(self, az_rad, el_rad) -> np.ndarray:
        """Current persistence ratio of the cells at bearings ``(az_rad, el_rad)`` (NaN
        outside the field; 0 where the cell has not been observed while moving)."""
        az = np.atleast_1d(np.asarray(az_rad, np.float64))
        el = np.atleast_1d(np.asarray(el_rad, np.float64))
        cells = self.grid.index(az, el)
        coarse = self.coarse.index(az, el)
        out = np.full(az.shape, np.nan, np.float32)
        ok = (cells >= 0) & (coarse >= 0)
        if self._bin_done is None or not ok.any():
            return np.where(ok, 0.0, np.nan).astype(np.float32)
        p, _ = self._persistence(cells[ok], coarse[ok], self._bin_done)
        out[ok] = p
        return out

    def count_at(self, az_rad, el_rad) -> np.ndarray:
        """Decayed event count of the cells at the given bearings (as of their last update)."""
        cells = self.grid.index(np.atleast_1d(az_rad), np.atleast_1d(el_rad))
        return np.where(cells >= 0, self._count[np.maximum(cells, 0)], np.nan)

    def last_seen_us_at(self, az_rad, el_rad) -> np.ndarray:
        """Time [us] of the newest bin in which the cells fired (int64; -1 if never)."""
        cells = self.grid.index(np.atleast_1d(az_rad), np.atleast_1d(el_rad))
        lb = self._last_bin[np.maximum(cells, 0)].astype(np.int64)
        origin = self._t_origin_us or 0
        t = origin + lb * self.cfg.persistence.bin_us
        return np.where((cells >= 0) & (lb > _NEVER), t, -1)

    def readout(
        self,
        channels: tuple[str, ...] = READOUT_CHANNELS,
        *,
        since_cap_s: float = 60.0,
    ) -> np.ndarray:
        """Dense polar readout over the field of regard: (C, n_el, n_az) float32.

        Row 0 is the top (highest elevation), column 0 the lowest azimuth; the grid is
        :attr:`coarse` (``grid.coarse_deg`` cells). Channels: see :data:`READOUT_CHANNELS`.
        """
        shape = self.coarse.shape
        out = np.empty((len(channels), *shape), np.float32)
        for i, name in enumerate(channels):
            out[i] = self._channel(name, since_cap_s).reshape(shape)
        return out

    def _channel(self, name: str, since_cap_s: float) -> np.ndarray:
        if name == "events":
            return self._rd_events
        if name == "persistence":
            return np.where(
                self._rd_events > 0, self._rd_background / np.maximum(self._rd_events, 1e-9), 0
            ).astype(np.float32)
        if name == "transient":
            return self._rd_transient
        seen = self._last_observed_us > np.iinfo(np.int64).min
        if name == "observed":
            return seen.astype(np.float32)
        if name == "since_observed_s":
            now = self.t_us if self.t_us is not None else 0
            dt = (now - np.where(seen, self._last_observed_us, now)) * 1e-6
            return np.where(seen, np.minimum(dt, since_cap_s), since_cap_s).astype(np.float32)
        raise ValueError(f"unknown readout channel {name!r} (valid: {', '.join(READOUT_CHANNELS)})")

    def bearing_rays(self, az_rad, el_rad) -> np.ndarray:
        """World rays of bearings (convenience for callers that protect by ray)."""
        return ray_of_bearing(az_rad, el_rad)
