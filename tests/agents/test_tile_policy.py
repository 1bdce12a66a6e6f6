"""agents.tile_policy: the tile layout, each tile's features from its own part of the
observation, locality of the logits, and the policy inside SB3 (clone, save, load)."""

from __future__ import annotations

import functools
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import er_env  # noqa: F401
from agents.policies import load_policy
from agents.tile_policy import TILE_FEATURES, TilePolicy, TileScoreExtractor, tile_layout
from agents.train import load_hyperparams, make_env, model_kwargs

ENV = "EventRadar/ScanEasy-Fast-v0"
F = {name: i for i, name in enumerate(TILE_FEATURES)}


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV)
    yield e
    e.close()


@pytest.fixture(scope="module")
def ext(env):
    return TileScoreExtractor(env.observation_space, **tile_layout(env))


def _blank(env) -> dict[str, np.ndarray]:
    """An empty observation: nothing seen anywhere, no candidates, gimbal at rest at 0, 0."""
    obs = {k: np.zeros(s.shape, np.float32) for k, s in env.observation_space.spaces.items()}
    return obs


def _feat(ext, obs) -> torch.Tensor:
    with torch.no_grad():
        return ext.tile_features({k: torch.as_tensor(v)[None] for k, v in obs.items()})[0]


def test_layout_is_the_closed_form_tiling_of_the_field(env):
    """Against the geometry written out: the field of regard az [-47, 47], el [-2, 18] deg
    in 1 deg cells (94 x 20, row 0 at the top), the camera's FOV (H, V) tiled by the fewest
    FOV-wide tiles, evenly overlapped (8 x 3), a tile's cells those whose centre lies within
    half a FOV of its centre. Independent of ``tile_cells`` and the action's own centres."""
    p = env.unwrapped.action.p
    h, v = math.degrees(p.hfov_rad), math.degrees(p.vfov_rad)  # 11.84, 6.68 deg
    n_az, n_el = math.ceil(94 / h), math.ceil(20 / v)
    assert (n_az, n_el) == (8, 3)
    az = [-47 + h / 2 + c * (94 - h) / (n_az - 1) for c in range(n_az)]
    el = [18 - v / 2 - r * (20 - v) / (n_el - 1) for r in range(n_el)]  # top row first
    want = []
    for e in el:
        rows = [i for i in range(20) if abs(17.5 - i - e) <= v / 2]  # cell centres 17.5 - i
        for a in az:
            cols = [j for j in range(94) if abs(-46.5 + j - a) <= h / 2]  # -46.5 + j
            want.append([rows[0], rows[-1] + 1, cols[0], cols[-1] + 1])
    lay = tile_layout(env)
    assert lay["rects"] == want
    assert lay["rects"][0] == [0, 7, 0, 12] and lay["rects"][-1] == [13, 20, 82, 94]
    # centres in the observation's [-1, 1] (half-spans 47 and 10 deg about az 0, el 8)
    centres = [[a / 47, (e - 8) / 10] for e in el for a in az]
    np.testing.assert_allclose(lay["centres"], centres, rtol=0, atol=1e-12)
    np.testing.assert_allclose(lay["half_fov"], [h / 2 / 47, v / 2 / 10], rtol=1e-12)

    # priorities: runway |az| <= 10 (1.0), west / east up to 45 deg (0.5), el 0..15 deg;
    # elsewhere the unsectored 0.25
    def priority(a, e):
        if not 0 <= e <= 15:
            return 0.25
        return 1.0 if abs(a) <= 10 else 0.5 if abs(a) <= 45 else 0.25

    assert lay["priority"] == [priority(a, e) for e in el for a in az]


def test_since_times_priority_is_greedys_tile_score(env, ext):
    greedy = load_policy("greedy", env)
    obs, _ = env.reset(seed=2)
    for a in (3, 3, 10, 10, 17):
        obs, *_ = env.step(np.int64(a))
    f = _feat(ext, obs).numpy().astype(np.float64)
    score = f[:, F["mean_since_observed"]] * f[:, F["priority"]]
    np.testing.assert_allclose(score, greedy.tile_scores(obs["memory"]), atol=1e-6)


