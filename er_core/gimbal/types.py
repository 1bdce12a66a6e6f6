"""Value types of the gimbal link, shared by both protocols.

Angles are joint angles in radians in the mount base frame (yaw positive to the right,
pitch positive up: the optical axis points at azimuth = yaw, elevation = pitch, as in
:meth:`er_core.pose.PoseTrack.from_gimbal`). Host times are ``time.monotonic_ns`` based;
device times are the device's own microseconds.
"""

from __future__ import annotations

import math
import threading
from dataclasses import dataclass, field

import numpy as np


class LinkError(RuntimeError):
    """The link could not do what was asked (no device answered, port gone, closed)."""


class LinkUnhealthy(LinkError):
    """Motion was refused because the link is unhealthy; ``reason`` says why."""

    def __init__(self, reason: str) -> None:
        super().__init__(f"gimbal link unhealthy ({reason}): motion refused")
        self.reason = reason


class TargetError(ValueError):
    """A target outside the limits or not finite (refused before anything is sent)."""


@dataclass(frozen=True)
class JointLimits:
    """Joint ranges and a slew-rate cap (``math.inf``: none)."""

    yaw_rad: tuple[float, float]  # [rad]
    pitch_rad: tuple[float, float]  # [rad]
    max_rate_rad_s: float = math.inf  # [rad/s]

    def __post_init__(self) -> None:
        for name in ("yaw_rad", "pitch_rad"):
            lo, hi = getattr(self, name)
            if not (lo < hi) or math.isnan(lo) or math.isnan(hi):
                raise ValueError(f"{name}={(lo, hi)} must be an increasing pair")
        if not self.max_rate_rad_s > 0:
            raise ValueError(f"max_rate_rad_s={self.max_rate_rad_s} must be > 0")

    @classmethod
    def from_degrees(
        cls,
        yaw_deg: tuple[float, float],
        pitch_deg: tuple[float, float],
        max_rate_deg_s: float = math.inf,
    ) -> JointLimits:
        """From a config's ``limits:`` section (degrees)."""
        return cls(
            (math.radians(yaw_deg[0]), math.radians(yaw_deg[1])),
            (math.radians(pitch_deg[0]), math.radians(pitch_deg[1])),
            math.radians(max_rate_deg_s),
        )

    def intersect(self, other: JointLimits) -> JointLimits:
        """The tighter of both on every bound (host limits below the device's)."""
        yaw = (max(self.yaw_rad[0], other.yaw_rad[0]), min(self.yaw_rad[1], other.yaw_rad[1]))
        pitch = (
            max(self.pitch_rad[0], other.pitch_rad[0]),
            min(self.pitch_rad[1], other.pitch_rad[1]),
        )
        if not (yaw[0] < yaw[1] and pitch[0] < pitch[1]):
            raise ValueError(f"limits {self} and {other} do not overlap")
        return JointLimits(yaw, pitch, min(self.max_rate_rad_s, other.max_rate_rad_s))

    def check_angles(self, yaw_rad: float, pitch_rad: float) -> None:
        """Raise :class:`TargetError` unless both are finite and inside the ranges."""
        if not (math.isfinite(yaw_rad) and math.isfinite(pitch_rad)):
            raise TargetError(f"gimbal target must be finite, got {yaw_rad=}, {pitch_rad=}")
        for name, v, (lo, hi) in (
            ("yaw_rad", yaw_rad, self.yaw_rad),
            ("pitch_rad", pitch_rad, self.pitch_rad),
        ):
            if not lo <= v <= hi:
                raise TargetError(f"{name}={v:.6g} is outside the limits [{lo:.6g}, {hi:.6g}]")

    def check_rates(self, yaw_rate_rad_s: float, pitch_rate_rad_s: float) -> None:
        rates = (yaw_rate_rad_s, pitch_rate_rad_s)
        if not all(math.isfinite(r) for r in rates):
            raise TargetError(f"gimbal rates must be finite, got {rates}")
        for name, r in zip(("yaw_rate_rad_s", "pitch_rate_rad_s"), rates, strict=True):
            if abs(r) > self.max_rate_rad_s:
                raise TargetError(
                    f"{name}={r:.6g} exceeds max_rate_rad_s={self.max_rate_rad_s:.6g}"
                )


@dataclass(frozen=True)
class DeviceInfo:
    """What the device said about itself at the handshake."""

    protocol: str  # "gbl1" | "mavlink"
    limits: JointLimits  # the device's own
    feedback_hz: float  # nominal feedback / status rate [Hz]
    fw_version: int
    caps: int  # protocol-specific capability bits
    name: str = ""


