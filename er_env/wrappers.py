"""Wrappers over the scan env.

``ActionRepeat(env, repeat)``: one agent decision holds for ``repeat`` windows (frame skip,
as in Atari's ``frameskip``): the scheduler decides where to look every ``repeat x 100 ms``
instead of every window, which shortens the credit-assignment horizon of RL by that factor
and matches how a scan policy dwells (a tile is looked at for several windows anyway).
Wrap *outside* the ``TimeLimit`` that ``gym.make`` adds, so episodes keep their length in
windows. Rewards are summed over the held windows (also per component in
``info["rewards"]``), ``info["detections"]`` lists every verified candidate of those windows
and ``info["dt_s"]`` their total duration; the rest of ``info`` is the last window's. A
terminated or truncated window ends the repeat early.

A policy trained behind this wrapper is deployed on the plain env by holding its action for
``repeat`` windows between decisions (``agents.policies.SB3Policy`` does so when the run's
``run.yaml`` config records ``action_repeat``), which sees exactly the observations it was
trained on.
"""

from __future__ import annotations

from collections import Counter
from typing import Any

import gymnasium as gym


class ActionRepeat(gym.Wrapper):
    """Hold each action for ``repeat`` windows (see the module docstring)."""

    def __init__(self, env: gym.Env, repeat: int) -> None:
        if isinstance(repeat, bool) or not isinstance(repeat, int) or repeat < 1:
            raise ValueError(f"repeat={repeat!r} must be an integer >= 1")
        super().__init__(env)
        self.repeat = repeat

    def step(self, action: Any):
        total = 0.0
        rewards: Counter[str] = Counter()
        detections: list[dict[str, Any]] = []
        dt_s = 0.0
        for _ in range(self.repeat):
            obs, reward, terminated, truncated, info = self.env.step(action)
            total += float(reward)
            rewards.update(info.get("rewards", {}))
            detections.extend(info.get("detections", []))
            dt_s += float(info.get("dt_s", 0.0))
            if terminated or truncated:
                break
        info = dict(info, rewards=dict(rewards), detections=detections, dt_s=dt_s)
        return obs, total, terminated, truncated, info
