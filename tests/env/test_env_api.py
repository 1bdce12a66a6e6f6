"""Gymnasium / SB3 conformance over every registered id, spaces, seeding, vectorisation,
pickling and errors."""

from __future__ import annotations

import pickle
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
from env_helpers import same
from gymnasium.utils.env_checker import check_env as gym_check_env
from stable_baselines3.common.env_checker import check_env as sb3_check_env

import er_env
from er_core.gimbal import LinkError
from er_core.io import RecordingError
from er_env import ScanEnv

torch.set_num_threads(1)

FAST = "EventRadar/Scan-Fast-v0"

# Warnings accepted on purpose, each with its reason:
ALLOWED = (
    # SB3 treats every 3-D Box as an image candidate; the polar memory is float32 in [0, 1]
    # by design (policies use normalize_images=False or a custom extractor; issue 7)
    "It seems that your observation memory is an image but its `dtype` is",
    "It seems that your observation space memory is an image but the upper and lower bounds",
    "The minimal resolution for an image is 36x36",
    # the candidate table is (K, 8) on purpose; SB3's CombinedExtractor flattens it
    "Your observation candidates has an unconventional shape",
    # headless OpenCV builds have no GUI: human rendering is skipped with this warning
    "render_mode='human' needs an OpenCV build with a GUI",
)


def _check_warnings(caught: list[warnings.WarningMessage]) -> None:
    bad = [str(w.message) for w in caught if not any(a in str(w.message) for a in ALLOWED)]
    assert not bad, bad


@pytest.mark.parametrize("env_id", er_env.ENV_IDS)
def test_env_checkers_pass_without_unlisted_warnings(env_id):
    env = gym.make(env_id)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped)
        sb3_check_env(env.unwrapped, warn=True, skip_render_check=True)
    _check_warnings(caught)
    env.close()


@pytest.mark.parametrize("action", ["continuous", "discrete_grid", "sector"])
@pytest.mark.parametrize("observation", ["dict", "flat"])
def test_every_part_combination_passes_the_gymnasium_checker(action, observation):
    env = gym.make(FAST, action=action, observation=observation)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        gym_check_env(env.unwrapped, skip_render_check=True)
    _check_warnings(caught)


def test_observations_stay_in_space_every_step():
    env = gym.make(FAST, action="continuous")
    env.action_space.seed(3)
    obs, _ = env.reset(seed=3)
    assert env.observation_space.contains(obs)
    for _ in range(40):
        obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
        assert env.observation_space.contains(obs)
        assert isinstance(reward, float) and np.isfinite(reward)
        assert set(info["rewards"]) == {"first_detection", "false_track", "breach", "slew"}
        assert reward == pytest.approx(sum(info["rewards"].values()))
        assert not terminated and not truncated


def _rollout(env_id: str, seed: int, n: int, **kwargs) -> list:
    env = gym.make(env_id, **kwargs)
    env.action_space.seed(seed)
    out = [env.reset(seed=seed)]
    for _ in range(n):
        out.append(env.step(env.action_space.sample()))
    env.close()
    return out


def test_same_seed_gives_identical_rollouts_for_200_steps():
    a = _rollout(FAST, 7, 200)
    b = _rollout(FAST, 7, 200)
    for k, (x, y) in enumerate(zip(a, b, strict=True)):
        same(x, y, f"step {k}")


def test_different_seeds_give_different_episodes():
    a = _rollout(FAST, 1, 3)
    b = _rollout(FAST, 2, 3)
    assert (
        not np.array_equal(a[0][1]["truth"]["az_rad"], b[0][1]["truth"]["az_rad"])
        if ("truth" in a[0][1])
        else not np.array_equal(a[1][4]["truth"]["az_rad"], b[1][4]["truth"]["az_rad"])
    )


def test_observations_are_fresh_arrays():
    env = gym.make(FAST)
    o1, _ = env.reset(seed=0)
    o2, *_ = env.step(0)
    for k in o1:
        assert not np.shares_memory(o1[k], o2[k])


@pytest.mark.parametrize("mode", ["sync", "async"])
def test_make_vec_runs(mode):
    envs = gym.make_vec(FAST, num_envs=2, vectorization_mode=mode)
    obs, _ = envs.reset(seed=0)
    assert obs["memory"].shape == (2, 7, 20, 94)
    for _ in range(3):
        obs, reward, _, _, info = envs.step(envs.action_space.sample())
    assert reward.shape == (2,) and "rewards" in info
    envs.close()


