"""Small scenario builders for the simulator tests (hand-made, exact expectations)."""

from __future__ import annotations

import dataclasses
import math

from er_core.sim.config import (
    ScenarioConfig,
    SceneConfig,
    SensorConfig,
    TargetConfig,
    load_scenario,
)

EMPTY_SCENE = SceneConfig.default().replace(
    n_buildings=0, n_trees=0, n_masts=0, n_clouds=0, horizon_contrast=0.0,
    sky_gradient_per_deg=0.0,
)  # fmt: skip
QUIET_SENSOR = SensorConfig.default().replace(ba_rate_hz=0.0, hot_pixel_fraction=0.0)


def replace(cfg, **kw):
    return dataclasses.replace(cfg, **kw)


def hover_scenario(range_m: float, *, model: str = "m30t", noise: bool = False) -> ScenarioConfig:
    """One hovering drone at ``range_m`` straight ahead, empty sky, camera staring at it."""
    base = load_scenario("default")
    alt = 0.0
    target = TargetConfig(model=model, state="hover", az_deg=0.0, range_m=range_m, alt_m=alt)
    gimbal = replace(base.gimbal, initial_yaw_deg=0.0, initial_pitch_deg=0.0)
    return replace(
        base,
        scene=EMPTY_SCENE,
        sensor=base.sensor if noise else QUIET_SENSOR,
        targets=(target,),
        gimbal=gimbal,
        distractors=(),
    )


def deg(x: float) -> float:
    return math.radians(x)
