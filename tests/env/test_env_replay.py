"""The replay backend: an env episode recorded with ``record_to`` replays window for window
(follow), a virtual gimbal inside a wide recording (crop), and real recordings in both."""

from __future__ import annotations

import math
import shutil
import warnings

import gymnasium as gym
import numpy as np
import pytest
import torch
import yaml
from gymnasium.utils.env_checker import check_env

from er_core.camera import CameraModel
from er_core.io import RecordingError, read_recording, write_recording
from er_core.io.recording import read_table
from er_core.pose import PoseTrack
from er_env import ScanEnv
from er_env.backends import SyntheticBackend
from er_env.replay import END_OF_RECORDING, ReplayBackend, truth_from_labels
from er_env.task import TaskBook
from er_env.types import TRUTH_DTYPE, Truth
from tests.env.env_helpers import absolute_action, drone_bearing, one_drone_config, same
from tests.tests_paths import SHARED_REAL

torch.set_num_threads(1)
STEPS = 20


@pytest.fixture(scope="module")
def episode(tmp_path_factory):
    """One live episode at 640x360 (a hovering drone at 400 m, pointed at after one
    window elsewhere), recorded with ``record_to``: (cfg, recording path, live steps)."""
    root = tmp_path_factory.mktemp("episodes")
    cfg, scenario = one_drone_config(range_m=400.0, binning=2)
    env = ScanEnv(
        cfg, backend=SyntheticBackend(scenario, intruders=cfg.task.intruders, binning=2),
        record_to=root,
    )  # fmt: skip
    obs, info = env.reset(seed=7)
    live = [(obs, info)]
    actions = [absolute_action(env, 0.2, 0.05)] + [absolute_action(env, *drone_bearing())] * (
        STEPS - 1
    )
    for a in actions:
        obs, r, term, _, info = env.step(a)
        live.append((obs, r, term, info))  # on after the drone is detected: a longer record
    env.close()
    (path,) = env.recorder.written
    return cfg, path, live, actions


def _replay(cfg, path, **kw):
    return ScanEnv(cfg, backend="replay", recording=str(path), **kw)


def test_follow_replay_gives_the_live_episode_window_for_window(episode):
    cfg, path, live, actions = episode
    env = _replay(cfg, path, mode="follow")
    obs, info = env.reset(seed=123)  # follow mode: the seed changes nothing
    same(obs, live[0][0])
    n = len(live) - 1
    for k in range(n):
        obs, r, term, trunc, info = env.step(actions[k])
        lobs, lr, lterm, linfo = live[k + 1]
        same(obs, lobs, f"step {k}: obs")
        assert info["detections"] == linfo["detections"], f"step {k}"
        assert r == lr and term == lterm, f"step {k}"
        same(info["truth"], linfo["truth"], f"step {k}: truth")
        assert info["replay"]["mode"] == "follow" and not info["replay"]["commands_move_view"]
    assert info["sectors"] == linfo["sectors"]
    assert any(d["accepted"] for d in info["detections"])
    assert info["sectors"]["runway"]["latencies_s"], "the live episode confirmed the drone"
    # the drone was detected (terminated); the recording holds exactly the live windows
    assert term and trunc and info["stop"] == END_OF_RECORDING
    with pytest.raises(RuntimeError, match="the replay has ended; call reset"):
        env.step(actions[0])


def test_an_episode_recording_holds_events_feedback_truth_and_actions(episode):
    cfg, path, live, actions = episode
    rec = read_recording(path)
    n = len(live) - 1
    assert rec.meta["reset"]["seed"] == 7 and rec.meta["env"]["window_us"] == cfg.window_us
    assert rec.pose_samples.dtype.names == ("t_us", "yaw_rad", "pitch_rad")
    assert rec.pose_samples["t_us"][0] == 0 and rec.pose_samples["t_us"][-1] == n * 100_000
    truth = read_table(path / "truth.csv", TRUTH_DTYPE)
    assert truth.size == n and (truth["track_id"] == 0).all()
    np.testing.assert_array_equal(truth["range_m"], [s[3]["truth"]["range_m"][0] for s in live[1:]])
    acts = np.genfromtxt(path / "actions.csv", delimiter=",", names=True)
    np.testing.assert_array_equal(acts["a0"], [a[0] for a in actions[:n]])
    np.testing.assert_array_equal(acts["reward"], [s[1] for s in live[1:]])
    assert (rec.labels["class"] == "drone").sum() == n


