"""M-of-N track confirmation on bearing and rotor frequency.

Design notes: at 1-1.5 km a drone's single-window confidence barely clears clutter's, so a
track is confirmed only when it was accepted in at least M of its last N windows with
consistent bearings (a gate in degrees on the sphere) *and* consistent frequencies (M of
those hits within ``freq_tol`` of one another's fundamental). A rotor's blade-pass
frequency is stable over a second, while the peak a clutter ROI happens to show falls
anywhere in the 40-800 Hz band (``er_core.pipeline``'s notes give the measurements).

The tracker works on anything carrying ``az_rad``, ``el_rad``, ``freq_hz``,
``confidence`` and a writable ``track_id`` (the pipeline's :class:`Detection`).
:class:`TrackView` is the frozen copy of a track that read-only consumers get
(``EventRadar.snapshot``).
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from er_core.config import Defaults
from er_core.pose import angular_distances_rad


@dataclass(frozen=True)
class TrackerConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "pipeline.tracker")

    confirm_m: int  # accepted windows needed ...
    confirm_n: int  # ... among the last N windows of a track
    gate_deg: float  # bearing consistency gate between consecutive hits [deg]
    freq_tol: float  # M hits' fundamentals within this fraction of one another; 0: off
    timeout_us: int  # a track not hit for this long is dropped [us]
    protect_radius_px: float  # protected memory disc around a confirmed track [px]
    protect_hold_us: int  # protection lasts this long past the last hit [us]

    def __post_init__(self) -> None:
        if not 1 <= self.confirm_m <= self.confirm_n:
            raise ValueError(
                f"need 1 <= confirm_m <= confirm_n, got {self.confirm_m}, {self.confirm_n}"
            )
        if not 0.0 <= self.freq_tol < 1.0:
            raise ValueError(f"freq_tol={self.freq_tol} must be in [0, 1)")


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


@dataclass(frozen=True)
class TrackView:
    """A read-only copy of a :class:`Track` (the hit history left out)."""

    track_id: int
    first_seen_us: int
    last_seen_us: int
    az_rad: float
    el_rad: float
    freq_hz: float
    n_hits: int
    confirmed_us: int | None

    @property
    def confirmed(self) -> bool:
        return self.confirmed_us is not None

    @classmethod
    def of(cls, track: Track) -> TrackView:
        return cls(track.track_id, track.first_seen_us, track.last_seen_us, track.az_rad,
                   track.el_rad, track.freq_hz, track.n_hits, track.confirmed_us)  # fmt: skip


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
        self.cfg = config or TrackerConfig.default()
        self.reset()

    def reset(self) -> None:
        self.tracks: dict[int, Track] = {}
        self.ended: list[Track] = []
        self._next_id = 1

    def update(self, t_us: int, accepted: list[Any]) -> list[Track]:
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
