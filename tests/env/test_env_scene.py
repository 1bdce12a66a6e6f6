"""Hand-built scenes with exact expectations: pointing at a drone confirms it and pays the
first-detection reward; the task book's latency, breach and false-track rules; actions."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
import torch
from env_helpers import absolute_action, drone_bearing, one_drone_config

from er_core.sim import DroneGenerator, load_scenario
from er_core.tracker import Track
from er_env import ScanEnv
from er_env.actions import DiscreteGridAction, PointingRange
from er_env.backends import SyntheticBackend
from er_env.config import ActionConfig, FieldConfig, IntruderConfig, load_env_config
from er_env.task import TaskBook
from er_env.types import GimbalState, Truth

torch.set_num_threads(1)


def test_pointing_at_one_drone_confirms_it_and_pays_the_first_detection_reward():
    cfg, scenario = one_drone_config(range_m=400.0)
    backend = SyntheticBackend(scenario, intruders=cfg.task.intruders)
    env = ScanEnv(cfg, backend=backend)
    _, info = env.reset(seed=0)
    a = absolute_action(env, *drone_bearing(400.0))
    # slew -15 -> 2 deg at 180 deg/s, 720 deg/s^2: ~0.35 s; then 3 accepted of 5 windows
    paid = None
    for k in range(1, 16):
        _, _, terminated, _, info = env.step(a)
        assert info["truth"]["range_m"][0] == pytest.approx(400.0, abs=2.0)
        if info["rewards"]["first_detection"] > 0:
            paid = k
            break
    assert paid is not None, "no confirmed detection within 15 steps"
    assert paid >= 4  # 1 slew step at least + M = 3 accepted windows
    lat = info["sectors"]["runway"]["latencies_s"]
    assert len(lat) == 1 and 0 < lat[0] <= paid * 0.1
    # watched from the first window's midpoint (in the runway sector, inside the watch
    # range) until the confirming window's reference time
    (tr,) = [t for t in env.detector.tracks if t.confirmed]
    assert (paid - 1) * 100_000 <= tr.confirmed_us < paid * 100_000
    assert lat[0] == pytest.approx((tr.confirmed_us - 50_000) * 1e-6, abs=1e-12)
    tau = cfg.reward.latency_tau_s
    assert info["rewards"]["first_detection"] == pytest.approx(math.exp(-lat[0] / tau))
    assert terminated and info["truth"]["detected"].all()
    assert any(d["accepted"] for d in info["detections"])
    assert info["confirmed_tracks"] >= 1


def _truth(t_us, az_deg, el_deg, range_m) -> Truth:
    n = len(az_deg)
    return Truth(
        t_us,
        np.arange(n, dtype=np.int64),
        np.radians(az_deg),
        np.radians(el_deg),
        np.asarray(range_m, float),
        np.ones(n, bool),
    )


def _track(tid, az_deg, el_deg, confirmed_us) -> Track:
    return Track(
        tid,
        0,
        confirmed_us,
        math.radians(az_deg),
        math.radians(el_deg),
        190.0,
        confirmed_us=confirmed_us,
    )


def test_task_book_latency_breach_and_false_tracks():
    book = TaskBook(load_env_config("scan").task)
    # drone 0 watched at 1.0 s in the runway sector, drone 1 outside the watch range
    ev = book.update(_truth(1_000_000, [0.0, 30.0], [3.0, 3.0], [1400.0, 1600.0]), [])
    assert not ev.detections and book.targets[0].watched_us == 1_000_000
    assert book.targets[1].watched_us is None
    # a confirmed track on drone 0 at 3.5 s, and a track on empty sky
    tracks = [_track(1, 0.1, 3.0, 3_500_000), _track(2, -20.0, 5.0, 3_500_000)]
    ev = book.update(_truth(3_500_000, [0.0, 30.0], [3.0, 3.0], [1300.0, 1550.0]), tracks)
    assert ev.detections == [("runway", 1.0, pytest.approx(2.5))]
    assert ev.false_tracks == 1
    # the same tracks again: nothing new
    ev = book.update(_truth(3_600_000, [0.0, 30.0], [3.0, 3.0], [1290.0, 1540.0]), tracks)
    assert not ev.detections and not ev.false_tracks and not ev.breaches
    # drone 1 crosses the perimeter undetected: a breach in the east sector (priority 0.5)
    ev = book.update(_truth(9_000_000, [0.0, 30.0], [3.0, 3.0], [900.0, 480.0]), tracks)
    assert ev.breaches == [("east", 0.5)]
    assert book.done
    s = book.summary()
    assert s["runway"]["latencies_s"] == [pytest.approx(2.5)] and s["east"]["breaches"] == 1


def test_a_drone_confirmed_before_it_is_watched_has_zero_latency():
    book = TaskBook(load_env_config("scan").task)
    ev = book.update(_truth(500_000, [-20.0], [2.0], [1900.0]), [_track(1, -20.0, 2.0, 500_000)])
    assert ev.detections == [("west", 0.5, 0.0)]


def test_discrete_grid_tiles_cover_the_field_and_dwell_on_the_current_tile():
    field = FieldConfig.default()
    p = PointingRange.of(field, math.radians(11.84), math.radians(6.68))
    act = DiscreteGridAction(ActionConfig.default(), p, [])
    assert act.shape == (3, 8) and act.space.n == 24
    half = math.radians(11.84) / 2
    assert act.az[0] - half == pytest.approx(math.radians(-47.0))
    assert act.az[-1] + half == pytest.approx(math.radians(47.0))
    assert np.all(np.diff(act.az) <= 2 * half + 1e-12)  # no gaps between tiles
    g = GimbalState(*act.centre(9), 0.0, 0.0)
    assert act.target(9, g) == act.centre(9)  # the current tile: stay


def test_sector_action_sweeps_inside_its_sector_and_resumes_there():
    cfg = load_env_config("scan")
    env = ScanEnv(cfg, binning=4, action="sector")
    act = env.action
    act.reset(GimbalState(0.0, 0.0, 0.0, 0.0))
    g = GimbalState(0.0, 0.0, 0.0, 0.0)
    runway = env.task.sectors[0]
    seen = [act.target(0, g) for _ in range(3 * len(act.sweeps[0]))]
    assert len(set(seen)) == len(act.sweeps[0])  # every tile, dwell_steps = 3 windows each
    for yaw, _ in seen:
        assert runway.az_rad[0] <= yaw <= runway.az_rad[1]
    before = act._pos[0]
    act.target(1, g)
    assert act._pos[0] == before  # switching away keeps the runway sweep's place


def test_intruders_spawn_beyond_the_watch_range_and_approach():
    env = ScanEnv("scan", binning=4)
    env.reset(seed=11)
    _, _, _, _, info = env.step(0)
    r0 = info["truth"]["range_m"].copy()
    assert r0.size == 2 and np.all(r0 > env.cfg.task.watch_range_m)
    for _ in range(10):
        _, _, _, _, info = env.step(0)
    assert np.all(info["truth"]["range_m"] < r0)  # closing in (15-25 m/s)
    assert "truth" not in env.observation_space.spaces


def test_backend_adds_its_injected_intruders_after_the_scenario_objects():
    cfg = load_scenario("kite_distractor")
    n = len(cfg.targets) + cfg.random_targets.count + len(cfg.distractors)
    ic = IntruderConfig.default().replace(count=2)
    truths = []
    for intruders in (ic, DroneGenerator.from_config(ic)):
        backend = SyntheticBackend(cfg, intruders=intruders, binning=4)
        backend.reset(7)
        truths.append(backend.truth_at_reset())
    ids = truths[0].track_id
    assert ids[-2:].tolist() == [n, n + 1]
    assert ids.size == len(cfg.targets) + cfg.random_targets.count + 2
    assert np.all(truths[0].range_m[-2:] > 1700.0)
    np.testing.assert_array_equal(truths[0].az_rad, truths[1].az_rad)
    with pytest.raises(TypeError, match="intruders=2 must be a DroneGenerator"):
        SyntheticBackend(cfg, intruders=2)


def test_from_config_builds_the_env_of_a_yaml_file():
    from er_env.config import ENV_CONFIG_DIR

    env = ScanEnv.from_config(ENV_CONFIG_DIR / "scan_easy.yaml", binning=4)
    assert env.cfg.task.intruders.count == 1 and env.cfg.name == "scan_easy"
    _, info = env.reset(seed=0)
    _, _, _, _, info = env.step(0)
    assert info["truth"]["track_id"].size == 1


def test_continuous_relative_steps_from_the_last_command_and_clips():
    env = ScanEnv("scan", binning=4, action="continuous")
    cfg = dataclasses.replace(env.cfg.action, mode="relative", max_step_deg=5.0)
    from er_env.actions import ContinuousAction

    act = ContinuousAction(cfg, env.action.p, env.task.sectors)
    act.reset(GimbalState(0.0, math.radians(5.0), 0.0, 0.0))
    yaw, pitch = act.target(np.array([1.0, -0.5], np.float32), None)
    assert yaw == pytest.approx(math.radians(5.0)) and pitch == pytest.approx(math.radians(2.5))
    for _ in range(20):
        yaw, pitch = act.target(np.array([1.0, -1.0], np.float32), None)
    assert (yaw, pitch) == (act.p.az[1], act.p.el[0])  # held at the pointing range's corner


def test_dwell_channel_counts_the_windows_a_cell_stays_in_view():
    import gymnasium as gym

    from er_env.observations import MEMORY_CHANNELS

    dwell = MEMORY_CHANNELS.index("dwell")
    env = gym.make("EventRadar/ScanEasy-Fast-v0")
    u = env.unwrapped
    env.reset(seed=4)
    grid = u.observation.grid
    here = int(grid.index(*(np.array([v]) for v in u.action.centre(9)))[0])
    far = int(grid.index(*(np.array([v]) for v in u.action.centre(16)))[0])
    step = u.cfg.window_us * 1e-6 / u.cfg.observation.max_age_s
    seen = []
    for _ in range(8):
        obs, *_ = env.step(np.int64(9))
        seen.append(float(obs["memory"][dwell].ravel()[here]))
        assert obs["memory"][dwell].ravel()[far] == 0.0  # never in view
    # once the slew is over, one window more per step, exactly
    assert np.diff(seen[-5:]) == pytest.approx([step] * 4, abs=1e-6)
    for _ in range(3):
        obs, *_ = env.step(np.int64(16))
    assert obs["memory"][dwell].ravel()[here] == 0.0  # out of view again
    assert 0.0 < obs["memory"][dwell].ravel()[far] <= 3 * step + 1e-6
    env.close()
