"""The env's public value types: what a backend hands the env, and the gimbal's state.

``Truth`` (the drones at a window's reference time, what ``info["truth"]`` is built from) is
the synthetic world's own :class:`er_core.sim.types.Truth`, re-exported: the world computes
it, the synthetic backend passes it on, a replay backend builds the same class from its
labels, and a real gimbal has none (``Frame.truth is None``).
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np

from er_core.pose import PoseTrack
from er_core.sim.types import Truth

__all__ = [
    "TRUTH_DTYPE",
    "Frame",
    "GimbalLimits",
    "GimbalState",
    "StepOutcome",
    "Truth",
    "truth_from_rows",
    "truth_rows",
]

TRUTH_DTYPE = np.dtype(
    [
        ("t_us", "<i8"),
        ("track_id", "<i8"),
        ("az_rad", "<f8"),
        ("el_rad", "<f8"),
        ("range_m", "<f8"),
        ("in_view", "u1"),
    ]
)
"""Rows of an episode recording's ``truth.csv``: :class:`Truth` of every window, one row
per drone (floats written in their shortest round-trip form, so they read back bit for bit)."""


def truth_rows(truth: Truth) -> np.ndarray:
    """:class:`Truth` as :data:`TRUTH_DTYPE` rows."""
    rows = np.zeros(truth.track_id.size, TRUTH_DTYPE)
    rows["t_us"] = truth.t_us
    for name in ("track_id", "az_rad", "el_rad", "range_m", "in_view"):
        rows[name] = getattr(truth, name)
    return rows


def truth_from_rows(t_us: int, rows: np.ndarray) -> Truth:
    """The :class:`Truth` at ``t_us`` of :data:`TRUTH_DTYPE` rows (those of that window)."""
    return Truth(
        int(t_us),
        rows["track_id"].astype(np.int64),
        rows["az_rad"].astype(np.float64),
        rows["el_rad"].astype(np.float64),
        rows["range_m"].astype(np.float64),
        rows["in_view"].astype(bool),
    )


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
    feedback: tuple[np.ndarray, np.ndarray] | None = None
    """The joint feedback behind ``poses``, ``(t_us (k,), yaw/pitch (k, 2) [rad])``, where
    the backend has joint angles (what an episode recording stores as ``poses.csv``)."""
    labels: Callable[[], np.ndarray] | None = None
    """The window's label rows (``er_core.io.LABELS_DTYPE``, every object), built on call."""
    info: dict[str, Any] = field(default_factory=dict)
    """Backend-specific entries merged into the step's ``info`` (``replay``, ``link``)."""
    stop: str | None = None
    """Why the source cannot give another window (a recording's end, a lost link): the
    env truncates the episode with ``info["stop"]`` set to it."""


@dataclass
class StepOutcome:
    """What the task book saw happen in one window (the reward's input)."""

    detections: list[tuple[str, float, float]] = field(default_factory=list)
    """One (sector, priority, latency [s]) per drone first confirmed in this window."""
    false_tracks: int = 0  # confirmed tracks near no drone
    breaches: list[tuple[str, float]] = field(default_factory=list)  # (sector, priority)
