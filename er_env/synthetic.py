"""The synthetic backend: the simulated world plus the env's intruders (``backend: synthetic``)."""

from __future__ import annotations

import dataclasses
import functools
import math
from typing import ClassVar

import numpy as np

from er_core.sim import DroneGenerator, SyntheticWorld
from er_core.sim.config import ScenarioConfig, load_scenario
from er_env.config import IntruderConfig
from er_env.types import Frame, GimbalLimits, GimbalState, Truth


def _binned(scenario: ScenarioConfig, binning: int) -> ScenarioConfig:
    if not binning or binning == scenario.camera.binning:
        return scenario
    return dataclasses.replace(
        scenario, camera=dataclasses.replace(scenario.camera, binning=binning)
    )


class SyntheticBackend:
    """:class:`er_core.sim.SyntheticWorld` plus intruders added at every reset.

    Args:
        scenario: scenario name or config (``configs/scenarios``).
        intruders: the generator of the drones added at every reset from its seed, or an
            :class:`~er_env.config.IntruderConfig` to build one from (beyond detection
            range, flying straight at the site: the ``approach`` state).
        binning: camera binning override (0: the scenario's).
    """

    follows_commands: ClassVar[bool] = True

    def __init__(
        self,
        scenario: ScenarioConfig | str = "default",
        *,
        intruders: DroneGenerator | IntruderConfig | None = None,
        binning: int = 0,
    ) -> None:
        cfg = scenario if isinstance(scenario, ScenarioConfig) else load_scenario(scenario)
        self.scenario = _binned(cfg, binning)
        if intruders is None or isinstance(intruders, IntruderConfig):
            intruders = DroneGenerator.from_config(
                intruders or IntruderConfig.default().replace(count=0)
            )
        if not isinstance(intruders, DroneGenerator):
            raise TypeError(
                f"intruders={intruders!r} must be a DroneGenerator, an IntruderConfig or None"
            )
        self.intruders = intruders
        self.world = SyntheticWorld(self.scenario, rng=0)
        self.camera = self.world.camera
        g = self.scenario.gimbal
        self.limits = GimbalLimits(
            tuple(math.radians(v) for v in g.yaw_limits_deg),
            tuple(math.radians(v) for v in g.pitch_limits_deg),
            math.radians(g.max_rate_deg_s),
        )

    def reset(self, seed: int | None = None) -> GimbalState:
        if seed is None:
            raise ValueError("the synthetic backend needs a seed (drawn from the env's np_random)")
        g_world, g_intr = np.random.default_rng(seed).spawn(2)
        world_seed = int(g_world.integers(2**63))
        self.world.reset(world_seed, extra_targets=self.intruders(g_intr), extra_rng=g_intr)
        yaw, pitch = self.world.gimbal.angles
        return GimbalState(float(yaw), float(pitch), 0.0, 0.0)

    def command(self, yaw_rad: float, pitch_rad: float) -> None:
        self.world.command(yaw_rad, pitch_rad)

    def read(self, window_us: int) -> Frame:
        step = self.world.step(window_us)
        gimbal = GimbalState.from_feedback(step.feedback_t_us, step.feedback_rad)
        return Frame(
            step.events,
            step.poses,
            step.t0_us,
            step.t1_us,
            gimbal,
            step.truth,
            feedback=(step.feedback_t_us, step.feedback_rad),
            labels=functools.partial(getattr, step.record, "labels"),
        )

    def truth_at_reset(self) -> Truth:
        """The drones at the episode's start (before the first window)."""
        yaw, pitch = self.world.gimbal.angles
        return self.world.truth_at(0, float(yaw), float(pitch))

    def close(self) -> None:
        pass
