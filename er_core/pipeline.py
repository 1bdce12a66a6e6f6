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
"""

from __future__ import annotations

import math
import time
from collections import deque
from collections.abc import Iterable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal, Protocol

import numpy as np

from er_core.camera import CameraModel
from er_core.config import load_section
from er_core.events import iter_windows
from er_core.evidence import EvidenceMemory, IntegrationConfig
from er_core.pose import PoseTrack
from er_core.sage import Candidate, SageConfig, SceneMemory
from er_core.sage.baselines import FrameProposer, TileProposer

PROPOSERS = {"adaptive": SceneMemory, "frame": FrameProposer, "tile": TileProposer}
"""Proposal stages by name: SAGE (``adaptive``) and the ablation's two baselines."""


class Verifier(Protocol):
    threshold: float

    def verify_events(self, timestamps_us: list[np.ndarray], t0_us: Any, window_us: int) -> Any: ...


@dataclass(frozen=True)
class TrackerConfig:
    confirm_m: int = 3  # accepted windows needed ...
    confirm_n: int = 5  # ... among the last N windows of a track
    gate_deg: float = 0.15  # bearing consistency gate between consecutive hits [deg]
    freq_tol: float = 0.03  # M hits' fundamentals within this fraction of one another; 0: off
    timeout_us: int = 1_000_000  # a track not hit for this long is dropped [us]
    protect_radius_px: float = 12.0  # protected memory disc around a confirmed track [px]
    protect_hold_us: int = 2_000_000  # protection lasts this long past the last hit [us]

    def __post_init__(self) -> None:
        if not 1 <= self.confirm_m <= self.confirm_n:
            raise ValueError(
                f"need 1 <= confirm_m <= confirm_n, got {self.confirm_m}, {self.confirm_n}"
            )
        if not 0.0 <= self.freq_tol < 1.0:
            raise ValueError(f"freq_tol={self.freq_tol} must be in [0, 1)")


@dataclass(frozen=True)
class PipelineConfig:
    window_us: int = 100_000  # decision window [us]
    max_verified: int = 32  # candidates verified per window (SAGE ranks by support)
    threshold: float | None = None  # accept confidence >= this; None: the verifier's own
    frequency_gate_hz: tuple[float, float] | None = None  # ablation only: drop off-band
    proposal: Literal["adaptive", "frame", "tile"] = "adaptive"  # ablation: proposal stage
    tracker: TrackerConfig = field(default_factory=TrackerConfig)
    # harmonic evidence pooled across windows per bearing (er_core.evidence); windows: 1 = off
    integration: IntegrationConfig = field(default_factory=IntegrationConfig)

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


@dataclass
class Track:
    """A bearing-consistent sequence of accepted detections."""

    track_id: int
    first_seen_us: int
    last_seen_us: int
    az_rad: float
    el_rad: float
    freq_hz: float
    hits: deque = field(default_factory=deque)  # recent windows: hit's freq [Hz], None = miss
    n_hits: int = 0
    confirmed_us: int | None = None  # time of the window that confirmed it

    @property
    def confirmed(self) -> bool:
        return self.confirmed_us is not None


def angular_distances_rad(az1, el1, az2, el2) -> np.ndarray:
    """Great-circle distances between bearings [rad] (haversine, stable at small angles);
    arrays broadcast."""
    s = np.sin((el2 - el1) / 2) ** 2 + np.cos(el1) * np.cos(el2) * np.sin((az2 - az1) / 2) ** 2
    return 2 * np.arcsin(np.minimum(1.0, np.sqrt(s)))


def angular_distance_rad(az1: float, el1: float, az2: float, el2: float) -> float:
    """:func:`angular_distances_rad` of two bearings, as a float."""
    return float(angular_distances_rad(az1, el1, az2, el2))


def agreeing_hits(freqs: np.ndarray, tol: float) -> np.ndarray:
    """The largest set of fundamentals within ``tol`` (relative) of one of them (a bool
    mask over ``freqs``); ``tol`` 0 counts every hit."""
    if tol == 0.0 or freqs.size == 0:
        return np.ones(freqs.size, bool)
    near = np.abs(freqs[None, :] - freqs[:, None]) <= tol * freqs[:, None]
    return near[int(np.argmax(near.sum(axis=1)))]


