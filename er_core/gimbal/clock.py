"""Device clock against the host (and the camera): offset, drift, and the mapping.

A gimbal stamps its feedback with its own clock (GBL1: u64 microseconds; MAVLink:
milliseconds since boot, refined through TIMESYNC nanoseconds). The host learns the
device clock with two-way exchanges: it stamps ``t0`` (send, host ``monotonic_ns``), the
device ``t1`` (reception) and ``t2`` (transmission), the host ``t3`` (reception). One
exchange gives the NTP offset ``theta = ((t1 - t0) + (t2 - t3)) / 2`` (device minus host)
and the round trip ``delta = (t3 - t0) - (t2 - t1)``; its error is at most ``delta / 2``
(half the path asymmetry in practice).

Design notes. Exchanges come in bursts; of each burst only the minimum-round-trip sample is
kept (queueing only ever adds delay, so the fastest exchange is the least distorted). A
straight line through the kept samples, ``theta(h) = offset + drift * (h - h_ref)``,
weighted by each sample's round trip (its error bound) and leaving out bursts that were
slow throughout (a busy host), fits offset and drift; its RMS residual is what the link
reports as the sync residual. The
line runs over a sliding window of bursts so a slowly wandering crystal is followed.
:class:`TriggerSync` is the same fit between the device's SYNC_PULSE edges and the
camera's trigger-input timestamps, paired by index.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass

import numpy as np


@dataclass(frozen=True)
class ClockMap:
    """``y = x + offset + drift * (x - ref)``, in one unit on both sides.

    Maps a source clock ``x`` to a target clock ``y`` (for :class:`ClockSync`, host [us] ->
    device [us]); :meth:`inverse` maps back.
    """

    offset: float  # y - x at x = ref
    drift: float  # d(y - x)/dx [-] (1e-6 = 1 ppm)
    ref: float  # reference instant on the x clock

    def forward(self, x: np.ndarray | float) -> np.ndarray:
        x = np.asarray(x, dtype=np.float64)
        return x + self.offset + self.drift * (x - self.ref)

    def inverse(self, y: np.ndarray | float) -> np.ndarray:
        y = np.asarray(y, dtype=np.float64)
        return (y - self.offset + self.drift * self.ref) / (1.0 + self.drift)


def fit_line(
    x: np.ndarray, y: np.ndarray, sigma: np.ndarray | None = None
) -> tuple[ClockMap, float]:
    """Least-squares ``y - x = offset + drift (x - ref)`` (ref: the mean of x), weighted by
    ``1 / sigma`` where given, and the RMS residual; with one point, drift 0."""
    x = np.asarray(x, dtype=np.float64)
    d = np.asarray(y, dtype=np.float64) - x
    ref = float(x.mean())
    if len(x) < 2 or np.ptp(x) == 0:
        return ClockMap(float(d.mean()), 0.0, ref), float(d.std())
    w = None if sigma is None else 1.0 / np.asarray(sigma, dtype=np.float64)
    drift, offset = np.polyfit(x - ref, d, 1, w=w)
    resid = d - (offset + drift * (x - ref))
    return ClockMap(float(offset), float(drift), ref), float(np.sqrt(np.mean(resid**2)))


@dataclass(frozen=True)
class SyncSample:
    """One two-way exchange, all in microseconds (float)."""

    t0_host_us: float
    t1_dev_us: float
    t2_dev_us: float
    t3_host_us: float

    @property
    def rtt_us(self) -> float:
        return (self.t3_host_us - self.t0_host_us) - (self.t2_dev_us - self.t1_dev_us)

    @property
    def offset_us(self) -> float:
        """Device minus host [us]."""
        return 0.5 * ((self.t1_dev_us - self.t0_host_us) + (self.t2_dev_us - self.t3_host_us))

    @property
    def host_mid_us(self) -> float:
        return 0.5 * (self.t0_host_us + self.t3_host_us)


class ClockSync:
    """Device clock from bursts of two-way exchanges (thread-safe).

    Args:
        window: bursts the line is fitted over (the newest ones).
        max_rtt_us: exchanges slower than this are ignored (a stalled link).
        jump_us: a burst this far off the fitted line restarts the fit (a reboot).
    """

    def __init__(
        self, window: int = 120, max_rtt_us: float = 10_000.0, jump_us: float = 100_000.0
    ) -> None:
        self.max_rtt_us = max_rtt_us
        self.jump_us = jump_us
        self.jumps = 0
        self.bursts: deque[SyncSample] = deque(maxlen=window)
        self.current: list[SyncSample] = []
        self.lock = threading.Lock()
        self.two_way: ClockMap | None = None
        self.one_way: ClockMap | None = None
        self.residual_us = float("nan")
        self.one_way_residual_us = float("nan")
        self.rejected = 0
        self.envelope: deque[tuple[float, float]] = deque(maxlen=window)  # (host us, max d)
        self.env_bin: tuple[int, float, float] | None = None  # (bin, host us, max d)

    def add(self, sample: SyncSample) -> None:
        """One exchange of the burst in progress."""
        with self.lock:
            if not 0 <= sample.rtt_us <= self.max_rtt_us:
                self.rejected += 1
                return
            self.current.append(sample)

    def end_burst(self) -> None:
        """Keep the burst's fastest exchange and refit the line."""
        with self.lock:
            if not self.current:
                return
            best = min(self.current, key=lambda s: s.rtt_us)
            self.current = []
            if self.two_way is not None:
                predicted = self.two_way.forward(best.host_mid_us) - best.host_mid_us
                if abs(best.offset_us - predicted) > self.jump_us:
                    self.bursts.clear()  # the device clock jumped (a reboot): start over
                    self.jumps += 1
            self.bursts.append(best)
            self.two_way, self.residual_us = self._fit_bursts()

    def _fit_bursts(self) -> tuple[ClockMap, float]:
        """The line through the bursts' best exchanges, each weighted by its round trip
        (the bound of its error); a burst whose best round trip is over 4x the median
        (the host or the device was busy throughout it) is left out once there are 4."""
        b = list(self.bursts)
        rtt = np.array([s.rtt_us for s in b])
        keep = rtt <= 4 * np.median(rtt) if len(b) >= 4 else np.ones(len(b), bool)
        mids = np.array([s.host_mid_us for s in b])[keep]
        offs = np.array([s.offset_us for s in b])[keep]
        return fit_line(mids, mids + offs, np.maximum(rtt[keep], 1.0))

    def add_one_way(self, t_dev_us: float, t_rx_host_us: float, bin_us: float = 1e6) -> None:
        """A device-stamped sample and its host reception time: the fallback estimate when
        the device answers no time requests. Per ``bin_us`` of host time the largest
        ``t_dev - t_rx`` (the least delayed sample) is kept and a line fitted through them:
        this misses the link's minimum latency (device time reads late by it)."""
        d = t_dev_us - t_rx_host_us
        b = int(t_rx_host_us // bin_us)
        with self.lock:
            cur = self.env_bin
            if cur is not None and cur[0] == b:
                if d > cur[2]:
                    self.env_bin = (b, t_rx_host_us, d)
                return
            self.env_bin = (b, t_rx_host_us, d)
            if cur is None:
                return
            self.envelope.append((cur[1], cur[2]))
            h = np.array([e[0] for e in self.envelope])
            dd = np.array([e[1] for e in self.envelope])
            self.one_way, self.one_way_residual_us = fit_line(h, h + dd)

    def reset(self) -> None:
        """Forget everything (the device rebooted or another device answered)."""
        with self.lock:
            self.bursts.clear()
            self.current = []
            self.two_way = self.one_way = self.env_bin = None
            self.envelope.clear()
            self.residual_us = self.one_way_residual_us = float("nan")

    @property
    def map(self) -> ClockMap | None:
        """Host [us] -> device [us]: the two-way fit, else the one-way envelope, else None."""
        return self.two_way if self.two_way is not None else self.one_way

    @property
    def source(self) -> str:
        """ "two_way" (TIME_REQ / TIMESYNC), "one_way" (feedback envelope) or "none"."""
        return "two_way" if self.two_way else "one_way" if self.one_way else "none"

    @property
    def synced(self) -> bool:
        return self.map is not None

    @property
    def last_rtt_us(self) -> float:
        with self.lock:
            return self.bursts[-1].rtt_us if self.bursts else float("nan")

    def offset_us(self, host_us: float | None = None) -> float:
        """Device minus host [us] at ``host_us`` (default: the newest burst)."""
        with self.lock:
            m = self._need_map()
            if host_us is None:
                h = self.bursts[-1].host_mid_us if self.bursts else m.ref
            else:
                h = host_us
            return float(m.forward(h) - h)

    @property
    def drift_ppm(self) -> float:
        with self.lock:
            return self._need_map().drift * 1e6

    def device_to_host_us(self, t_dev_us: np.ndarray | float) -> np.ndarray:
        """Host ``monotonic`` microseconds of device instants [us] (float64)."""
        with self.lock:
            return self._need_map().inverse(t_dev_us)

    def host_to_device_us(self, t_host_us: np.ndarray | float) -> np.ndarray:
        with self.lock:
            return self._need_map().forward(t_host_us)

    def _need_map(self) -> ClockMap:
        if self.map is None:
            raise RuntimeError(
                "the device clock is not synced yet (no time-sync burst and no second of feedback)"
            )
        return self.map


class TriggerSync:
    """Device clock -> camera clock from SYNC_PULSE edges and the camera's trigger events.

    Both sides in microseconds; pairs are matched by position (the caller aligns the first
    pulse with the first trigger event of the same edge).
    """

    def __init__(self) -> None:
        self.map: ClockMap | None = None
        self.residual_us = float("nan")

    def fit(self, t_dev_us: np.ndarray, t_cam_us: np.ndarray) -> ClockMap:
        t_dev = np.asarray(t_dev_us, dtype=np.float64)
        t_cam = np.asarray(t_cam_us, dtype=np.float64)
        if t_dev.shape != t_cam.shape or t_dev.ndim != 1 or len(t_dev) < 2:
            raise ValueError(
                f"need two 1-d arrays of the same length >= 2, got {t_dev.shape} and {t_cam.shape}"
            )
        self.map, self.residual_us = fit_line(t_dev, t_cam)
        return self.map

    def device_to_camera_us(self, t_dev_us: np.ndarray | float) -> np.ndarray:
        if self.map is None:
            raise RuntimeError("no trigger pairs fitted yet (TriggerSync.fit)")
        return self.map.forward(t_dev_us)
