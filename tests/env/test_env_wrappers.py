"""er_env.wrappers.ActionRepeat on a scripted env and on the real one."""

from __future__ import annotations

import gymnasium as gym
import numpy as np
import pytest

import er_env  # noqa: F401
from er_env.wrappers import ActionRepeat


class _Script(gym.Env):
    """Rewards 1, 2, 3, ... per step, one detection per step, terminated at ``end``."""

    observation_space = gym.spaces.Discrete(100)
    action_space = gym.spaces.Discrete(3)

    def __init__(self, end: int = 100) -> None:
        self.end, self.t, self.actions = end, 0, []

    def reset(self, *, seed=None, options=None):
        super().reset(seed=seed)
        self.t, self.actions = 0, []
        return 0, {}

    def step(self, action):
        self.t += 1
        self.actions.append(int(action))
        info = {"rewards": {"a": float(self.t), "b": 1.0}, "detections": [{"k": self.t}],
                "dt_s": 0.1, "t_us": self.t * 100_000}  # fmt: skip
        return self.t, float(self.t), self.t >= self.end, False, info


def test_one_decision_holds_for_repeat_windows_and_sums_rewards():
    env = ActionRepeat(_Script(), 3)
    env.reset(seed=0)
    obs, reward, terminated, truncated, info = env.step(2)
    assert env.unwrapped.actions == [2, 2, 2] and obs == 3
    assert reward == 6.0 and info["rewards"] == {"a": 6.0, "b": 3.0}
    assert [d["k"] for d in info["detections"]] == [1, 2, 3]
    assert info["dt_s"] == pytest.approx(0.3) and info["t_us"] == 300_000
    assert not (terminated or truncated)


def test_an_episode_end_stops_the_repeat_early():
    env = ActionRepeat(_Script(end=4), 3)
    env.reset(seed=0)
    env.step(1)
    obs, reward, terminated, _, info = env.step(1)
    assert terminated and obs == 4 and reward == 4.0 and info["dt_s"] == pytest.approx(0.1)


@pytest.mark.parametrize("repeat", [0, 1.5, True, "3"])
def test_repeat_must_be_a_positive_integer(repeat):
    with pytest.raises(ValueError, match="must be an integer >= 1"):
        ActionRepeat(_Script(), repeat)


def test_repeat_outside_the_time_limit_keeps_the_episode_length_in_windows():
    env = ActionRepeat(gym.make("EventRadar/ScanEasy-Fast-v0", max_episode_steps=7), 3)
    env.reset(seed=5)
    decisions, windows, truncated = 0, 0, False
    while not truncated:
        _, _, terminated, truncated, info = env.step(env.action_space.sample())
        assert not terminated
        decisions += 1
        windows += round(info["dt_s"] / 0.1)
    assert (decisions, windows) == (3, 7)  # 3 + 3 + the seventh window
    assert np.all(np.isfinite(info["gimbal_rad"]))
