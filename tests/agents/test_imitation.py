"""agents.imitation: the expert's demonstrations and behaviour cloning into an SB3 policy."""

from __future__ import annotations

import functools

import numpy as np
import pytest
import torch

from agents.imitation import DEFAULTS, check_config, clone, collect
from agents.train import load_hyperparams, make_env, model_kwargs

ENV = "EventRadar/ScanEasy-Fast-v0"


def _vec(n_steps: int = 25):
    from stable_baselines3.common.vec_env import DummyVecEnv

    fn = functools.partial(make_env, ENV, {}, [3], repeat=True, max_episode_steps=n_steps)
    return DummyVecEnv([fn])


def test_config_defaults_and_errors_name_the_key():
    assert check_config({}, "ppo.yaml:X.pretrain") == DEFAULTS
    with pytest.raises(ValueError, match=r"X\.pretrain\.stepz: unknown key"):
        check_config({"stepz": 3}, "X.pretrain")
    with pytest.raises(ValueError, match="other than oracle"):
        check_config({"expert": "oracle"}, "X.pretrain")
    with pytest.raises(ValueError, match=r"X\.pretrain\.epochs: 0 must be an integer >= 1"):
        check_config({"epochs": 0}, "X.pretrain")


def test_demonstrations_are_the_experts_actions_with_discounted_returns():
    from agents.policies import load_policy

    vec = _vec(25)
    demo = collect(vec, ENV, {"max_episode_steps": 25}, "raster", 30, gamma=0.5)
    vec.close()
    assert demo.actions.shape == (30,) and demo.returns.shape == (30,)
    assert demo.obs["memory"].shape[0] == 30 and demo.episodes == 1
    # the raster's boustrophedon, restarted with the second episode (step 25)
    import gymnasium as gym

    env = gym.make(ENV, max_episode_steps=25)
    want = load_policy("raster", env, seed=0)
    obs, _ = env.reset(seed=3)
    first = [int(want.predict(obs)[0]) for _ in range(25)]
    assert demo.actions[:25].tolist() == first and demo.actions[25:].tolist() == first[:5]
    env.close()


def test_cloning_fits_the_expert():
    from stable_baselines3 import PPO

    torch.manual_seed(0)
    vec = _vec(40)
    demo = collect(vec, ENV, {"max_episode_steps": 40}, "raster", 40, gamma=0.99)
    hp = load_hyperparams("ppo", ENV)  # the shipped policy: the polar-grid CNN features
    policy, kwargs = model_kwargs({**hp, "n_steps": 16, "batch_size": 16})
    model = PPO(policy, vec, seed=0, device="cpu", **kwargs)
    before = model.policy.predict(demo.obs, deterministic=True)[0]
    cfg = {**DEFAULTS, "epochs": 100, "batch_size": 8, "learning_rate": 3.0e-3}
    fit = clone(model, demo, cfg, seed=0)
    vec.close()
    after = model.policy.predict(demo.obs, deterministic=True)[0]
    assert np.mean(after == demo.actions) == fit["action_agreement"]
    assert fit["action_agreement"] >= 0.9 > np.mean(before == demo.actions)
    assert fit["nll_per_epoch"][-1] < fit["nll_per_epoch"][0]


def test_dagger_round_labels_the_learners_states_with_the_expert():
    class Stay:  # a learner that always asks for tile 0
        def predict(self, obs, deterministic=True):
            return np.zeros(len(obs["gimbal"]), np.int64), None

    vec = _vec(25)
    demo = collect(vec, ENV, {"max_episode_steps": 25}, "raster", 20, gamma=0.9, learner=Stay())
    vec.close()
    # labels: the raster's own sequence (it does not depend on the observations) ...
    assert demo.actions.tolist() == [0] * 6 + [1] * 6 + [2] * 6 + [3] * 2
    # ... while the camera went where the learner sent it and stayed there
    yaw = demo.obs["gimbal"][:, 0]
    assert np.ptp(yaw[6:]) < 0.01


def test_dagger_config_is_validated():
    assert check_config({"dagger_rounds": 2}, "X")["dagger_steps"] == DEFAULTS["dagger_steps"]
    with pytest.raises(ValueError, match=r"X\.dagger_rounds: -1 must be an integer >= 0"):
        check_config({"dagger_rounds": -1}, "X")
