"""The EventRadar detector: SAGE candidates -> CHG-LISTA verification -> detections -> tracks.

>>> radar = EventRadar(camera)                      # SAGE + the shipped CHG-LISTA verifier
>>> detections = radar.process(events, poses)       # one window; state is kept between calls
>>> radar.tracks                                    # tracks with ids and confirmation times

Design notes: proposal and verification stay separate, as in the paper: the bbox and bearing
of a detection come from SAGE's support, the frequency and confidence from CHG-LISTA, and
the frequency evidence never moves the box. A candidate's confidence pools the verifier's
spectra of its bearing's recent windows (``er_core.evidence``; ``integration.windows: 1``
keeps the paper's per-window confidence, always in ``window_confidence``). Every candidate
becomes a ``Detection`` with its confidence (so AP can rank them); those at or above the
verifier's threshold are *accepted* and feed the tracker. A track is confirmed when it was
accepted in at least M of its last N windows with consistent bearings (a gate in degrees on
the sphere) *and* consistent frequencies (M of those hits within ``freq_tol`` of one
another's fundamental); its cells are then protected in the scene memory so that a
hovering drone is never absorbed into the background.

Why frequency consistency: at 1-1.5 km a drone's single-window confidence barely clears
clutter's (Scan-v0 validation logs: drone median 1.0-1.1, the best clutter candidates p99
1.6), so a per-window threshold that keeps bearing-only M-of-N tracks clean (2.0) confirms
drones only inside ~1 km. A rotor's blade-pass frequency is stable over a second (rotor
speed wanders ~1 %), while the peak a clutter ROI happens to show falls anywhere in the
40-800 Hz band: requiring M agreeing fundamentals is a far stronger test than M hits, and
lets the per-window threshold drop (see ``docs/env.md`` for the measured trade-off).
A frequency gate at proposal time exists only for the ablation (``frequency_gate_hz``).

Two vetoes keep the background's own periodic trains from being accepted. A static edge
swept across the sensor fires each pixel column in turn, a train at the image rate v that
the poses give at the candidate's bearing: ``crossing_veto_bins`` rejects fundamentals on
its lines. A drifting cloud's edge crosses at v plus its drift, which no pose gives, but an
edge swept past a pixel changes its brightness one way, so it fires one polarity, while a
periodic brightness (rotor, lamp, beacon) returns to its level every period and fires both:
``polarity_veto`` rejects ROIs whose events are that one-sided. Neither reads the verifier.
"""

from __future__ import annotations

import dataclasses
import math
import time
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from er_core.camera import CameraModel
from er_core.chg import HarmonicVerifier
from er_core.config import Defaults, load_section
from er_core.events import iter_windows
from er_core.evidence import EvidenceMemory, IntegrationConfig
from er_core.pose import PoseTrack, ray_of_bearing
from er_core.sage import READOUT_CHANNELS, Candidate, SageConfig, SceneMemory
from er_core.sage.baselines import FrameProposer, TileProposer
from er_core.sage.grid import PolarGrid
from er_core.tracker import Track, Tracker, TrackerConfig, TrackView

PROPOSERS = {"adaptive": SceneMemory, "frame": FrameProposer, "tile": TileProposer}
"""Proposal stages by name: SAGE (``adaptive``) and the ablation's two baselines."""


class Verifier(Protocol):
    threshold: float

    def verify_events(
        self,
        timestamps_us: list[np.ndarray],
        t0_us: Any,
        window_us: int,
        *,
        polarities: list[np.ndarray] | None = None,
    ) -> Any: ...


@dataclass(frozen=True)
class PipelineConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "pipeline")

    window_us: int  # decision window [us]
    max_verified: int  # candidates verified per window (SAGE ranks by support)
    threshold: float | None  # accept confidence >= this; None: the verifier's own
    frequency_gate_hz: tuple[float, float] | None  # ablation only: drop off-band
    proposal: Literal["adaptive", "frame", "tile"]  # ablation: proposal stage
    # reject a detection whose fundamental lies within this many frequency bins (1 /
    # window) of the static scene's pixel-crossing rate at its bearing (x 1/3, 1/2, 1..8,
    # CROSSING_RATIOS); 0: off
    crossing_veto_bins: float
    # reject a detection whose ROI events are more one-sided than this, |ON - OFF| /
    # (ON + OFF) over its bearing's pooled windows (er_core.evidence): a periodic
    # brightness (rotor, lamp, beacon) returns to its level every period, so it fires both
    # polarities about equally; a single edge swept across the pixels (the crossing trains
    # of drifting clouds, which the veto above cannot place) fires one. 1: off
    polarity_veto: float
    tracker: TrackerConfig
    # harmonic evidence pooled across windows per bearing (er_core.evidence); windows: 1 = off
    integration: IntegrationConfig

    @classmethod
    def from_yaml(cls, path: str | Path, section: str = "pipeline") -> PipelineConfig:
        return load_section(cls, path, section)


