"""Protected sectors, detection latency and breaches: the bookkeeping behind the reward.

Definitions (issue 6). A drone is *watched* once its bearing lies inside a sector's az/el
bounds and its range is below ``watch_range_m``; its **detection latency** is the time from
the first watched window to the first confirmed track within ``match_deg`` of it (zero if
it was confirmed before it was watched). A **breach** is a drone crossing ``perimeter_m``
before it was detected. A newly confirmed track near no drone is a **false track**; a second
track on a detected drone is neither. A drone belongs to the first sector (highest priority
first) that contains its bearing when it is first watched, detected or breaches; outside
every sector it carries ``unsectored_priority``.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass

import numpy as np

from er_core.pose import angular_distance_rad
from er_core.tracker import TrackView
from er_env.config import TaskConfig
from er_env.types import StepOutcome, Truth

UNSECTORED = "unsectored"


@dataclass(frozen=True)
class Sector:
    name: str
    az_rad: tuple[float, float]
    el_rad: tuple[float, float]
    priority: float

    def contains(self, az_rad: float, el_rad: float) -> bool:
        return (
            self.az_rad[0] <= az_rad <= self.az_rad[1]
            and self.el_rad[0] <= el_rad <= self.el_rad[1]
        )


@dataclass
class TargetState:
    track_id: int
    watched_us: int | None = None
    sector: str | None = None
    detected_us: int | None = None
    latency_s: float | None = None
    breached: bool = False

    @property
    def resolved(self) -> bool:
        return self.detected_us is not None or self.breached


class TaskBook:
    """Per-episode state of the targets, the sectors and the confirmed tracks."""

    def __init__(self, cfg: TaskConfig) -> None:
        self.cfg = cfg
        order = sorted(cfg.sectors, key=lambda s: -s.priority)
        self.sectors = [
            Sector(
                s.name,
                tuple(map(math.radians, s.az_deg)),
                tuple(map(math.radians, s.el_deg)),
                s.priority,
            )
            for s in order
        ]
        self._priority = {s.name: s.priority for s in self.sectors}
        self._priority[UNSECTORED] = cfg.unsectored_priority
        self._match_rad = math.radians(cfg.match_deg)
        self.reset()

    def reset(self) -> None:
        self.targets: dict[int, TargetState] = {}
        self._seen_tracks: set[int] = set()
        self.false_tracks = 0

    def sector_of(self, az_rad: float, el_rad: float) -> str | None:
        for s in self.sectors:
            if s.contains(az_rad, el_rad):
                return s.name
        return None

    @property
    def confirmed_tracks(self) -> int:
        """Tracks confirmed so far in the episode (true and false)."""
        return len(self._seen_tracks)

    @property
    def done(self) -> bool:
        """Every drone of the episode detected or breached (never with no drone)."""
        return bool(self.targets) and all(t.resolved for t in self.targets.values())

    def update(self, truth: Truth | None, tracks: Iterable[TrackView]) -> StepOutcome:
        """Book one window: watch entries (at ``truth.t_us``), newly confirmed tracks
        (detections or false tracks), breaches."""
        ev = StepOutcome()
        if truth is not None:
            for k, tid in enumerate(truth.track_id.tolist()):
                st = self.targets.setdefault(tid, TargetState(tid))
                sec = self.sector_of(float(truth.az_rad[k]), float(truth.el_rad[k]))
                # an unknown (NaN) range counts as in range: a recording without ranges
                if (
                    st.watched_us is None
                    and sec is not None
                    and not truth.range_m[k] > self.cfg.watch_range_m
                ):
                    st.watched_us, st.sector = truth.t_us, sec
        for tr in tracks:
            if tr.confirmed_us is None or tr.track_id in self._seen_tracks:
                continue
            self._seen_tracks.add(tr.track_id)
            k = self._match(truth, tr)
            if k is None:
                if truth is not None:
                    ev.false_tracks += 1
                    self.false_tracks += 1
                continue
            st = self.targets[int(truth.track_id[k])]
            if st.resolved:
                continue
            st.detected_us = int(tr.confirmed_us)
            st.latency_s = (
                0.0 if st.watched_us is None else max(0, st.detected_us - st.watched_us) * 1e-6
            )
            st.sector = st.sector or self.sector_of(tr.az_rad, tr.el_rad) or UNSECTORED
            ev.detections.append((st.sector, self._priority[st.sector], st.latency_s))
        if truth is not None:
            for k, tid in enumerate(truth.track_id.tolist()):
                st = self.targets[tid]
                if not st.resolved and truth.range_m[k] <= self.cfg.perimeter_m:
                    st.breached = True
                    st.sector = (
                        st.sector
                        or self.sector_of(float(truth.az_rad[k]), float(truth.el_rad[k]))
                        or UNSECTORED
                    )
                    ev.breaches.append((st.sector, self._priority[st.sector]))
        return ev

    def _match(self, truth: Truth | None, tr: TrackView) -> int | None:
        if truth is None or truth.track_id.size == 0:
            return None
        d = [
            angular_distance_rad(tr.az_rad, tr.el_rad, a, e)
            for a, e in zip(truth.az_rad, truth.el_rad, strict=True)
        ]
        k = int(np.argmin(d))
        return k if d[k] <= self._match_rad else None

    def summary(self) -> dict[str, dict]:
        """``info["sectors"]``: per sector, its priority, latencies so far [s], breaches,
        and drones watched but not yet resolved."""
        out = {}
        for name in [*(s.name for s in self.sectors), UNSECTORED]:
            mine = [t for t in self.targets.values() if t.sector == name]
            out[name] = {
                "priority": self._priority[name],
                "latencies_s": [t.latency_s for t in mine if t.latency_s is not None],
                "breaches": sum(t.breached for t in mine),
                "pending": sum(t.watched_us is not None and not t.resolved for t in mine),
            }
        return out
