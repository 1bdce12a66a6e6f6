"""The env's public value types: what a backend hands the env, and the gimbal's state.

``Truth`` (the drones at a window's reference time, what ``info["truth"]`` is built from) is
the synthetic world's own :class:`er_core.sim.types.Truth`, re-exported: the world computes
it, the synthetic backend passes it on, a replay backend builds the same class from its
labels, and a real gimbal has none (``Frame.truth is None``).
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from er_core.pose import PoseTrack
from er_core.sim.types import Truth

__all__ = ["Frame", "GimbalLimits", "GimbalState", "StepOutcome", "Truth"]


@dataclass(frozen=True)
class GimbalState:
    """Attitude at the end of a window and its rates (from feedback)."""

    yaw_rad: float
    pitch_rad: float
    yaw_rate_rad_s: float
    pitch_rate_rad_s: float

    @classmethod
    def from_feedback(cls, t_us: np.ndarray, angles_rad: np.ndarray) -> GimbalState:
        """The last of (n,) int64 feedback instants [us] and (n, 2) yaw, pitch samples
        [rad], rates over the last 10 samples (10 ms at 1 kHz; fewer in a shorter track)."""
        n = min(10, angles_rad.shape[0] - 1)
        dt_s = (t_us[-1] - t_us[-1 - n]) * 1e-6
        rate = (angles_rad[-1] - angles_rad[-1 - n]) / dt_s
        return cls(
            float(angles_rad[-1, 0]), float(angles_rad[-1, 1]), float(rate[0]), float(rate[1])
        )


@dataclass(frozen=True)
class GimbalLimits:
    yaw_rad: tuple[float, float]  # joint limits [rad]
    pitch_rad: tuple[float, float]
    max_rate_rad_s: float  # slew rate limit [rad/s]


@dataclass
class Frame:
    """One window from a backend."""

    events: np.ndarray  # (n,) EVENTS_DTYPE, time-sorted, t in [t0_us, t1_us)
    poses: PoseTrack  # camera-to-world attitudes covering the window
    t0_us: int
    t1_us: int
    gimbal: GimbalState  # at t1_us
    truth: Truth | None = None  # None where nobody knows (a real gimbal)


@dataclass
class StepOutcome:
    """What the task book saw happen in one window (the reward's input)."""

    detections: list[tuple[str, float, float]] = field(default_factory=list)
    """One (sector, priority, latency [s]) per drone first confirmed in this window."""
    false_tracks: int = 0  # confirmed tracks near no drone
    breaches: list[tuple[str, float]] = field(default_factory=list)  # (sector, priority)