def test_follow_replay_from_labels_alone_scores_the_same_latency(episode, tmp_path):
    """Without truth.csv the drone rows of labels.csv give the truth (bearings from their
    columns, interpolated in the window): the latency books within a window of the live one."""
    cfg, path, live, actions = episode
    copy = tmp_path / "rec"
    shutil.copytree(path, copy)
    (copy / "truth.csv").unlink()
    env = _replay(cfg, copy, mode="follow")
    env.reset(seed=0)
    for k in range(len(live) - 1):
        *_, info = env.step(actions[k])
    assert (
        info["sectors"]["runway"]["latencies_s"] == live[-1][3]["sectors"]["runway"]["latencies_s"]
    )


def test_replay_passes_the_env_checkers_in_both_modes(episode):
    cfg, path, *_ = episode
    for mode in ("follow", "crop"):
        env = _replay(cfg, path, mode=mode)
        with warnings.catch_warnings():
            warnings.simplefilter("ignore", UserWarning)  # gymnasium's float32 bounds notes
            check_env(env, skip_render_check=True)
        env.close()
    env = gym.make("EventRadar/Scan-v0", backend="replay", recording=str(path), mode="crop")
    env.reset(seed=0)
    env.step(env.action_space.sample())
    env.close()


def test_crop_replay_is_deterministic_per_seed_and_the_policy_moves_the_view(episode):
    cfg, path, *_ = episode

    def run(seed, actions):
        env = _replay(cfg, path, mode="crop")
        out = [env.reset(seed=seed)]
        for a in actions:
            out.append(env.step(a))
        return env, out

    env, _ = run(0, [])
    lo = absolute_action(env, *env.backend.limits.yaw_rad[:1], env.backend.limits.pitch_rad[0])
    hi = absolute_action(env, env.backend.limits.yaw_rad[1], env.backend.limits.pitch_rad[1])
    plan = [lo] * 3 + [hi] * 5
    env, a = run(5, plan)
    _, b = run(5, plan)
    same(a, b)
    _, c = run(6, plan)
    assert not np.array_equal(a[-1][0]["gimbal"], c[-1][0]["gimbal"])  # encoder noise
    info = a[-1][-1]
    assert info["replay"]["commands_move_view"]
    lim = env.backend.limits
    assert env.gimbal.yaw_rad == pytest.approx(lim.yaw_rad[1], abs=1e-3)
    assert env.gimbal.pitch_rad == pytest.approx(lim.pitch_rad[1], abs=1e-3)


def test_crop_camera_sees_the_drone_where_the_recording_did(episode):
    """The virtual camera pointed at the drone: its truth is in view and the drone's events
    land around its projected bearing; pointed away, the drone leaves the view."""
    cfg, path, *_ = episode
    env = _replay(cfg, path, mode="crop", crop=(160, 90))
    env.reset(seed=0)
    a = absolute_action(env, *drone_bearing())
    for _ in range(6):
        _, _, _, _, info = env.step(a)
    assert info["truth"]["in_view"].all()
    frame = env.last_frame
    assert frame.events.size > 0 and env.backend.camera.width == 160
    az, el = info["truth"]["az_rad"][0], info["truth"]["el_rad"][0]
    R = frame.poses.at(frame.t1_us)[0]
    p = np.array([math.cos(el) * math.sin(az), -math.sin(el), math.cos(el) * math.cos(az)]) @ R
    u, v, ok = env.backend.camera.ray_to_pixel(p[None])
    assert ok[0]
    near = (np.abs(frame.events["x"] - u[0]) < 4) & (np.abs(frame.events["y"] - v[0]) < 4)
    assert near.sum() > 20
    away = absolute_action(env, env.backend.limits.yaw_rad[0], env.backend.limits.pitch_rad[1])
    for _ in range(4):
        _, _, _, _, info = env.step(away)
    assert not info["truth"]["in_view"].any()


def test_truth_from_labels_without_bearings_goes_through_the_box_centre():
    cam = CameraModel.pinhole(101, 51, 10.0)
    poses = PoseTrack.from_gimbal([0, 1000], [0.1, 0.1], [0.02, 0.02])
    labels = np.zeros(
        2,
        [("t_us", "<i8"), ("track_id", "<i4"), ("x0", "<i4"), ("y0", "<i4"), ("x1", "<i4"),
         ("y1", "<i4"), ("class", "<U12")],
    )  # fmt: skip
    labels[0] = (500, 3, 48, 23, 53, 28, "drone")  # centre pixel (50, 25): the optical axis
    labels[1] = (500, 4, 0, 0, 3, 3, "bird")
    rows = truth_from_labels(labels, cam, poses)
    assert rows.size == 1 and rows["track_id"][0] == 3
    assert rows["az_rad"][0] == pytest.approx(0.1, abs=1e-12)
    assert rows["el_rad"][0] == pytest.approx(0.02, abs=1e-12)
    assert np.isnan(rows["range_m"][0]) and rows["in_view"][0]