@dataclass
class Detection:
    """One verified candidate of a window."""

    bbox: tuple[int, int, int, int]  # (x0, y0, x1, y1) [px] at t_us, x1/y1 exclusive
    az_rad: float
    el_rad: float
    t_us: int  # the window's reference time
    freq_hz: float  # fundamental [Hz] of the ROI's train (or of its pooled evidence; NaN: none)
    confidence: float  # CHG-LISTA confidence, pooled over the bearing's recent windows
    support: int  # ROI events
    window_confidence: float = float("nan")  # this window's own CHG-LISTA confidence
    in_view: bool = True  # the box centre is inside the image at t_us (else: bearing only)
    accepted: bool = False  # confidence >= threshold
    track_id: int = -1  # the track it updated (accepted detections only)
    confirmed: bool = False  # that track is confirmed as of this window


@dataclass(frozen=True)
class DetectorSnapshot:
    """What the detector knows after a window, as a read-only value (``EventRadar.snapshot``).

    Consumers that only read (the env's observation, task book and renderer, baselines,
    evaluation) take this instead of reaching into the memory or the tracker.
    """

    t_us: int | None  # reference time of the latest window (None before the first) [us]
    threshold: float  # the detector's acceptance threshold on confidence [-]
    grid: PolarGrid  # geometry of ``polar`` (SAGE's coarse polar grid over the field)
    # (len(READOUT_CHANNELS), n_el, n_az) float32, read-only: SAGE's polar readout with
    # ``since_observed_s`` uncapped (inf: never observed)
    polar: np.ndarray
    detections: tuple[Detection, ...]  # the latest window's verified candidates (copies)
    tracks: tuple[TrackView, ...]  # live tracks, by id

    def channel(self, name: str) -> np.ndarray:
        """One readout channel (n_el, n_az) by name (``READOUT_CHANNELS``)."""
        return self.polar[READOUT_CHANNELS.index(name)]

    @property
    def confirmed(self) -> tuple[TrackView, ...]:
        """The live confirmed tracks."""
        return tuple(t for t in self.tracks if t.confirmed)


