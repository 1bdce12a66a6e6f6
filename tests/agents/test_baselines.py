"""The scan-policy baselines: action space and gimbal limits, raster coverage, determinism,
observation variants, hand-built observations for the greedy heuristic, the oracle."""

from __future__ import annotations

import dataclasses
import math

import gymnasium as gym
import numpy as np
import pytest
import torch

import er_env  # noqa: F401  (registers the ids)
from agents.baselines import (
    BASELINES,
    GreedyPolicy,
    ScanPolicy,
    boustrophedon,
    smooth_round_robin,
    span_centres,
)
from er_env.backends import GimbalLimits
from er_env.observations import CANDIDATE_COLUMNS, MEMORY_CHANNELS

torch.set_num_threads(1)

ENV_ID = "EventRadar/ScanEasy-Fast-v0"
NAMES = ("random", "raster", "sector_raster", "greedy", "oracle")
EPS = 1e-9
TOL32 = 4 * float(np.finfo(np.float32).eps)  # [rad]: a float32 action over a ~1 rad range
SINCE = MEMORY_CHANNELS.index("since_observed")
MEM_CONFIRMED = MEMORY_CHANNELS.index("confirmed")


@pytest.fixture(scope="module")
def env():
    e = gym.make(ENV_ID)
    yield e
    e.close()


@pytest.fixture(scope="module")
def cont_env():
    e = gym.make(ENV_ID, action="continuous")
    yield e
    e.close()


# ----------------------------------------------------------------------------- helpers
def zero_obs(env) -> dict[str, np.ndarray]:
    sp = env.unwrapped.observation_space
    return {k: np.zeros(s.shape, s.dtype) for k, s in sp.spaces.items()}


def unit(env, az_rad: float, el_rad: float) -> tuple[float, float]:
    """A bearing normalised over the field of regard, as in the observation."""
    g = env.unwrapped.observation.grid
    return (
        (az_rad - 0.5 * (g.az0 + g.az1)) / (0.5 * g.span_az),
        (el_rad - 0.5 * (g.el0 + g.el1)) / (0.5 * (g.el1 - g.el0)),
    )


def with_candidate(obs, env, az_deg, el_deg, conf=0.6, confirmed=0.0, row=0):
    az_u, el_u = unit(env, math.radians(az_deg), math.radians(el_deg))
    c = dict.fromkeys(CANDIDATE_COLUMNS, 0.0)
    c.update(valid=1.0, az=az_u, el=el_u, confidence=conf, confirmed=confirmed)
    obs["candidates"][row] = [c[k] for k in CANDIDATE_COLUMNS]
    return obs


def with_gimbal(obs, env, yaw_rad, pitch_rad):
    obs["gimbal"][:2] = unit(env, yaw_rad, pitch_rad)
    return obs


def tile_cells(env, k: int) -> np.ndarray:
    """(H, W) bool: memory cells whose centre lies inside grid tile k's FOV."""
    u = env.unwrapped
    g, (yaw, pitch) = u.observation.grid, u.action.centre(k)
    p = u.action.p
    col = np.abs(g.az_rad - yaw) <= p.hfov_rad / 2
    row = np.abs(g.el_rad - pitch) <= p.vfov_rad / 2
    return np.outer(row, col)


def target_of(env, action) -> tuple[float, float]:
    """The gimbal target an action commands (absolute / grid: no state involved)."""
    return env.unwrapped.action.target(action, None)


def rollout(env, policy, steps: int, seed: int = 0) -> tuple[list, list]:
    obs, info = env.reset(seed=seed)
    policy.reset()
    actions, infos = [], []
    for _ in range(steps):
        action, state = policy.predict(obs)
        assert state is None
        actions.append(np.array(action))
        obs, _, terminated, truncated, info = env.step(action)
        infos.append(info)
        if terminated or truncated:
            break
    return actions, infos


# ----------------------------------------------------------------------------- registry
def test_registry_names_and_types(env):
    assert tuple(BASELINES) == NAMES
    for name, cls in BASELINES.items():
        policy = cls(env, seed=0)
        assert isinstance(policy, ScanPolicy) and policy.name == name


def test_pure_geometry():
    np.testing.assert_allclose(span_centres(0.0, 1.0, 0.5), [0.0, 0.5, 1.0])
    np.testing.assert_allclose(span_centres(0.0, 1.0, 0.4), [0.0, 1 / 3, 2 / 3, 1.0])
    assert span_centres(0.3, 0.3, 0.1).tolist() == [0.3]
    assert boustrophedon(np.array([1.0, 2.0]), np.array([9.0, 8.0])) == [
        (1.0, 9.0),
        (2.0, 9.0),
        (2.0, 8.0),
        (1.0, 8.0),
    ]
    w, cur = np.array([1.0, 0.5, 0.5]), np.zeros(3)
    picks = [smooth_round_robin(w, cur) for _ in range(40)]
    assert picks[:4] == [0, 1, 2, 0]
    assert np.bincount(picks).tolist() == [20, 10, 10]


