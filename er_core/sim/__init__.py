"""Synthetic world: a fast, frame-free event-camera simulator of long-range drones under
active scanning (scene, targets, distractors, sensor, gimbal). See :mod:`er_core.sim.world`."""

from er_core.sim.config import ScenarioConfig, load_scenario
from er_core.sim.generator import DroneGenerator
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
]
