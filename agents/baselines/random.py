"""The random baseline: uniform over the admissible actions, from the policy's own generator."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.baselines.common import ScanPolicy, positive_int


class RandomPolicy(ScanPolicy):
    """Uniform over the action space, redrawn every ``hold_steps`` windows.

    Uniform over what the joint limits admit: the admissible grid tiles, the sub-box of
    absolute continuous actions inside the limits; sectors and relative steps uniformly.

    Draws come from the policy's own ``np.random.Generator`` seeded by ``seed`` (not
    ``action_space.sample``), so a run is reproducible on its own; ``reset`` does not
    reseed, so episodes differ. ``deterministic`` is ignored: this policy is random by
    definition. Works with every action type (continuous relative included).

    Args:
        hold_steps: windows each draw is held.
    """

    name = "random"
    action_types = ("discrete_grid", "continuous", "sector")
    modes = ("absolute", "relative")

    def __init__(self, env: Any, *, seed: int = 0, hold_steps: int = 1) -> None:
        self.hold_steps = positive_int("hold_steps", hold_steps)
        super().__init__(env, seed=seed)

    def _build(self) -> None:
        if self.action_type == "discrete_grid":
            self._tiles = np.flatnonzero(self.admissible)  # (n,) admissible grid tiles
        elif self.action_type == "continuous" and self.env.action.cfg.mode == "absolute":
            lo, hi = (
                self.aim(self.yaw_range[0], self.pitch_range[0]),
                self.aim(self.yaw_range[1], self.pitch_range[1]),
            )
            self._box = (lo.astype(np.float64), hi.astype(np.float64))  # admissible sub-box

    def _reset(self) -> None:
        self._held: np.ndarray | None = None

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        if self._held is None or self.steps % self.hold_steps == 0:
            if self.action_type == "discrete_grid":
                self._held = self.tile_action(int(self.rng.choice(self._tiles)))
            elif self.action_type == "sector":
                self._held = self.tile_action(int(self.rng.integers(self.action_space.n)))
            elif self.env.action.cfg.mode == "absolute":
                self._held = self.rng.uniform(*self._box).astype(np.float32)
            else:  # relative steps: the env clips the command to the pointing range
                self._held = self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)
        return self._held.copy()