# ----------------------------------------------------------------------------- raster
def test_raster_covers_every_tile_in_one_sweep(env):
    u = env.unwrapped
    rows, cols = u.action.shape
    policy = BASELINES["raster"](env, seed=0, dwell_steps=2)
    obs = zero_obs(env)
    actions = [int(policy.predict(obs)[0]) for _ in range(rows * cols * 2 + 1)]
    expected = [
        r * cols + c
        for r in range(rows)
        for c in (range(cols) if r % 2 == 0 else reversed(range(cols)))
    ]
    assert actions[:-1:2] == expected and actions[1::2] == expected
    assert sorted(set(actions)) == list(range(rows * cols))
    assert actions[-1] == expected[0]  # the next sweep starts over
    assert policy.tiles == [u.action.centre(k) for k in expected]


def fov_covered(env, tiles, hfov, vfov) -> np.ndarray:
    """Which points of a 0.25-deg lattice over the field of regard some tile's FOV holds."""
    f = env.unwrapped.cfg.field
    az = np.radians(np.arange(f.az_deg[0] + 0.125, f.az_deg[1], 0.25))
    el = np.radians(np.arange(f.el_deg[0] + 0.125, f.el_deg[1], 0.25))
    A, E = np.meshgrid(az, el)
    hit = np.zeros(A.shape, bool)
    for yaw, pitch in tiles:
        hit |= (np.abs(A - yaw) <= hfov / 2 + EPS) & (np.abs(E - pitch) <= vfov / 2 + EPS)
    return hit


@pytest.mark.parametrize("overlap", [0.0, 0.3])
def test_continuous_raster_covers_the_field_of_regard(cont_env, overlap):
    u = cont_env.unwrapped
    p = u.action.p
    policy = BASELINES["raster"](cont_env, seed=0, dwell_steps=1, overlap=overlap)
    assert fov_covered(cont_env, policy.tiles, p.hfov_rad, p.vfov_rad).all()
    az = sorted({t[0] for t in policy.tiles})
    assert np.diff(az).max() <= p.hfov_rad * (1 - overlap) + EPS
    if overlap == 0.0:  # the env's own tiling
        grid = gym.make(ENV_ID).unwrapped.action
        np.testing.assert_allclose(az, grid.az, atol=1e-9)
    obs = zero_obs(cont_env)
    for tile in policy.tiles:  # one sweep, in order, each action hitting its tile
        action, _ = policy.predict(obs)
        assert action.dtype == np.float32 and action.shape == (2,)
        np.testing.assert_allclose(target_of(cont_env, action), tile, atol=1e-6)


def test_raster_overlap_on_the_grid_maps_to_nearest_tiles(env):
    policy = BASELINES["raster"](env, seed=0, dwell_steps=1, overlap=0.5)
    u = env.unwrapped
    obs = zero_obs(env)
    for tile in policy.tiles:
        k = int(policy.predict(obs)[0])
        d = [math.dist(tile, u.action.centre(j)) for j in range(u.action_space.n)]
        assert d[k] <= min(d) + EPS  # half-way tiles tie


def test_raster_options_are_validated(env):
    with pytest.raises(ValueError, match=r"overlap=1.0 must be in \[0, 1\)"):
        BASELINES["raster"](env, overlap=1.0)
    with pytest.raises(ValueError, match="dwell_steps=0 must be an integer >= 1"):
        BASELINES["raster"](env, dwell_steps=0)


def test_episode_start_restarts_the_policy(env):
    policy = BASELINES["raster"](env, seed=0, dwell_steps=1)
    obs = zero_obs(env)
    first = [int(policy.predict(obs)[0]) for _ in range(5)]
    assert int(policy.predict(obs, episode_start=np.array([True]))[0]) == first[0]
    assert int(policy.predict(obs, episode_start=np.array([False]))[0]) == first[1]
    policy.reset()
    assert int(policy.predict(obs)[0]) == first[0]