def test_a_tile_sees_only_its_own_cells(env, ext):
    lay = tile_layout(env)
    r0, r1, c0, c1 = lay["rects"][0]
    others = lay["rects"][1:]
    # a memory cell of tile 0 that no other tile covers
    cell = next(
        (r, c)
        for r in range(r0, r1)
        for c in range(c0, c1)
        if not any(a <= r < b and d <= c < e for a, b, d, e in others)
    )
    obs = _blank(env)
    base = _feat(ext, obs)
    obs["memory"][4][cell] = 0.8  # the confidence channel
    f = _feat(ext, obs)
    changed = torch.nonzero((f != base).any(1)).flatten().tolist()
    assert changed == [0]
    assert f[0, F["max_confidence"]] == pytest.approx(0.8)
    assert f[0, F["mean_confidence"]] == pytest.approx(0.8 / ((r1 - r0) * (c1 - c0)))
    with torch.no_grad():
        x = {k: torch.as_tensor(v)[None] for k, v in obs.items()}
        y = {k: torch.as_tensor(v)[None] for k, v in _blank(env).items()}
        dl = (ext(x) - ext(y))[0, : ext.n_tiles]
    assert torch.nonzero(dl).flatten().tolist() == [0]  # only tile 0's logit moves


def test_candidates_and_gimbal_land_on_their_tile(env, ext):
    lay = tile_layout(env)
    k = 13
    obs = _blank(env)
    az, el = lay["centres"][k]
    obs["candidates"][0] = (1, az, el, 0.7, 0.3, 0.5, 0.1, 0)  # unconfirmed, at tile k
    obs["candidates"][1] = (1, az, el, 0.9, 0.3, 0.5, 0.1, 1)  # confirmed, same place
    obs["candidates"][2] = (0, az, el, 0.95, 0.3, 0.5, 0.1, 0)  # not valid: ignored
    obs["gimbal"][:2] = lay["centres"][5]
    obs["gimbal"][2:] = (0.3, 0.4)
    f = _feat(ext, obs)
    assert f[k, F["cand_best"]] == pytest.approx(0.7)
    assert f[k, F["cand_count"]] == pytest.approx(1 / obs["candidates"].shape[0])
    assert f[k, F["cand_confirmed"]] == 1
    assert f[:, F["cand_best"]].count_nonzero() == 1  # a tile centre lies in one tile's FOV
    assert f[:, F["here"]].tolist() == [float(i == 5) for i in range(ext.n_tiles)]
    assert f[5, F["distance"]] == pytest.approx(0.0, abs=1e-6)
    assert f[:, F["slew"]].tolist() == pytest.approx([0.5] * ext.n_tiles)


def test_non_grid_actions_are_refused():
    e = gym.make(ENV, action="continuous")
    with pytest.raises(ValueError, match="features: tiles needs action type discrete_grid"):
        tile_layout(e)
    e.close()


def test_clone_save_and_load_through_the_policy_spec(tmp_path):
    from stable_baselines3 import PPO
    from stable_baselines3.common.vec_env import DummyVecEnv

    from agents.imitation import DEFAULTS, clone, collect

    torch.manual_seed(0)
    fn = functools.partial(make_env, ENV, {}, [3], repeat=True, max_episode_steps=40)
    vec = DummyVecEnv([fn])
    demo = collect(vec, ENV, {"max_episode_steps": 40}, "greedy", 80, gamma=0.99)
    hp = {**load_hyperparams("ppo", ENV), "features": "tiles", "n_steps": 16, "batch_size": 16}
    policy, kwargs = model_kwargs(hp, env=vec.envs[0])
    assert policy is TilePolicy
    model = PPO(policy, vec, seed=0, device="cpu", **kwargs)
    with torch.no_grad():
        dist = model.policy.get_distribution(model.policy.obs_to_tensor(demo.obs)[0])
    assert float(dist.distribution.probs.max()) < 0.1  # untrained: near-uniform over the 24 tiles
    fit = clone(model, demo, {**DEFAULTS, "epochs": 60, "batch_size": 16, "learning_rate": 3e-3}, 0)
    assert fit["action_agreement"] >= 0.85
    path = tmp_path / "model.zip"
    model.save(path)
    vec.close()
    env = gym.make(ENV)
    loaded = load_policy(f"ppo:{path}", env)
    rows = [{k: v[i] for k, v in demo.obs.items()} for i in range(80)]
    got = np.array([int(loaded.predict(o)[0]) for o in rows])
    want = model.predict(demo.obs, deterministic=True)[0]
    assert (got == want).all()
    env.close()