def test_sb3_subproc_vec_env_runs():
    from stable_baselines3.common.env_util import make_vec_env
    from stable_baselines3.common.vec_env import SubprocVecEnv

    # SB3 workers make the env by id: the "module:id" form imports er_env there first
    venv = make_vec_env(f"er_env:{FAST}", n_envs=2, seed=0, vec_env_cls=SubprocVecEnv)
    venv.reset()
    for _ in range(3):
        obs, reward, _, _ = venv.step(np.array([venv.action_space.sample() for _ in range(2)]))
    assert obs["candidates"].shape == (2, 8, 8) and reward.shape == (2,)
    venv.close()


def test_pickled_env_continues_identically():
    env = gym.make(FAST)
    env.reset(seed=5)
    for a in (3, 4, 5):
        env.step(a)
    clone = pickle.loads(pickle.dumps(env))
    for a in (6, 6, 14):
        same(env.step(a), clone.step(a))


def test_spec_round_trips_through_json():
    spec = gym.spec("EventRadar/Scan-v0")
    assert gym.envs.registration.EnvSpec.from_json(spec.to_json()) == spec


@pytest.mark.parametrize(
    "bad",
    [
        np.array([np.nan, 0.0], np.float32),
        np.array([1.5, 0.0], np.float32),
        np.zeros(3, np.float32),
    ],
)
def test_bad_continuous_actions_raise(bad):
    env = ScanEnv("scan", binning=4, action="continuous")
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action=.*(NaN|outside|shape)"):
        env.step(bad)


@pytest.mark.parametrize("bad", [24, -1, 2.0, np.array([1, 2])])
def test_bad_discrete_actions_raise(bad):
    env = ScanEnv("scan", binning=4)
    env.reset(seed=0)
    with pytest.raises(ValueError, match=r"action=.*(outside Discrete\(24\)|must be an integer)"):
        env.step(bad)


def test_a_missing_recording_or_gimbal_port_is_named():
    with pytest.raises(RecordingError, match=r"path/to/rec: no such recording or event file"):
        gym.make("EventRadar/Scan-v0", backend="replay", recording="path/to/rec")
    with pytest.raises(ValueError, match=r"backend='gimbal' needs port="):
        gym.make("EventRadar/Scan-v0", backend="gimbal")
    with pytest.raises(LinkError, match=r"/nonexistent/tty"):
        gym.make("EventRadar/Scan-v0", backend="gimbal", port="/nonexistent/tty")


def test_unknown_part_types_list_the_valid_names():
    with pytest.raises(
        ValueError, match=r"unknown action type 'grid' \(valid: continuous, discrete_grid, sector\)"
    ):
        ScanEnv("scan", binning=4, action="grid")
    with pytest.raises(
        ValueError, match=r"unknown backend type 'sim' \(valid: synthetic, replay, gimbal\)"
    ):
        ScanEnv("scan", binning=4, backend="sim")


def test_config_typos_fail_with_the_dotted_path(tmp_path):
    from er_core.config import ConfigError
    from er_env.config import ENV_CONFIG_DIR, load_env_config

    p = tmp_path / "bad.yaml"
    text = (ENV_CONFIG_DIR / "scan.yaml").read_text()
    p.write_text(text.replace("  breach: 1.0", "  breech: 1.0"))

    with pytest.raises(ConfigError, match=r"bad\.reward\.breech: unknown key"):
        load_env_config(p)


def test_a_nan_action_through_gym_make_raises_before_the_gimbal_moves():
    env = gym.make(FAST, action="continuous")
    env.reset(seed=0)
    before = env.unwrapped.backend.world.gimbal.target.copy()
    with pytest.raises(ValueError, match=r"contains NaN or inf"):
        env.step(np.array([0.0, np.nan], np.float32))
    np.testing.assert_array_equal(env.unwrapped.backend.world.gimbal.target, before)


def test_v0_ids_pin_the_verifier_their_operating_point_was_measured_with():
    """Scan*-v0 keep CHG-LISTA weights v1 (dense read-out, 1 %-FP threshold 3.6155) while
    the detector's default is v2; a weights file outside the package is taken as a path."""
    from er_env.scan_env import shared_verifier

    env = gym.make("EventRadar/Scan-Fast-v0")
    v = env.unwrapped.detector.verifier
    assert v.config.reference == "dense" and v.threshold == pytest.approx(3.6155)
    assert v is shared_verifier("chg_lista_v1.npz")
    from er_core.chg.verifier import default_weights_path

    assert shared_verifier(str(default_weights_path())).config.reference == "own"
    env.close()
