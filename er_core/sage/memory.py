"""SAGE scene memory: events anchored to world bearings, persistence, candidate proposal.

Design notes. Under active scanning a static edge fires whenever the camera sweeps across it
and stays quiet in a dwell, while a drone fires in dwells too (propellers) and is new or
moving relative to the memory. The memory therefore keeps, per equal-area bearing cell, a
ring of the bins in which the cell fired, and compares it with the bins in which the cell
was *observed while the camera moved* (kept on the coarse coverage grid). The
**persistence ratio** is ``|fired & observed_moving| / |observed_moving|`` over the ring: a
swept background bearing scores near 1 on every pass; a bearing a target has left, or has
never occupied, scores low. An event is *explained* by the memory only when its cell's
ratio (from windows before this one) reaches ``background_ratio`` with enough observations,
the camera is moving at that instant (static structure cannot fire otherwise), and the cell
is not protected.

What the ring advances with (``persistence.ring``):

* ``observed`` (the default): the cell's ring holds its coarse cell's newest ``n_bins``
  *observed-while-moving bins*, however long ago, so a bearing that fires on every pass is
  background after a few passes whatever the scan pattern (continuous sweeps, short sweeps
  between long dwells, random slews). Every event is written, proposed or not; protection
  (below) gates only the explanation, so a compact feature (a distant light, a pole top)
  that is proposed on its first pass has its history when the protection ends. A second
  ring does the same over the bins observed while the camera is *still* (it has stayed
  within the cone of ``still_rate_deg_s`` for ``still_settle_us``: a settling gimbal still
  fires edges): static structure cannot fire then, so a cell that fires (two or more
  events in a bin: one is background activity or an unlearnt hot pixel's spike) in
  ``still_ratio`` of those is a source of its own (a hovering drone, a flicker) and is
  never explained, even while the camera sweeps over it. An anchored bearing is uncertain
  by about a pixel (pixel quantisation, the fast path's rotation bound), so a point near a
  cell edge fires either cell from pass to pass; the explanation also reads the cell across
  the nearer edge within that margin.
* ``time`` (the env v0 ids): the ring holds the newest ``n_bins`` time bins (320 ms), and
  the events of proposed or protected cells are not written. With dwells longer than the
  ring, the previous pass has left it before the next one starts, so compact features are
  proposed on every pass (issue 19's finding; ``tests/sage/test_sage_compact.py``).

Either way:

* in a dwell nothing is explained, so a hovering drone is proposed (hot pixels are removed by
  the image-plane map instead);
* the cells of a *new* candidate stay protected for ``protect_hold_us``, long enough for the
  verifier to see several windows. Protection from proposal is granted once per cell;
  afterwards a bearing that keeps firing whenever the camera sweeps over it is absorbed
  like any background. Only the verifier's feedback, :meth:`SceneMemory.protect` (a
  confirmed track), keeps a persistent bearing such as a drone hovering in the sweep out
  of the background for longer (with the ``observed`` ring, firing while still does too);
  a slowly moving target keeps reaching new cells anyway;
* in the very first pass over a region nothing is known yet; extended structure is then
  rejected by the proposal's size gate, and absorbed into the memory for the next window.

Cost per event: a direction lookup and one rotation per sub-window (error bound in
``er_core.pose``), two vectorised arctan2, and one compiled pass each for the explanation
and the memory write (``er_core.sage.cells``, each with a numpy reference); no per-event
Python and no per-event slerp.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from er_core.camera import CameraModel
from er_core.events import searchsorted_left, validate_events
from er_core.pose import PoseTrack, bearing_of, ray_of_bearing, sub_window_us
from er_core.sage.anchoring import anchor_events
from er_core.sage.canvas import canvas_cells_projected
from er_core.sage.cells import (
    NEVER,
    absorb_events,
    absorb_observed,
    bearing_cells,
    explain_events,
    explain_observed,
    grid_args,
    persistence_ratio,
    ring_ratio,
    unpack_state,
)
from er_core.sage.clustering import Scratch
from er_core.sage.config import SageConfig
from er_core.sage.coverage import Coverage
from er_core.sage.grid import PolarGrid, SphereGrid
from er_core.sage.hotpixels import HotPixelMap
from er_core.sage.proposal import components_on_canvas
from er_core.sage.readout import READOUT_CHANNELS, PolarReadout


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


@dataclass
class Anchored:
    """One window's events in world bearings: the anchoring stage's output."""

    t: np.ndarray  # (n,) int64 [us]
    pix: np.ndarray  # (n,) int64 flat pixel index y*W + x
    dirs_W: np.ndarray  # (3, n) float32 world directions (not normalised)
    cells: np.ndarray  # (n,) int32 fine cell, -1 outside the field (int64: grids >= 2**31)
    coarse: np.ndarray  # (n,) int32 coarse (coverage / readout) cell, -1 outside
    az: np.ndarray  # (n,) float32 bearing [rad]
    el: np.ndarray  # (n,) float32
    bounds: np.ndarray  # (nb + 1,) event index bounds of the window's bins
    b_first: int
    b_last: int
    t0_us: int
    t1_us: int
    t_ref: int
    rate: float  # largest bin-averaged angular rate in the window [rad/s]
    sub_us: int
    moving_bins: np.ndarray  # (nb,) bool: the camera turns faster than the moving rate
    still_bins: np.ndarray  # (nb,) bool: the camera has settled (ring "observed"; else False)
    shift_rad: float  # largest attitude change from the window's start [rad]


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
    anchor_s: float = 0.0  # wall time: pixel -> bearing cells
    explain_s: float = 0.0  # prior persistence, explanation
    proposal_s: float = 0.0  # motion-compensated image, clustering, candidates
    update_s: float = 0.0  # memory, coverage, readout, hot pixels

    @classmethod
    def of(cls, w: Anchored, hot, explained, prop, stage_s: np.ndarray) -> WindowStats:
        """Counts of an anchored window, and the (4,) wall times [s] of its stages."""
        return cls(
            n_events=int(w.t.size),
            n_in_field=int(np.count_nonzero(w.cells >= 0)),
            n_hot=int(np.count_nonzero(hot)),
            n_explained=int(np.count_nonzero(explained)),
            n_proposal=int(prop.size),
            sub_us=w.sub_us,
            rate_rad_s=w.rate,
            anchor_s=float(stage_s[0]),
            explain_s=float(stage_s[1]),
            proposal_s=float(stage_s[2]),
            update_s=float(stage_s[3]),
        )


class SceneMemory:
    """Bearing-indexed scene memory over a field of regard, and SAGE candidate proposal.

    Args:
        camera: the calibrated camera.
        config: SAGE parameters (default: ``SageConfig.default()``, the packaged YAML).
    """

    def __init__(self, camera: CameraModel, config: SageConfig | None = None) -> None:
        self.camera = camera
        self.cfg = config or SageConfig.default()
        g, pc = self.cfg.grid, self.cfg.persistence
        az = tuple(math.radians(a) for a in g.field_az_deg)
        el = tuple(math.radians(e) for e in g.field_el_deg)
        self.grid = SphereGrid(az, el, math.radians(g.cell_deg))
        self.coarse = PolarGrid(az, el, math.radians(g.coarse_deg))
        self.coverage = Coverage(camera, self.coarse, pc.bin_us)
        self.readout_sums = PolarReadout(self.coarse.size, pc.readout_tau_s)
        self._scratch = Scratch()
        # the anchoring's uncertainty (pixel quantisation + the rotation bound) as a fraction
        # of a fine cell: the explanation's neighbour margin (ring "observed")
        margin = (self.cfg.max_rotation_err_px + 0.5) * camera.ifov_rad / self.grid.cell_rad
        self._grid_args = grid_args(self.grid, self.coarse, min(margin, 0.5))
        self.reset()

    # ----------------------------------------------------------------- state
    def reset(self) -> None:
        """Forget everything (a new episode)."""
        n = self.grid.size
        # (cells,) uint64 per cell, one memory access per event: the low 32 bits are the bins
        # in which the cell fired (bit k = k bins before the newest), the high 32 bits that
        # newest bin (offset by 2**31).
        self._state = np.zeros(n, np.uint64)  # == pack_state(NEVER, 0): zero pages until touched
        # ring "observed": the same layout with slots (the coarse cell's observed bins) for
        # bins; _state holds the moving slots, _still the still ones, side by side so that
        # an event reads both from one cache line; _last_bin the newest bin in which the
        # cell fired, minus NEVER (0 = never)
        if self.cfg.persistence.ring == "observed":
            rings = np.zeros((n, 2), np.uint64)
            self._state, self._still = rings[:, 0], rings[:, 1]
        else:
            self._still = np.zeros(0, np.uint64)
        self._last_bin = np.zeros(n if self.cfg.persistence.ring == "observed" else 0, np.int32)
        # (cells,) event count scaled by exp(+t/tau) from _count_ref_us: decay costs nothing
        # per event (a scalar-weight add.at), and reading multiplies by exp(-t/tau).
        self._count = np.zeros(n, np.float32)
        self._count_ref_us: int | None = None
        # (cells,) bin until which the cell stays out of the background, stored minus NEVER
        # so that 0 = never protected (a first proposal may protect it)
        self._protect = np.zeros(n, np.int32)
        self.coverage.reset()
        self.readout_sums.reset()
        self._t_origin_us: int | None = None
        # attitudes at the newest bin edges (bin index of each edge), for the still test
        self._edge_bins = np.zeros(0, np.int64)
        self._edge_R = np.zeros((0, 3, 3))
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
        clock = [time.perf_counter()]
        w = self.anchor(events, poses, t0_us, t1_us)
        clock.append(time.perf_counter())
        hot = self.hot.is_hot(w.pix)
        explained = self._explain(w, hot, slice(None), prior=False)[2]
        prop = np.flatnonzero(~explained & ~hot)  # events left to the proposal
        clock.append(time.perf_counter())
        candidates, in_cand = self._propose(w, poses, prop, hot)
        clock.append(time.perf_counter())
        # ring "time": candidate and protected events stay out of the background; ring
        # "observed": they are recorded, and protection gates the explanation only
        self._protect_candidates(w, candidates)
        self._write(w, poses, hot)
        self.readout_sums.add(w.t1_us, w.coarse, explained, in_cand, hot)
        if w.shift_rad >= self.cfg.hot_pixels.min_motion_px * self.camera.ifov_rad:
            self.hot.update(w.pix)
        clock.append(time.perf_counter())
        self.stats = WindowStats.of(w, hot, explained, prop, np.diff(clock))
        return candidates

    def integrate(
        self,
        events: np.ndarray,
        poses: PoseTrack,
        *,
        t0_us: int | None = None,
        t1_us: int | None = None,
    ) -> None:
        """Anchor a window's events and write them all into the memory, proposing nothing
        (e.g. to pre-load the background from a recorded sweep)."""
        w = self.anchor(events, poses, t0_us, t1_us)
        self._write(w, poses, self.hot.is_hot(w.pix))

    # ----------------------------------------------------------------- stages
    def _window_span(
        self, events: np.ndarray, poses: PoseTrack, t0_us: int | None, t1_us: int | None
    ) -> tuple[int, int]:
        """Validated window bounds [t0_us, t1_us) (defaults: the events' span, else the
        poses'); the first window sets the bins' time origin."""
        cam = self.camera
        validate_events(events, cam.width, cam.height)
        if t0_us is None:
            t0_us = int(events["t"][0]) if events.size else poses.t0_us
        if t1_us is None:
            t1_us = int(events["t"][-1]) + 1 if events.size else poses.t1_us
        t0_us, t1_us = int(t0_us), int(max(t1_us, t0_us + 1))
        if events.size and (events["t"][0] < t0_us or events["t"][-1] >= t1_us):
            raise ValueError(
                f"events span [{int(events['t'][0])}, {int(events['t'][-1])}] us, outside the "
                f"window [{t0_us}, {t1_us}) us"
            )
        if self._t_origin_us is None:
            bin_us = self.cfg.persistence.bin_us
            self._t_origin_us = t0_us - t0_us % bin_us
        return t0_us, t1_us

    def anchor(
        self, events: np.ndarray, poses: PoseTrack, t0_us: int | None, t1_us: int | None
    ) -> Anchored:
        """The anchoring stage of :meth:`process`: pixel -> ray (table) -> world (one
        rotation per sub-window) -> bearing cells; sets :attr:`t_us` to the window's
        reference time. Public so that benchmarks can time it alone."""
        cam, pc = self.camera, self.cfg.persistence
        t0_us, t1_us = self._window_span(events, poses, t0_us, t1_us)
        self.t_us = t_ref = (t0_us + t1_us) // 2
        b_first, b_last = int(self._bin(t0_us)), int(self._bin(t1_us - 1))
        bin_rate, shift, R_edges = self._bin_motion(poses, b_first, b_last)
        rate = float(bin_rate.max())
        sub_us = sub_window_us(rate, self.cfg.max_rotation_err_px * cam.ifov_rad, t1_us - t0_us)
        t = events["t"]
        sub_edges, R_sub = poses.sub_window_rotations(t0_us, t1_us, sub_us)
        dirs_W, pix, az, el = anchor_events(cam, events, sub_edges, R_sub)
        observed = pc.ring == "observed"
        cells, coarse = bearing_cells(self.grid, self.coarse, az, el, of_cell=observed)
        edges = self._t_origin_us + pc.bin_us * np.arange(b_first, b_last + 2, dtype=np.int64)
        return Anchored(
            t=t, pix=pix, dirs_W=dirs_W, cells=cells, coarse=coarse, az=az, el=el,
            bounds=searchsorted_left(t, edges), b_first=b_first, b_last=b_last, t0_us=t0_us,
            t1_us=t1_us, t_ref=t_ref, rate=rate, sub_us=int(sub_us),
            moving_bins=bin_rate >= math.radians(pc.moving_rate_deg_s),
            still_bins=self._settled_bins(R_edges, b_first) if observed else
            np.zeros(b_last - b_first + 1, bool), shift_rad=shift,
        )  # fmt: skip

    def _settled_bins(self, R_edges: np.ndarray, b_first: int) -> np.ndarray:
        """(nb,) bool: bins at whose end the camera has stayed within the cone it sweeps at
        ``still_rate_deg_s`` in ``still_settle_us`` (edges of earlier windows included).

        A settling gimbal moves the image enough to fire static edges, and the still ring
        must see only a camera that cannot; over a bin, encoder noise alone reads as ~0.15
        deg/s, over the settle time it is ten times smaller (the cone test)."""
        pc = self.cfg.persistence
        settle = max(1, pc.still_settle_us // pc.bin_us)
        cone = math.radians(pc.still_rate_deg_s) * settle * pc.bin_us * 1e-6
        e_bins = np.arange(b_first, b_first + R_edges.shape[0])
        keep = self._edge_bins < b_first
        bins = np.concatenate([self._edge_bins[keep], e_bins])
        R = np.concatenate([self._edge_R[keep], R_edges])
        out = np.zeros(R_edges.shape[0] - 1, bool)
        for k in range(out.size):
            end = bins.size - R_edges.shape[0] + k + 1  # index of bin k's closing edge
            lo = end - settle
            if lo < 0 or bins[end] - bins[lo] != settle:
                continue  # not enough contiguous history
            tr = np.einsum("ij,nij->n", R[end], R[lo:end])
            out[k] = np.arccos(np.clip((tr - 1) / 2, -1.0, 1.0)).max() < cone
        self._edge_bins, self._edge_R = bins[-(settle + 1) :], R[-(settle + 1) :]
        return out

    def _bin_motion(self, poses: PoseTrack, b_first: int, b_last: int) -> tuple[np.ndarray, float]:
        """Per-bin mean angular rate (nb,) [rad/s], from the attitudes at the bins' edges,
        the largest attitude change from the first edge [rad], and those attitudes.

        Rates over a whole 10 ms bin, not between consecutive feedback samples: encoder
        noise of a still gimbal divided by a 1 ms sample interval looks like several deg/s
        of motion, over a bin it is ten times smaller."""
        pc = self.cfg.persistence
        edges = self._t_origin_us + pc.bin_us * np.arange(b_first, b_last + 2, dtype=np.int64)
        R = poses.at(np.clip(edges, poses.t0_us, poses.t1_us))  # (nb + 1, 3, 3)
        rel = np.einsum("nji,njk->nik", R[:-1], R[1:])  # R_a^T R_b
        tr = np.clip((np.trace(rel, axis1=1, axis2=2) - 1) / 2, -1.0, 1.0)
        rate = np.arccos(tr) / (pc.bin_us * 1e-6)
        tr0 = np.clip((np.einsum("ij,nij->n", R[0], R) - 1) / 2, -1.0, 1.0)
        return rate, float(np.arccos(tr0).max()), R

    def _explain(self, w: Anchored, hot: np.ndarray, sel: slice | np.ndarray, prior: bool):
        """Prior persistence (m,) float32, its trust (m,) bool, and whether the memory (as of
        the windows before this one) explains each event as background (m,) bool, for the
        events ``sel`` (all: ``slice(None)``, or sorted indices: a candidate's). Each event's
        values depend only on it and the memory, so a subset's are those of a whole pass;
        without ``prior`` (ring "observed"), p and known are None and the pass costs less."""
        pc, cov = self.cfg.persistence, self.coverage
        bounds = w.bounds if isinstance(sel, slice) else np.searchsorted(sel, w.bounds)
        if pc.ring == "observed":
            return explain_observed(
                w.cells[sel], w.coarse[sel], w.az[sel], w.el[sel], self._grid_args, bounds,
                self._state, self._still, cov.n_moving, cov.n_still, self._protect,
                w.moving_bins, hot[sel], w.b_first, pc.n_bins, pc.background_ratio,
                pc.min_observed_bins, pc.still_ratio, prior=prior,
            )  # fmt: skip
        return explain_events(
            w.cells[sel], w.coarse[sel], bounds, self._state, cov.observed, self._protect,
            w.moving_bins, hot[sel], w.b_first, pc.n_bins, pc.background_ratio,
            pc.min_observed_bins,
        )  # fmt: skip

    def _propose(self, w: Anchored, poses: PoseTrack, prop: np.ndarray, hot: np.ndarray):
        """Candidates from the ``prop`` events on the motion-compensated image at the
        window's reference attitude, and the (n,) bool mask of their events."""
        cam, cfg = self.camera, self.cfg.proposal
        R_ref = poses.at([min(max(w.t_ref, poses.t0_us), poses.t1_us)])[0]
        canvas = canvas_cells_projected(
            w.dirs_W, prop, R_ref, cam.intrinsics, cam.width, cam.height, cfg.cell_px,
            cfg.max_canvas_px,
        )  # fmt: skip
        candidates: list[Candidate] = []
        in_cand = np.zeros(w.t.size, bool)
        for comp in components_on_canvas(canvas, cfg, self._scratch):
            idx = prop[comp.members]
            in_cand[idx] = True
            # np.take, not dirs_W[:, idx] (numpy's mixed slice / index gather is ~10x
            # slower); in Fortran order, the layout (and so the summation order) that
            # the indexing gave
            ray = np.take(w.dirs_W, idx, axis=1).astype(np.float64, order="F").sum(axis=1)
            c_az, c_el = bearing_of(ray / np.linalg.norm(ray))
            p_prior, known, _ = self._explain(w, hot, idx, prior=True)
            candidates.append(
                Candidate(
                    bbox=comp.bbox, az_rad=float(c_az), el_rad=float(c_el), t_us=w.t_ref,
                    support=int(idx.size),
                    persistence=float(np.mean(np.where(known, p_prior, 0.0))),
                    roi_t_us=w.t[idx].copy(), event_index=idx, extent_px=comp.extent_px,
                )
            )  # fmt: skip
        return candidates, in_cand

    def _protect_candidates(self, w: Anchored, candidates: list[Candidate]) -> None:
        """Protect the cells of this window's candidates for ``protect_hold_us``, once per
        cell (a cell protected before keeps its protection, or its release)."""
        if not candidates:
            return
        hold = max(1, self.cfg.proposal.protect_hold_us // self.cfg.persistence.bin_us)
        cc = w.cells[np.concatenate([c.event_index for c in candidates])]
        cc = cc[cc >= 0]
        fresh = cc[self._protect[cc] == 0]
        self._protect[fresh] = w.b_last + hold - NEVER

    def _write(self, w: Anchored, poses: PoseTrack, hot: np.ndarray) -> None:
        """The memory write of a window: its coverage and its events (hot-pixel events and
        events outside the field are never written).

        Ring "time": events in cells protected at the event's bin (before this window or
        freshly by its candidates) are left out too. Ring "observed": every event goes into
        its cell's moving or still ring at the slot of its bin, booked chunk by chunk (at
        most 63 bins each) so that each bin's slot is known."""
        pc, cov = self.cfg.persistence, self.coverage
        gain = self._count_gain(w.b_last)
        if pc.ring == "time":
            absorb_events(
                self._state, self._count, w.cells, w.bounds, self._protect, hot, w.b_first,
                w.b_last, gain,
            )  # fmt: skip
            cov.book(poses, self._t_origin_us, w.b_first, w.b_last, w.moving_bins)
            return
        for k0 in range(0, w.b_last - w.b_first + 1, 63):
            k1 = min(k0 + 63, w.b_last - w.b_first + 1)
            cov.book(
                poses, self._t_origin_us, w.b_first + k0, w.b_first + k1 - 1,
                w.moving_bins[k0:k1], w.still_bins[k0:k1],
            )  # fmt: skip
            i0, i1 = int(w.bounds[k0]), int(w.bounds[k1])
            absorb_observed(
                self._state, self._still, self._last_bin, self._count, w.cells[i0:i1],
                w.coarse[i0:i1], w.bounds[k0 : k1 + 1] - i0, hot[i0:i1], cov.n_moving,
                cov.n_still, cov.win_moving, cov.win_still, w.moving_bins[k0:k1],
                w.still_bins[k0:k1], w.b_first + k0, gain,
            )  # fmt: skip

    def _count_gain(self, b_last: int) -> float:
        """The count increment of an event up to bin ``b_last``: counts are stored scaled by
        exp(+t/tau) from ``_count_ref_us`` (renormalised before float32 overflows)."""
        pc = self.cfg.persistence
        t_last = self._t_origin_us + (b_last + 1) * pc.bin_us
        if self._count_ref_us is None:
            self._count_ref_us = t_last
        gain = (t_last - self._count_ref_us) * 1e-6 / pc.count_tau_s
        if gain > 40.0:
            self._count *= np.float32(math.exp(-gain))
            self._count_ref_us, gain = t_last, 0.0
        return math.exp(gain)

    # ----------------------------------------------------------------- feedback and queries
    def protect(self, az_rad: float, el_rad: float, radius_rad: float, until_us: int) -> None:
        """Keep the cells within ``radius_rad`` of a bearing out of the background (e.g. a
        confirmed track) until ``until_us``."""
        if self._t_origin_us is None:
            return
        n = max(3, math.ceil(2 * radius_rad / self.grid.cell_rad) * 2 + 1)
        d = np.linspace(-radius_rad, radius_rad, n)
        daz, del_ = np.meshgrid(d / max(math.cos(el_rad), 1e-6), d)
        inside = (daz * math.cos(el_rad)) ** 2 + del_**2 <= radius_rad**2
        idx = self.grid.index(az_rad + daz[inside], el_rad + del_[inside])
        idx = np.unique(idx[idx >= 0])
        until = np.int32(self._bin(until_us))
        self._protect[idx] = np.maximum(self._protect[idx], until - NEVER)

    def release(self, candidate: Candidate) -> None:
        """Let a rejected candidate's cells be absorbed as background from now on."""
        if self.t_us is None:
            return
        idx = self.grid.index(*self._ray_bearing_box(candidate))
        self._protect[idx[idx >= 0]] = 1  # in the past, and never re-protected by proposals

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
        b_now = self.coverage.bin_done
        if b_now is None or not ok.any():
            return np.where(ok, 0.0, np.nan).astype(np.float32)
        pc = self.cfg.persistence
        if pc.ring == "observed":
            _, coarse = bearing_cells(self.grid, self.coarse, az, el, of_cell=True)
            ok &= coarse >= 0
            out[ok] = ring_ratio(
                self._state[cells[ok]], self.coverage.n_moving[coarse[ok]], pc.n_bins
            )
            return out
        p, _ = persistence_ratio(
            self._state, self.coverage.observed, cells[ok], coarse[ok], b_now, pc.n_bins,
            pc.min_observed_bins,
        )  # fmt: skip
        out[ok] = p
        return out

    def count_at(self, az_rad, el_rad) -> np.ndarray:
        """Decayed event count of the cells at the given bearings (as of their last update)."""
        cells = self.grid.index(np.atleast_1d(az_rad), np.atleast_1d(el_rad))
        if self._count_ref_us is None or self.t_us is None:
            return np.where(cells >= 0, 0.0, np.nan)
        tau = self.cfg.persistence.count_tau_s
        scale = math.exp(-(self.t_us - self._count_ref_us) * 1e-6 / tau)
        return np.where(cells >= 0, self._count[np.maximum(cells, 0)] * scale, np.nan)

    def last_seen_us_at(self, az_rad, el_rad) -> np.ndarray:
        """Time [us] of the newest bin in which the cells fired (int64; -1 if never)."""
        cells = self.grid.index(np.atleast_1d(az_rad), np.atleast_1d(el_rad))
        if self.cfg.persistence.ring == "observed":
            lb = self._last_bin[np.maximum(cells, 0)].astype(np.int64) + NEVER
        else:
            lb, _ = unpack_state(self._state[np.maximum(cells, 0)])
        origin = self._t_origin_us or 0
        t = origin + lb * self.cfg.persistence.bin_us
        return np.where((cells >= 0) & (lb > NEVER), t, -1)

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
        now = self.t_us if self.t_us is not None else 0
        seen_us = self.coverage.last_observed_us
        out = np.empty((len(channels), *shape), np.float32)
        for i, name in enumerate(channels):
            out[i] = self.readout_sums.channel(name, seen_us, now, since_cap_s).reshape(shape)
        return out

    def bearing_rays(self, az_rad, el_rad) -> np.ndarray:
        """World rays of bearings (convenience for callers that protect by ray)."""
        return ray_of_bearing(az_rad, el_rad)
