"""Synthetic world: a fast, frame-free event-camera simulator of long-range drones under
active scanning (scene, targets, distractors, sensor, gimbal). See :mod:`er_core.sim.world`."""

import numpy as np

from er_core.sim.config import ScenarioConfig, load_scenario
from er_core.sim.edges import edge_events_kernel, silhouette_kernel
from er_core.sim.generator import DroneGenerator
from er_core.sim.pulses import pulse_kernel
from er_core.sim.readout import counting_sort, refractory_pack_kernel
from er_core.sim.sensor import noise_kernel
from er_core.sim.types import Truth, WindowRecord, WorldStep
from er_core.sim.world import SyntheticWorld, camera_for

__all__ = [
    "DroneGenerator",
    "ScenarioConfig",
    "SyntheticWorld",
    "Truth",
    "WindowRecord",
    "WorldStep",
    "camera_for",
    "load_scenario",
    "warm_up",
]


def warm_up() -> None:
    """Compile (or load from cache) the event kernels on tiny inputs (a benchmark calls it
    first, so that no timed window pays for compilation)."""
    acc = np.full((2, 2), 65536, np.uint32)
    z = np.zeros(1)
    one = np.zeros(1, np.uint64)
    edge_events_kernel(
        np.zeros((1, 8)), z, z, np.zeros(1, np.int64), np.zeros(1, np.uint8), z,
        np.zeros(1, np.uint8), z, np.zeros(0, np.uint64), acc, acc, 0.0, 1.0, one,
        np.zeros(1, np.int64),
    )  # fmt: skip
    noise_kernel(
        np.zeros((1, 2), np.uint64), np.ones(1), np.zeros(1, np.int64), np.zeros(1, np.int64),
        np.ones(1, np.int64), np.zeros(1, np.int64), 0, np.zeros(1, np.uint32), 10, one,
    )  # fmt: skip
    silhouette_kernel(
        np.zeros((1, 8)), np.zeros(1, np.uint8), np.zeros(1, np.uint8), np.zeros(1, np.int64),
        z, z, np.zeros(0, np.uint64), acc, acc, 0.0, 1.0, one, np.zeros(1, np.int64),
    )  # fmt: skip
    pulse_kernel(
        z, np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros((1, 6)), np.zeros(1, np.uint8),
        np.zeros(1, np.int64), np.zeros((1, 2, 2)), np.array([0.0, 1.0]), 1.0, 1.0, 0, 1, 2, 2,
        np.zeros((0, 4), np.uint64), one, np.zeros(1, np.int64),
    )  # fmt: skip
    keys = counting_sort(one, 4, np.zeros(5, np.int32))
    o = [
        np.zeros(1, np.int64),
        np.zeros(1, np.uint16),
        np.zeros(1, np.uint16),
        np.zeros(1, np.uint8),
    ]
    refractory_pack_kernel(keys, 0, 1, 2, np.full(4, -(2**62), np.int64), *o)