class EventRadar:
    """SAGE + CHG-LISTA + tracking, one window per :meth:`process` call.

    Args:
        camera: the calibrated camera.
        config: detector parameters; ``sage`` the scene memory's.
        verifier: anything with ``verify_events`` and ``threshold`` (default: the shipped
            CHG-LISTA, ``HarmonicVerifier.pretrained()``).
    """

    def __init__(
        self,
        camera: CameraModel,
        config: PipelineConfig | None = None,
        *,
        sage: SageConfig | None = None,
        verifier: Verifier | None = None,
    ) -> None:
        self.camera = camera
        self.cfg = config or PipelineConfig.default()
        if self.cfg.proposal not in PROPOSERS:
            raise ValueError(
                f"unknown proposal {self.cfg.proposal!r} (valid: {', '.join(PROPOSERS)})"
            )
        self.memory = PROPOSERS[self.cfg.proposal](camera, sage)
        self.verifier = verifier if verifier is not None else HarmonicVerifier.pretrained()
        self.threshold = float(
            self.verifier.threshold if self.cfg.threshold is None else self.cfg.threshold
        )
        self.tracker = Tracker(self.cfg.tracker)
        self.evidence = EvidenceMemory(self.verifier, self.cfg.integration, self.cfg.window_us)
        self.last_candidates: list[Candidate] = []
        self.last_detections: list[Detection] = []
        self.timing: dict[str, float] = {}  # wall time of the last window's stages [s]

    def reset(self) -> None:
        """Forget the scene memory and all tracks (a new recording or episode)."""
        self.memory.reset()
        self.tracker.reset()
        self.evidence.reset()
        self.last_candidates = []
        self.last_detections = []

    def snapshot(self) -> DetectorSnapshot:
        """The detector's state after the latest window, as a frozen value."""
        polar = self.memory.readout(READOUT_CHANNELS, since_cap_s=math.inf)
        polar.flags.writeable = False
        return DetectorSnapshot(
            t_us=self.memory.t_us,
            threshold=self.threshold,
            grid=self.memory.coarse,
            polar=polar,
            detections=tuple(dataclasses.replace(d) for d in self.last_detections),
            tracks=tuple(TrackView.of(t) for t in self.tracker.tracks.values()),
        )

    @property
    def tracks(self) -> list[Track]:
        """Every track so far (live and ended), by id."""
        return self.tracker.all_tracks()

    def process(
        self,
        events: np.ndarray,
        poses: PoseTrack,
        *,
        t0_us: int | None = None,
        t1_us: int | None = None,
    ) -> list[Detection]:
        """Detections of one window (all verified candidates, ranked by support)."""
        t_start = time.perf_counter()
        cands = self.memory.process(events, poses, t0_us=t0_us, t1_us=t1_us)
        t_sage = time.perf_counter()
        cands = cands[: self.cfg.max_verified]
        self.last_candidates = cands
        t_ref = self.memory.t_us
        if not cands:
            self.timing = {"sage_s": t_sage - t_start, "verify_s": 0.0}
            self._track(t_ref, [])
            self.last_detections = []
            return []
        w0 = int(events["t"][0]) if t0_us is None and events.size else int(t0_us or 0)
        w1 = int(events["t"][-1]) + 1 if t1_us is None and events.size else int(t1_us or w0 + 1)
        # the ROI polarities: the signed channel of the verifier's fundamental read-out
        polarities = [events["p"][c.event_index] for c in cands]
        res = self.verifier.verify_events(
            [c.roi_t_us for c in cands], w0, w1 - w0, polarities=polarities
        )
        pooled, pooled_freq = self.evidence.update(
            t_ref if t_ref is not None else w0,
            np.array([c.az_rad for c in cands]),
            np.array([c.el_rad for c in cands]),
            res.spectrum,
            res.confidence,
            polarity_counts(polarities) if self.cfg.polarity_veto < 1 else None,
        )
        self.timing = {"sage_s": t_sage - t_start, "verify_s": time.perf_counter() - t_sage}
        freqs = np.where(np.isfinite(pooled_freq), pooled_freq, res.freq_hz)
        veto = np.zeros(len(cands), bool)
        if self.cfg.crossing_veto_bins > 0:
            rates = pixel_crossing_rates_hz(self.camera, poses, cands, w0, w1, halves=True)
            veto = crossing_vetoed(freqs, rates, self.cfg.crossing_veto_bins * 1e6 / (w1 - w0))
        if self.cfg.polarity_veto < 1:
            veto |= self.evidence.pooled_imbalance > self.cfg.polarity_veto
        dets = []
        for k, c in enumerate(cands):
            f = float(freqs[k])
            conf = float(pooled[k])
            if self.cfg.frequency_gate_hz is not None:
                lo, hi = self.cfg.frequency_gate_hz
                if not (lo <= f <= hi):
                    continue
            dets.append(
                Detection(
                    bbox=c.bbox,
                    az_rad=c.az_rad,
                    el_rad=c.el_rad,
                    t_us=c.t_us,
                    freq_hz=f,
                    confidence=conf,
                    support=c.support,
                    window_confidence=float(res.confidence[k]),
                    in_view=self._in_view(c.bbox),
                    accepted=conf >= self.threshold and not veto[k],
                )
            )
        self._track(t_ref, [d for d in dets if d.accepted])
        live = self.tracker.tracks
        for d in dets:
            d.confirmed = d.track_id in live and live[d.track_id].confirmed
        self.last_detections = dets
        return dets

    def _in_view(self, bbox: tuple[int, int, int, int]) -> bool:
        """Whether a box's centre lies inside the image: a slew can carry a candidate's
        box at the window's reference time off the image (its events were recorded
        before); such a detection has a bearing but no image-plane box."""
        # centre (x0 + x1 - 1) / 2 in [-0.5, width - 0.5), as the simulator's labels
        sx, sy = bbox[0] + bbox[2], bbox[1] + bbox[3]
        return 0 <= sx < 2 * self.camera.width and 0 <= sy < 2 * self.camera.height

    def _track(self, t_us: int | None, accepted: list[Detection]) -> None:
        if t_us is None:
            return
        self.tracker.update(t_us, accepted)
        tc = self.cfg.tracker
        radius = tc.protect_radius_px * self.camera.ifov_rad
        for tr in self.tracker.tracks.values():
            if tr.confirmed and tr.last_seen_us == t_us:
                self.memory.protect(tr.az_rad, tr.el_rad, radius, t_us + tc.protect_hold_us)

    def run(
        self, events: np.ndarray, poses: PoseTrack, *, progress: bool = False
    ) -> Iterator[tuple[int, list[Detection]]]:
        """Iterate a whole recording window by window: yields ``(t0_us, detections)``."""
        w = self.cfg.window_us
        if events.size == 0:
            return
        t_start = max(int(events["t"][0]), poses.t0_us)
        t_start -= (t_start - poses.t0_us) % w
        windows: Iterable = iter_windows(events, w, t0_us=t_start, t1_us=poses.t1_us)
        if progress:
            windows = progress_iter(windows, max(1, -(-(poses.t1_us - t_start) // w)))
        for t0, ev in windows:
            yield t0, self.process(ev, poses, t0_us=t0, t1_us=t0 + w)


def polarity_counts(polarities: list[np.ndarray]) -> np.ndarray:
    """(n, 2) int64: ON events and events of each ROI's polarities (one array per ROI)."""
    out = np.zeros((len(polarities), 2), np.int64)
    for k, p in enumerate(polarities):
        out[k] = np.count_nonzero(p), p.size
    return out


CROSSING_RATIOS = (1 / 3, 1 / 2, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0, 7.0, 8.0)
"""Multiples of a pixel-crossing rate :func:`crossing_vetoed` rejects. A static edge swept
at v px/s fires a pulse train of period 1/v, whose lines are every k v: the comb read-out's
fundamental may land on any of them (a comb at 4 v matches the train's 4 v, 8 v and 12 v;
measured at 1 deg/s through 50 mm: f / v = 4.01, `bench/slow_pan.py`), or an octave or
third below v. Up to 8 v: a fundamental of a pan that slow sits below the drones' blade
pass (8 x the ~9 Hz that encoder noise reads in a dwell is 72 Hz)."""

STEADY_RATIOS = (1.5, 2.5, 3.5, 4.5, 5.5, 6.5, 7.5)
"""Multiples rejected only while the rate is steady (:data:`STEADY_SHARE`): the odd
multiples of v / 2 above v / 2, up to 8 v. A train whose fundamental is v / 2 (the base set's
octave) has lines at every multiple of v / 2, and the read-out may land on the odd ones
too (measured: every false track of a 10-minute 2 deg/s pan, and every accepted detection
of those tracks, at f / v = 1.50). A rate that changes within the window (settling after a
slew) smears such lines, and testing them there rejects drones whose blade pass happens to
cross one (issue 19: these ratios tested at every rate cost `static_windows` seed 1 recall
0.786 -> 0.740). While a pan is steady and slow they cover more of the band: a drone seen
in such a pan is vetoed in the windows whose fundamental sits on one. (Multiples of v / 3
were tried too and dropped: the one false track of a 10-minute 4 deg/s pan, at f / v
0.69-0.70, is on neither family.)"""

STEADY_SHARE = 0.05
"""A crossing rate is steady when both halves' rates lie within this share of the whole
window's."""


def pixel_crossing_rates_hz(
    camera: CameraModel,
    poses: PoseTrack,
    cands: list[Candidate],
    t0_us: int,
    t1_us: int,
    *,
    halves: bool = False,
) -> np.ndarray:
    """(n, 2) column and row crossing rates ``|v_x|, |v_y|`` [px/s = Hz] of a static scene
    point at each candidate's bearing, from the poses: the least-squares slope of its image
    track over 21 instants of the window (a static edge sweeping at v px/s fires its
    columns 1/v apart, er_core.sim.edges; a fit, not a difference, because encoder noise
    read as speed is multiplied by k at the k-th multiple the veto tests). With ``halves``,
    (n, 2, 3): the whole window's slope and each half's, since a fundamental pooled over
    earlier windows (a pan that turns round) carries their rate, not this window's mean.
    Each fit uses the instants at which the projection is defined (``ray_to_pixel``: not NaN),
    NaN with fewer than 3."""
    t = np.clip(np.linspace(t0_us, t1_us - 1, 21).astype(np.int64), poses.t0_us, poses.t1_us)
    shape = (len(cands), 2, 3) if halves else (len(cands), 2)
    if t[-1] <= t[0] or not cands:
        return np.full(shape, np.nan)
    az = np.array([c.az_rad for c in cands])
    rays_W = ray_of_bearing(az, np.array([c.el_rad for c in cands]))  # (n, 3)
    px = np.stack([np.stack(camera.ray_to_pixel(rays_W @ R)[:2], 1) for R in poses.at(t)])
    ts = ((t - t[0]) * 1e-6)[:, None, None]
    parts = [slice(0, 21), slice(0, 11), slice(10, 21)] if halves else [slice(0, 21)]
    out = []
    for sl in parts:  # least squares over the instants on the sensor (>= 3)
        p, tt = px[sl], np.broadcast_to(ts[sl], px[sl].shape)
        on = np.isfinite(p)
        n_on = on.sum(axis=0)
        with np.errstate(invalid="ignore", divide="ignore"):
            tc = np.where(on, tt - np.where(on, tt, 0).sum(axis=0) / n_on, 0.0)
            pc = np.where(on, p - np.where(on, p, 0).sum(axis=0) / n_on, 0.0)
            slope = (tc * pc).sum(axis=0) / (tc * tc).sum(axis=0)
        out.append(np.where(n_on >= 3, np.abs(slope), np.nan))
    return np.stack(out, -1) if halves else out[0]


def crossing_vetoed(freq_hz: np.ndarray, rates_hz: np.ndarray, tol_hz: float) -> np.ndarray:
    """(n,) bool: the fundamental ``freq_hz`` (n,) lies within ``tol_hz`` of a multiple
    (:data:`CROSSING_RATIOS`) of any of its crossing rates ``rates_hz`` ((n, 2) or, with
    the halves, (n, 2, 3) as :func:`pixel_crossing_rates_hz` gives them), or, where the
    halves show an axis's rate steady (:data:`STEADY_SHARE`), of a :data:`STEADY_RATIOS`
    multiple of that axis's whole-window rate."""
    n = len(freq_hz)
    f = np.asarray(freq_hz).reshape(n, 1, 1)
    lines = rates_hz.reshape(n, -1, 1) * np.array(CROSSING_RATIOS)  # (n, m, ratios)
    with np.errstate(invalid="ignore"):
        near = (np.abs(f - lines) <= tol_hz).reshape(n, -1).any(axis=1)
        if rates_hz.ndim == 3:
            whole = rates_hz[:, :, :1]  # (n, 2, 1)
            steady = np.all(np.abs(rates_hz[:, :, 1:] - whole) <= STEADY_SHARE * whole, axis=2)
            lines = whole * np.array(STEADY_RATIOS)  # (n, 2, ratios)
            near |= (steady[:, :, None] & (np.abs(f - lines) <= tol_hz)).reshape(n, -1).any(1)
    return near


def progress_iter(
    it: Iterable,
    total: int | None,
    *,
    unit: str = "win",
    desc: str | None = None,
    tty_only: bool = False,
) -> Iterator:
    """A text progress bar on stderr (tqdm when installed; its estimate of the time left
    needs ``total``, which may be None). ``tty_only``: no bar when stderr is not a terminal
    (jobs inside other jobs, logs)."""
    try:
        from tqdm import tqdm

        yield from tqdm(it, total=total, unit=unit, desc=desc, disable=None if tty_only else False)
        return
    except ImportError:
        pass
    import sys

    if tty_only and not sys.stderr.isatty():
        yield from it
        return
    head = f"{desc}: " if desc else ""
    for k, item in enumerate(it, 1):
        if k % 10 == 0 or k == total:
            sys.stderr.write(f"\r{head}{k}/{total} {unit}" if total else f"\r{head}{k} {unit}")
            sys.stderr.flush()
        yield item
    sys.stderr.write("\n")
