"""Value types of the synthetic world: what one ``SyntheticWorld.step`` returns.

Design notes. A window has two kinds of ground truth and each has one class. :class:`Truth`
is the drones at the window's reference time (its midpoint), one entry per drone: what
``er_env`` scores detections against and puts in ``info["truth"]`` (``er_env.types``
re-exports it; a replay or gimbal backend builds the same class). :class:`WindowRecord` is
the simulator's own record of the window: label rows for every object (drones,
distractors, insects), the true joint angles behind the events and event counts per source,
for recordings, metrics and tests. :class:`WorldStep` carries both beside the events and the
gimbal feedback, so a caller never reads the world's state after ``step``.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np

from er_core.pose import PoseTrack


@dataclass(frozen=True)
class Truth:
    """The drones at the window's reference time ``t_us`` (its midpoint), one entry each."""

    t_us: int
    track_id: np.ndarray  # (n,) int64
    az_rad: np.ndarray  # (n,) float64
    el_rad: np.ndarray  # (n,) float64
    range_m: np.ndarray  # (n,) float64
    in_view: np.ndarray  # (n,) bool: inside the image at t_us


@dataclass(frozen=True)
class WindowRecord:
    """The simulator's record of one window. ``labels`` is built on first access (a step
    that nobody asks for labels skips the formatting)."""

    _make_labels: Callable[[], np.ndarray] = field(repr=False)
    t_true_us: np.ndarray  # (n + 1,) int64 feedback instants
    true_angles_rad: np.ndarray  # (n + 1, 2) true yaw, pitch at those instants
    moving: bool  # the camera turned during the window
    counts: dict[str, int] = field(default_factory=dict)  # generated events per source
    object_events: dict[int, tuple[int, int]] = field(default_factory=dict)
    """track_id -> (silhouette, pulse) events generated in the window (before dead time)."""

    @cached_property
    def labels(self) -> np.ndarray:
        """(m,) LABELS_DTYPE, one row per object (targets, distractors, insects)."""
        return self._make_labels()


@dataclass(frozen=True)
class WorldStep:
    """One window of the synthetic world, ``[t0_us, t1_us)``."""

    t0_us: int
    t1_us: int
    events: np.ndarray  # (n,) EVENTS_DTYPE, time-sorted, t in [t0_us, t1_us)
    poses: PoseTrack  # the gimbal *feedback* (encoder noise) as attitudes, t0_us..t1_us
    feedback_t_us: np.ndarray  # (k + 1,) int64 feedback instants, t0_us..t1_us
    feedback_rad: np.ndarray  # (k + 1, 2) float64 fed-back yaw, pitch [rad]
    record: WindowRecord  # labels of every object, true angles, event counts
    _make_truth: Callable[[], Truth] = field(repr=False)

    @cached_property
    def truth(self) -> Truth:
        """The drones at the window's midpoint, built on first access (a projection per
        window that a recording or a detector run does not need)."""
        return self._make_truth()
