"""agents.tile_policy: the tile layout, each tile's features from its own part of the
observation, locality of the logits, and the policy inside SB3 (clone, save, load)."""

from __future__ import annotations

import functools

import gymnasium as gym
import numpy as np
import pytest
import torch

import er_env  # noqa: F401
from agents.baselines import tile_cells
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


def test_layout_is_the_action_grid_and_greedys_cells(env):
    u = env.unwrapped
    lay = tile_layout(env)
    n = int(env.action_space.n)
    assert len(lay["rects"]) == len(lay["centres"]) == len(lay["priority"]) == n
    tiles = [u.action.centre(k) for k in range(n)]
    cells = tile_cells(u.observation.grid, tiles, u.action.p.hfov_rad, u.action.p.vfov_rad)
    for k, (r0, r1, c0, c1) in enumerate(lay["rects"]):
        want = np.zeros_like(cells[k])
        want[r0:r1, c0:c1] = True
        assert (cells[k] == want).all(), k
    # centres in the observation's coordinates: the gimbal pointed at a tile reads them back
    by_name = {s.name: s.priority for s in u.task.sectors}
    for k, (a, e) in enumerate(tiles):
        unit = [u.observation.unit_az(a), u.observation.unit_el(e)]
        assert lay["centres"][k] == pytest.approx(unit)
        want = by_name.get(u.task.sector_of(a, e), u.task.cfg.unsectored_priority)
        assert lay["priority"][k] == want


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