class Tracker:
    """M-of-N confirmation with bearing gating (nearest track within the gate) and, with
    ``freq_tol`` > 0, frequency consistency of the M hits."""

    def __init__(self, config: TrackerConfig | None = None) -> None:
        self.cfg = config or TrackerConfig()
        self.reset()

    def reset(self) -> None:
        self.tracks: dict[int, Track] = {}
        self.ended: list[Track] = []
        self._next_id = 1

    def update(self, t_us: int, accepted: list[Detection]) -> list[Track]:
        """Associate one window's accepted detections; returns tracks confirmed just now."""
        cfg = self.cfg
        gate = math.radians(cfg.gate_deg)
        hit_ids: set[int] = set()
        hit_freq: dict[int, float] = {}
        live = list(self.tracks.values())
        n = len(live)
        az = np.empty(n + len(accepted))  # track bearings, grown by the tracks born here
        el = np.empty_like(az)
        az[:n] = [tr.az_rad for tr in live]
        el[:n] = [tr.el_rad for tr in live]
        for det in sorted(accepted, key=lambda d: -d.confidence):
            best = None
            if n:
                d = angular_distances_rad(az[:n], el[:n], det.az_rad, det.el_rad)
                k = int(np.argmin(d))  # the nearest track, if inside the gate
                if d[k] <= gate:
                    best = live[k]
            if best is not None and best.track_id in hit_ids:
                # a second support of a target already updated in this window (a split
                # cluster): it belongs to that track, and must not start a duplicate
                det.track_id = best.track_id
                continue
            if best is None:
                best = Track(self._next_id, t_us, t_us, det.az_rad, det.el_rad, det.freq_hz)
                self._next_id += 1
                self.tracks[best.track_id] = best
                live.append(best)
                k, n = n, n + 1
            best.az_rad, best.el_rad = det.az_rad, det.el_rad
            hit_freq[best.track_id] = det.freq_hz
            drift = abs(det.freq_hz - best.freq_hz)
            if not best.confirmed or cfg.freq_tol == 0 or drift <= cfg.freq_tol * best.freq_hz:
                best.freq_hz = det.freq_hz  # a confirmed track follows its own rotor line
            az[k], el[k] = det.az_rad, det.el_rad
            best.last_seen_us = t_us
            det.track_id = best.track_id
            hit_ids.add(best.track_id)
        newly: list[Track] = []
        for tid in list(self.tracks):
            tr = self.tracks[tid]
            hit = tid in hit_ids
            tr.hits.append(hit_freq.get(tid))
            tr.n_hits += int(hit)
            while len(tr.hits) > cfg.confirm_n:
                tr.hits.popleft()
            if hit and not tr.confirmed:  # only a new hit can complete M agreeing ones
                freqs = np.array([f for f in tr.hits if f is not None])
                agree = agreeing_hits(freqs, cfg.freq_tol)
                if agree.sum() >= cfg.confirm_m:
                    tr.confirmed_us = t_us
                    tr.freq_hz = float(np.median(freqs[agree]))
                    newly.append(tr)
            if t_us - tr.last_seen_us > cfg.timeout_us:
                self.ended.append(self.tracks.pop(tid))
        return newly

    def all_tracks(self) -> list[Track]:
        return sorted([*self.ended, *self.tracks.values()], key=lambda t: t.track_id)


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
        self.cfg = config or PipelineConfig()
        if self.cfg.proposal not in PROPOSERS:
            raise ValueError(
                f"unknown proposal {self.cfg.proposal!r} (valid: {', '.join(PROPOSERS)})"
            )
        self.memory = PROPOSERS[self.cfg.proposal](camera, sage)
        if verifier is None:
            from er_core.chg import HarmonicVerifier

            verifier = HarmonicVerifier.pretrained()
        self.verifier = verifier
        self.threshold = float(
            verifier.threshold if self.cfg.threshold is None else self.cfg.threshold
        )
        self.tracker = Tracker(self.cfg.tracker)
        self.evidence = EvidenceMemory(verifier, self.cfg.integration, self.cfg.window_us)
        self.last_candidates: list[Candidate] = []
        self.timing: dict[str, float] = {}  # wall time of the last window's stages [s]

    def reset(self) -> None:
        """Forget the scene memory and all tracks (a new recording or episode)."""
        self.memory.reset()
        self.tracker.reset()
        self.evidence.reset()
        self.last_candidates = []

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
            return []
        w0 = int(events["t"][0]) if t0_us is None and events.size else int(t0_us or 0)
        w1 = int(events["t"][-1]) + 1 if t1_us is None and events.size else int(t1_us or w0 + 1)
        res = self.verifier.verify_events([c.roi_t_us for c in cands], w0, w1 - w0)
        pooled, pooled_freq = self.evidence.update(
            t_ref if t_ref is not None else w0,
            np.array([c.az_rad for c in cands]),
            np.array([c.el_rad for c in cands]),
            res.spectrum,
            res.confidence,
        )
        self.timing = {"sage_s": t_sage - t_start, "verify_s": time.perf_counter() - t_sage}
        dets = []
        for k, c in enumerate(cands):
            pooled_wins = np.isfinite(pooled_freq[k])
            f = float(pooled_freq[k] if pooled_wins else res.freq_hz[k])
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
                    accepted=conf >= self.threshold,
                )
            )
        self._track(t_ref, [d for d in dets if d.accepted])
        live = self.tracker.tracks
        for d in dets:
            d.confirmed = d.track_id in live and live[d.track_id].confirmed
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
            windows = _progress(windows, max(1, -(-(poses.t1_us - t_start) // w)))
        for t0, ev in windows:
            yield t0, self.process(ev, poses, t0_us=t0, t1_us=t0 + w)


def _progress(it: Iterable, total: int | None) -> Iterator:
    """A minimal text progress bar on stderr (tqdm when installed); ``total`` may be None."""
    try:
        from tqdm import tqdm

        yield from tqdm(it, total=total, unit="win")
        return
    except ImportError:
        pass
    import sys

    for k, item in enumerate(it, 1):
        if k % 10 == 0 or k == total:
            sys.stderr.write(f"\r{k}/{total} windows" if total else f"\r{k} windows")
            sys.stderr.flush()
        yield item
    sys.stderr.write("\n")