# ----------------------------------------------------------------------------- sectors
def test_sector_raster_visits_sectors_by_priority(env):
    u = env.unwrapped
    policy = BASELINES["sector_raster"](env, seed=0, dwell_steps=2)
    obs = zero_obs(env)
    visits: dict[str, list[int]] = {s.name: [] for s in u.task.sectors}
    seq = [int(policy.predict(obs)[0]) for _ in range(2 * 40)]
    for k in seq[::2]:
        name = u.task.sector_of(*u.action.centre(k))
        visits[name].append(k)
    assert seq[::2] == seq[1::2]  # two windows per tile
    assert [len(v) for v in visits.values()] == [20, 10, 10]  # runway 1, west / east 0.5
    runway = [3, 4, 12, 11, 19, 20]  # the grid tiles centred in it, boustrophedon
    assert visits["runway"][:6] == runway and visits["runway"][6:12] == runway


def test_sector_action_type(env):
    senv = gym.make(ENV_ID, action="sector")
    dwell = senv.unwrapped.action.dwell
    policy = BASELINES["sector_raster"](senv, seed=0)
    obs = zero_obs(senv)
    seq = [int(policy.predict(obs)[0]) for _ in range(4 * dwell)]
    assert seq == [0] * dwell + [1] * dwell + [2] * dwell + [0] * dwell
    rnd = BASELINES["random"](senv, seed=0)
    assert all(senv.action_space.contains(rnd.predict(obs)[0]) for _ in range(20))
    for name in ("raster", "greedy", "oracle"):
        msg = f"the '{name}' baseline does not support action type 'sector'"
        with pytest.raises(ValueError, match=msg + r" \(supported: discrete_grid, continuous\)"):
            BASELINES[name](senv, seed=0)


def test_relative_continuous_is_refused(cont_env, monkeypatch):
    u = cont_env.unwrapped
    monkeypatch.setattr(u.action, "cfg", dataclasses.replace(u.action.cfg, mode="relative"))
    with pytest.raises(ValueError, match=r"needs continuous action\.mode in \('absolute',\)"):
        BASELINES["greedy"](cont_env, seed=0)
    BASELINES["random"](cont_env, seed=0)  # uniform over the Box: any mode


# ----------------------------------------------------------------------------- rollouts
NARROW = GimbalLimits(
    (math.radians(-25.0), math.radians(25.0)), (math.radians(3.0), math.radians(12.0)), math.pi
)


@pytest.mark.parametrize("kind", ["discrete_grid", "continuous"])
@pytest.mark.parametrize("name", NAMES)
def test_respects_gimbal_limits_and_action_space(env, cont_env, monkeypatch, name, kind):
    e = env if kind == "discrete_grid" else cont_env
    monkeypatch.setattr(e.unwrapped.backend, "limits", NARROW)
    policy = BASELINES[name](e, seed=0)
    actions, _ = rollout(e, policy, 25)
    assert len(actions) == 25
    for a in actions:
        assert e.action_space.contains(a), a
        if kind == "continuous":
            assert a.dtype == np.float32 and a.shape == (2,)
        else:
            assert a.dtype == np.int64 and a.shape == ()
        yaw, pitch = target_of(e, a)
        assert NARROW.yaw_rad[0] - TOL32 <= yaw <= NARROW.yaw_rad[1] + TOL32
        assert NARROW.pitch_rad[0] - TOL32 <= pitch <= NARROW.pitch_rad[1] + TOL32


@pytest.mark.parametrize("name", NAMES)
def test_same_seed_same_actions(env, name):
    a1, _ = rollout(env, BASELINES[name](env, seed=0), 60)
    a2, _ = rollout(env, BASELINES[name](env, seed=0), 60)
    assert len(a1) == 60
    np.testing.assert_array_equal(a1, a2)
    if name == "random":
        a3, _ = rollout(env, BASELINES[name](env, seed=1), 60)
        assert not np.array_equal(a1, a3)


@pytest.mark.parametrize("name", NAMES)
def test_flat_observation_gives_the_same_actions(env, name):
    flat = gym.make(ENV_ID, observation="flat")
    a_flat, _ = rollout(flat, BASELINES[name](flat, seed=0), 15)
    a_dict, _ = rollout(env, BASELINES[name](env, seed=0), 15)
    np.testing.assert_array_equal(a_flat, a_dict)


def test_batched_observation_gives_a_batched_action(env, cont_env):
    for e, shape in ((env, (1,)), (cont_env, (1, 2))):
        p1, p2 = BASELINES["greedy"](e, seed=0), BASELINES["greedy"](e, seed=0)
        obs = with_candidate(zero_obs(e), e, 20.0, 5.0)
        single, _ = p1.predict(obs)
        batched, _ = p2.predict({k: v[None] for k, v in obs.items()})
        assert batched.shape == shape
        np.testing.assert_array_equal(batched[0], single)
        with pytest.raises(ValueError, match="must hold one env, got 2"):
            p2.predict({k: np.stack([v, v]) for k, v in obs.items()})
    flat = gym.make(ENV_ID, observation="flat")
    p = BASELINES["raster"](flat, seed=0)
    with pytest.raises(ValueError, match="is neither the flat"):
        p.predict(np.zeros(7, np.float32))