def test_unknown_range_is_watched_in_a_sector_and_never_breaches():
    cfg, _ = one_drone_config()
    book = TaskBook(cfg.task)
    truth = Truth(50_000, np.array([0]), np.array([0.0]), np.array([0.05]), np.array([np.nan]),
                  np.array([True]))  # fmt: skip
    out = book.update(truth, [])
    assert book.targets[0].watched_us == 50_000 and not out.breaches
    assert not book.targets[0].breached


def test_bad_recordings_are_named(tmp_path, episode):
    cfg, path, *_ = episode
    broken = tmp_path / "broken"
    shutil.copytree(path, broken)
    (broken / "poses.csv").unlink()
    with pytest.raises(RecordingError, match=r"broken/poses.csv: missing"):
        ReplayBackend(broken)
    with pytest.raises(ValueError, match=r"mode='zoom' must be one of \('follow', 'crop'\)"):
        ReplayBackend(path, mode="zoom")
    ev = np.zeros(3, read_recording(path).events.dtype)
    ev["t"] = [0, 10, 20]
    short = write_recording(
        tmp_path / "short", ev, PoseTrack.from_gimbal([0, 50_000], [0, 0], [0, 0]),
        meta={"camera": CameraModel.pinhole(64, 32, 5.0).to_dict()},
    )  # fmt: skip
    env = ScanEnv(cfg, backend="replay", recording=str(short))
    env.reset(seed=0)
    with pytest.raises(RecordingError, match=r"short: the replayed span \[0, 50000\] us is"):
        env.step(env.action_space.sample())


# --------------------------------------------------------------------------- real data
ROS_BAG = SHARED_REAL / "ros_event_camera/event_camera_py/test_events_1/test_events_1.db3"
EVT2 = SHARED_REAL / "prophesee_via_expelliarmus/evt2_sample.raw"


def _real_config(tmp_path, window_us: int):
    """The scan task with one protected sector over the camera's view and a short window."""
    cfg = {
        "inherit": "scan",
        "window_us": window_us,
        "task": {
            "sectors": [{"name": "view", "az_deg": [-30, 30], "el_deg": [-30, 30], "priority": 1.0}]
        },
        "action": {"type": "continuous"},
    }
    p = tmp_path / "real.yaml"
    p.write_text(yaml.safe_dump(cfg))
    return p


@pytest.mark.skipif(not EVT2.exists(), reason=f"{EVT2} absent (the shared real data)")
@pytest.mark.parametrize("mode", ["follow", "crop"])
def test_a_real_prophesee_file_replays_in_both_modes(tmp_path, mode):
    """Prophesee's spinning disc (EVT 2.0, 640x480, 50 ms): 10 ms windows of a bare file
    with a stated 20 deg lens; in crop mode a 320x240 virtual camera pointed at the disc
    (centre (317, 203) px, radius 93-121 px) keeps its annulus, pointed away loses it."""
    env = ScanEnv(
        _real_config(tmp_path, 10_000), backend="replay", recording=str(EVT2), mode=mode,
        hfov_deg=20.0,
    )  # fmt: skip
    env.reset(seed=0)
    counts, kept = [], []
    while True:
        # crop: the centre of the reach, the recorded view's centre
        a = np.zeros(2, np.float32) if mode == "crop" else env.action_space.sample()
        _, _, _, trunc, info = env.step(a)
        counts.append(info["replay"]["source_events"])
        kept.append(info["replay"]["events"])
        if trunc:
            break
    # 50 ms of events from the first: five full windows and a sixth holding the last event
    assert len(counts) == 6 and counts[-1] == 1 and min(counts[:5]) > 100_000
    assert sum(counts) == 539_481  # every event of the file (shared/data/real/README.md)
    if mode == "follow":
        assert kept == counts
    else:
        assert 0.2 < sum(kept) / sum(counts) < 0.9


@pytest.mark.skipif(not ROS_BAG.exists(), reason=f"{ROS_BAG} absent (the shared real data)")
def test_a_real_ros_bag_replays_in_crop_mode(tmp_path):
    pytest.importorskip("er_core.io.rosbag", reason="the ROS 2 bag reader")
    env = ScanEnv(
        _real_config(tmp_path, 100_000), backend="replay", recording=str(ROS_BAG), mode="crop",
        hfov_deg=40.0,
    )  # fmt: skip
    obs, _ = env.reset(seed=0)
    n = 0
    while True:
        obs, _, _, trunc, _ = env.step(env.action_space.sample())
        n += 1
        assert env.observation_space.contains(obs)
        if trunc:
            break
    assert n == 21  # 2.078 s: 20 whole windows and the last 78 ms