@dataclass(frozen=True)
class Health:
    """The link's health now.

    ``reason`` is ``"ok"`` when healthy, else one of: ``"connecting"`` (no handshake or no
    feedback since (re)connecting), ``"feedback_timeout"`` (no feedback for the protocol's
    timeout), ``"port_failed"`` (the port raised; reconnecting with backoff),
    ``"encoder_error"``, ``"motor_error"``, ``"watchdog_tripped"`` (device flags; MAVLink
    failure flags read ``"failure:<names>"``), ``"closed"``.
    """

    healthy: bool
    reason: str
    feedback_age_s: float  # since the newest feedback arrived (inf: none yet) [s]
    since_ns: int  # host monotonic_ns at which this reason began
    device_state: str  # "active" | "idle" | "fault" | "relaxed" | "unknown"


@dataclass(frozen=True)
class LinkStats:
    """Counters and measurements since the link was made (see ``docs/gimbal.md``)."""

    frames_rx: int  # valid frames / messages received
    frames_tx: int  # frames sent
    bytes_rx: int
    crc_errors: int  # frames rejected by a CRC
    resync_bytes: int  # bytes skipped while hunting for a frame
    drops: int  # frames missing by the device's sequence numbers
    unknown: int  # valid frames the link does not use or could not decode
    feedback: int  # feedback samples received
    reconnects: int  # successful re-opens after a port failure
    unhealthy_events: int  # healthy -> unhealthy transitions
    internal_errors: int  # exceptions the link's threads caught and survived (a bug: report it)
    last_fault: str  # reason of the newest unhealthy transition ("" if none)
    stop_latency_s: float  # newest unhealthy transition -> motion stop sent [s]
    rtt_s: float  # round trip of the newest burst's fastest time exchange [s]
    clock_offset_us: float  # device minus host at the newest burst [us]
    clock_drift_ppm: float  # device clock rate error [ppm]
    clock_residual_us: float  # RMS residual of the offset/drift fit [us]
    device_rx_crc_errors: int  # as the device reports them (GBL1 HEARTBEAT)
    device_rx_drops: int


@dataclass(frozen=True)
class FeedbackSamples:
    """Feedback samples (n,), oldest first."""

    t_dev_us: np.ndarray  # (n,) int64 device clock [us]
    t_rx_ns: np.ndarray  # (n,) int64 host monotonic_ns at reception
    yaw_rad: np.ndarray  # (n,) float64
    pitch_rad: np.ndarray  # (n,) float64
    yaw_rate_rad_s: np.ndarray  # (n,) float64
    pitch_rate_rad_s: np.ndarray  # (n,) float64
    flags: np.ndarray  # (n,) uint32, protocol-specific bits

    def __len__(self) -> int:
        return len(self.t_dev_us)


_FIELDS = (
    "t_dev_us",
    "t_rx_ns",
    "yaw_rad",
    "pitch_rad",
    "yaw_rate_rad_s",
    "pitch_rate_rad_s",
    "flags",
)
_DTYPES = (np.int64, np.int64, np.float64, np.float64, np.float64, np.float64, np.uint32)


@dataclass
class FeedbackBuffer:
    """Ring buffer of the newest ``capacity`` feedback samples (thread-safe)."""

    capacity: int = 120_000  # 2 min at 1 kHz
    cols: list[np.ndarray] = field(init=False)
    n: int = field(init=False, default=0)  # samples ever appended
    lock: threading.Lock = field(init=False, default_factory=threading.Lock)

    def __post_init__(self) -> None:
        self.cols = [np.zeros(self.capacity, dt) for dt in _DTYPES]

    def append(self, row: tuple[int, int, float, float, float, float, int]) -> None:
        with self.lock:
            i = self.n % self.capacity
            for col, v in zip(self.cols, row, strict=True):
                col[i] = v
            self.n += 1

    def newest(self, count: int | None = None) -> FeedbackSamples:
        """The newest ``count`` samples (default: all kept)."""
        with self.lock:
            kept = min(self.n, self.capacity)
            m = kept if count is None else min(count, kept)
            idx = (np.arange(self.n - m, self.n) % self.capacity).astype(np.int64)
            return FeedbackSamples(*(col[idx].copy() for col in self.cols))

    def between(self, t0_dev_us: int, t1_dev_us: int) -> FeedbackSamples:
        """Samples with ``t0 <= t_dev_us <= t1`` (device clock)."""
        s = self.newest()
        keep = (s.t_dev_us >= t0_dev_us) & (s.t_dev_us <= t1_dev_us)
        return FeedbackSamples(*(getattr(s, f)[keep] for f in _FIELDS))