# ----------------------------------------------------------------------------- greedy
def test_greedy_goes_to_the_tile_containing_a_candidate(env):
    u = env.unwrapped
    policy = GreedyPolicy(env, seed=0)
    obs = with_candidate(zero_obs(env), env, 20.0, 5.0)
    k = int(policy.predict(obs)[0])
    yaw, pitch = u.action.centre(k)
    assert k == 13  # row 1 (el 8 deg), column 5 (az 17.6 deg)
    assert abs(yaw - math.radians(20.0)) <= u.action.p.hfov_rad / 2
    assert abs(pitch - math.radians(5.0)) <= u.action.p.vfov_rad / 2


def test_greedy_continuous_aims_at_the_candidate(cont_env):
    policy = GreedyPolicy(cont_env, seed=0)
    obs = with_candidate(zero_obs(cont_env), cont_env, 20.0, 5.0)
    action, _ = policy.predict(obs)
    np.testing.assert_allclose(
        target_of(cont_env, action), (math.radians(20.0), math.radians(5.0)), atol=1e-6
    )


def test_greedy_ignores_weak_confirmed_and_invalid_candidates(env):
    obs = zero_obs(env)
    obs["memory"][SINCE] = 1.0  # never observed: the first runway tile wins the tile choice
    with_candidate(obs, env, 20.0, 5.0, conf=0.2, row=0)  # below the floor
    with_candidate(obs, env, -30.0, 5.0, conf=0.9, confirmed=1.0, row=1)
    with_candidate(obs, env, 30.0, 14.0, conf=0.9, row=2)
    obs["candidates"][2, CANDIDATE_COLUMNS.index("valid")] = 0.0
    with_candidate(obs, env, -20.0, 14.0, conf=0.9, row=3)  # at a confirmed track
    g = env.unwrapped.observation.grid
    idx = g.index(np.radians([-20.0]), np.radians([14.0]))[0]
    obs["memory"][MEM_CONFIRMED].reshape(-1)[idx] = 1.0
    assert int(GreedyPolicy(env, seed=0).predict(obs)[0]) == 3
    # the same table with a live candidate: it goes there instead
    with_candidate(obs, env, -40.0, 2.0, conf=0.3, row=4)
    assert int(GreedyPolicy(env, seed=0).predict(obs)[0]) == 16


def test_greedy_picks_the_largest_priority_times_since_observed(env):
    u = env.unwrapped
    west, runway = 9, 12  # row 1: az -29.3 deg (priority 0.5), az 5.9 deg (priority 1)
    assert u.task.sector_of(*u.action.centre(west)) == "west"
    assert u.task.sector_of(*u.action.centre(runway)) == "runway"
    for s_runway, expected in ((0.4, west), (0.6, runway)):
        obs = zero_obs(env)
        obs["memory"][SINCE][tile_cells(env, west)] = 1.0  # 0.5 x 1.0 = 0.5
        obs["memory"][SINCE][tile_cells(env, runway)] = s_runway  # 1 x 0.4 | 0.6
        policy = GreedyPolicy(env, seed=0, dwell_steps=3)
        assert [int(policy.predict(obs)[0]) for _ in range(3)] == [expected] * 3
    obs = zero_obs(env)
    obs["memory"][SINCE] = 1.0
    assert int(GreedyPolicy(env, seed=0).predict(obs)[0]) == 3  # ties: the lowest index


def test_greedy_rejects_an_absent_candidate_after_patience(env):
    policy = GreedyPolicy(env, seed=0, patience=3)
    obs = zero_obs(env)
    obs["memory"][SINCE] = 1.0
    seen = with_candidate({k: v.copy() for k, v in obs.items()}, env, 20.0, 5.0)
    assert int(policy.predict(seen)[0]) == 13
    assert [int(policy.predict(obs)[0]) for _ in range(3)] == [13, 13, 3]  # 3 absent -> tiles
    assert int(policy.predict(seen)[0]) == 3  # rejected: ignored while it cools down


def test_greedy_rejects_a_candidate_after_max_dwell(env):
    policy = GreedyPolicy(env, seed=0, max_dwell=4)
    obs = with_candidate(zero_obs(env), env, 20.0, 5.0)
    obs["memory"][SINCE] = 1.0
    assert [int(policy.predict(obs)[0]) for _ in range(5)] == [13] * 4 + [3]


def test_greedy_ignores_a_candidate_fixed_in_the_image(env):
    u = env.unwrapped
    off = (math.radians(-4.0), math.radians(3.0))
    a, b = u.action.centre(13), u.action.centre(10)
    policy = GreedyPolicy(env, seed=0, patience=1)
    base = zero_obs(env)
    base["memory"][SINCE] = 1.0

    def at(tile, az_off, el_off):
        o = with_gimbal({k: v.copy() for k, v in base.items()}, env, *tile)
        return with_candidate(
            o, env, math.degrees(tile[0] + az_off), math.degrees(tile[1] + el_off)
        )

    assert int(policy.predict(at(a, *off))[0]) == 13  # a first sighting is followed
    policy.predict(with_gimbal({k: v.copy() for k, v in base.items()}, env, *a))  # absent
    policy.predict(with_gimbal({k: v.copy() for k, v in base.items()}, env, *b))  # slewing
    # the camera now looks at tile 10: the same image offset is an artefact, another is not
    assert int(policy.predict(at(b, *off))[0]) != policy.nearest_tile(b[0] + off[0], b[1] + off[1])
    fresh = GreedyPolicy(env, seed=0)
    fresh.predict(with_gimbal({k: v.copy() for k, v in base.items()}, env, *b))
    assert int(fresh.predict(at(b, *off))[0]) == fresh.nearest_tile(b[0] + off[0], b[1] + off[1])


def test_greedy_takes_no_new_candidate_from_a_slewing_window(env):
    u = env.unwrapped
    policy = GreedyPolicy(env, seed=0)
    obs = zero_obs(env)
    obs["memory"][SINCE] = 1.0
    policy.predict(with_gimbal({k: v.copy() for k, v in obs.items()}, env, *u.action.centre(0)))
    moved = with_gimbal(with_candidate(obs, env, 20.0, 5.0), env, *u.action.centre(13))
    assert int(policy.predict(moved)[0]) == 3  # moved 47 deg: the table is not trusted
    assert int(policy.predict(moved)[0]) == 13  # still: it is


def test_greedy_with_a_still_rate_trusts_a_window_that_ended_at_rest(env):
    """Observations k windows apart (repeat=k): moved since the last one, but the gimbal
    came to rest inside the held windows -> the table is trusted; still slewing -> not."""
    u = env.unwrapped
    max_rate = u.observation.max_rate
    for rate_deg_s, want in ((0.3, 13), (20.0, 3)):
        obs = zero_obs(env)
        obs["memory"][SINCE] = 1.0
        policy = GreedyPolicy(env, seed=0, still_rate_deg_s=2.0)
        policy.predict(with_gimbal({k: v.copy() for k, v in obs.items()}, env, *u.action.centre(0)))
        moved = with_gimbal(with_candidate(obs, env, 20.0, 5.0), env, *u.action.centre(13))
        moved["gimbal"][2] = math.radians(rate_deg_s) / max_rate
        assert int(policy.predict(moved)[0]) == want, rate_deg_s


# ----------------------------------------------------------------------------- oracle
@pytest.mark.parametrize("kind", ["discrete_grid", "continuous"])
def test_oracle_points_at_the_drone(env, cont_env, kind):
    e = env if kind == "discrete_grid" else cont_env
    policy = BASELINES["oracle"](e, seed=0)
    _, infos = rollout(e, policy, 12)
    truth, (yaw, pitch) = infos[-1]["truth"], infos[-1]["gimbal_rad"]
    p = e.unwrapped.action.p
    frac = 1.0 if kind == "discrete_grid" else 0.1  # a grid tile holds it; an aim centres it
    assert abs(yaw - truth["az_rad"][0]) <= frac * p.hfov_rad
    assert abs(pitch - truth["el_rad"][0]) <= frac * p.vfov_rad


def test_greedy_max_stay_leaves_a_tile_that_keeps_showing_new_candidates(env):
    def chain(policy, n):  # a new candidate inside tile 13 at every call
        out = []
        for k in range(n):
            obs = with_candidate(zero_obs(env), env, 14.0 + 1.6 * k, 5.0)
            obs["memory"][SINCE] = 1.0
            out.append(int(policy.predict(obs)[0]))
        return out

    assert chain(GreedyPolicy(env, seed=0, patience=1), 6) == [13] * 6
    capped = GreedyPolicy(env, seed=0, patience=1, max_stay=3)
    assert chain(capped, 4) == [13, 13, 13, 3]  # the 4th in a row goes to the best other tile
    with pytest.raises(ValueError, match="max_stay=-1 must be an integer >= 0"):
        GreedyPolicy(env, seed=0, max_stay=-1)
