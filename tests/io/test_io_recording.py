"""Recordings: bit-exact round trips, refusal to overwrite, clear errors for bad files."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
import yaml
from tests_paths import REPO

from er_core.camera import CameraModel
from er_core.events import make_events
from er_core.io import (
    LABELS_DTYPE,
    POSE_YP_DTYPE,
    RecordingError,
    parse_duration_us,
    read_recording,
    write_recording,
)
from er_core.pose import PoseTrack


def sample(n: int = 5000, seed: int = 0):
    rng = np.random.default_rng(seed)
    cam = CameraModel.default()
    t = np.sort(rng.integers(0, 1_000_000, n))
    ev = make_events(t, rng.integers(0, 1280, n), rng.integers(0, 720, n), rng.integers(0, 2, n))
    poses = np.zeros(1001, POSE_YP_DTYPE)
    poses["t_us"] = np.arange(1001) * 1000
    poses["yaw_rad"] = rng.normal(0, 0.3, 1001)
    poses["pitch_rad"] = rng.normal(0, 0.05, 1001)
    labels = np.zeros(3, LABELS_DTYPE)
    labels["t_us"] = [50_000, 150_000, 250_000]
    labels["track_id"] = [0, 1, 1000]
    labels["x0"], labels["y0"], labels["x1"], labels["y1"] = 10, 20, 14, 23
    labels["class"] = ["drone", "kite", "insect"]
    labels["range_m"] = rng.uniform(500, 2500, 3)
    labels["freq_hz"] = [190.123456789, 12.0, 0.0]
    labels["az_rad"] = rng.normal(0, 1, 3)
    labels["state"] = ["hover", "flutter", "flyby"]
    meta = {"camera": cam.to_dict(), "source": "test", "seed": seed, "scenario": "unit"}
    return ev, poses, labels, meta


@pytest.mark.parametrize("fmt", ["npy", "h5"])  # h5py is in the dev extra: never skipped
def test_round_trip_is_bit_exact(tmp_path, fmt):
    ev, poses, labels, meta = sample()
    write_recording(tmp_path / "rec", ev, poses, labels, meta, events_format=fmt)
    rec = read_recording(tmp_path / "rec")
    assert rec.events.tobytes() == ev.tobytes()
    assert rec.pose_samples.tobytes() == poses.tobytes()
    assert rec.labels.dtype == LABELS_DTYPE and rec.labels.tobytes() == labels.tobytes()
    expect = PoseTrack.from_gimbal(poses["t_us"], poses["yaw_rad"], poses["pitch_rad"])
    assert np.array_equal(rec.poses.quat_xyzw, expect.quat_xyzw)
    assert rec.meta["seed"] == 0 and rec.meta["events_file"] == f"events.{fmt}"
    assert rec.camera.to_dict() == CameraModel.default().to_dict()
    assert rec.meta["counts"]["events"] == ev.size


def test_quaternion_poses_round_trip(tmp_path):
    ev, poses, _, meta = sample()
    track = PoseTrack.from_gimbal(poses["t_us"], poses["yaw_rad"], poses["pitch_rad"])
    write_recording(tmp_path / "rec", ev, track, None, meta)
    rec = read_recording(tmp_path / "rec")
    assert rec.labels is None
    assert np.array_equal(rec.poses.t_us, track.t_us)
    assert np.allclose(rec.poses.quat_xyzw, track.quat_xyzw, rtol=0, atol=2e-16)


def test_refuses_to_overwrite(tmp_path):
    ev, poses, labels, meta = sample()
    (tmp_path / "rec").mkdir()
    with pytest.raises(FileExistsError, match="already exists; recordings are never overwritten"):
        write_recording(tmp_path / "rec", ev, poses, labels, meta)
    assert list((tmp_path / "rec").iterdir()) == []
    assert [p.name for p in tmp_path.iterdir()] == ["rec"]  # no temporary left behind


def _written(tmp_path):
    ev, poses, labels, meta = sample()
    return write_recording(tmp_path / "rec", ev, poses, labels, meta)


def test_missing_files_and_keys_are_named(tmp_path):
    rec = _written(tmp_path)
    (rec / "poses.csv").rename(tmp_path / "poses.bak")
    with pytest.raises(RecordingError, match=r"poses\.csv: missing"):
        read_recording(rec)
    (tmp_path / "poses.bak").rename(rec / "poses.csv")
    meta = yaml.safe_load((rec / "meta.yaml").read_text())
    del meta["camera"]["K"]
    (rec / "meta.yaml").write_text(yaml.safe_dump(meta))
    with pytest.raises(RecordingError, match=r"meta\.yaml: camera\.K: missing key"):
        read_recording(rec)
    (rec / "meta.yaml").unlink()
    with pytest.raises(RecordingError, match=r"meta\.yaml: missing"):
        read_recording(rec)
    with pytest.raises(RecordingError, match="not a recording directory"):
        read_recording(tmp_path / "nowhere")


def test_malformed_csv_lines_name_file_line_and_field(tmp_path):
    rec = _written(tmp_path)
    lines = (rec / "poses.csv").read_text().splitlines()
    good = "\n".join(lines) + "\n"
    lines[3] = "2000,0.1"
    (rec / "poses.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match=r"poses\.csv:4: expected 3 fields, got 2"):
        read_recording(rec)
    lines[3] = "2000,abc,0.0"
    (rec / "poses.csv").write_text("\n".join(lines) + "\n")
    with pytest.raises(RecordingError, match=r"poses\.csv:4: yaw_rad: cannot parse 'abc'"):
        read_recording(rec)
    (rec / "poses.csv").write_text("t,yaw,pitch\n" + "\n".join(lines[1:]) + "\n")
    with pytest.raises(RecordingError, match=r"poses\.csv:1: header 't,yaw,pitch' is neither"):
        read_recording(rec)
    (rec / "poses.csv").write_text("t_us,yaw_rad,pitch_rad\n5,0,0\n5,0,0\n")
    with pytest.raises(RecordingError, match=r"poses\.csv: t_us: pose timestamps must increase"):
        read_recording(rec)
    (rec / "poses.csv").write_text(good)
    lab = (rec / "labels.csv").read_text().replace(",class,", ",klass,", 1)
    (rec / "labels.csv").write_text(lab)
    with pytest.raises(RecordingError, match=r"labels\.csv:1: missing column 'class'"):
        read_recording(rec)


def test_truncated_or_unsorted_events_are_rejected(tmp_path):
    rec = _written(tmp_path)
    data = (rec / "events.npy").read_bytes()
    (rec / "events.npy").write_bytes(data[: len(data) - 100])
    with pytest.raises(RecordingError, match=r"events\.npy: not a readable \.npy event file"):
        read_recording(rec)
    ev, _poses, _labels, _meta = sample()
    ev["t"][10], ev["t"][11] = ev["t"][11] + 5, ev["t"][11]
    np.save(rec / "events.npy", ev)
    with pytest.raises(
        RecordingError, match=r"events\.npy: events from 0: timestamps not sorted: t\[11\]"
    ):
        read_recording(rec)
    np.save(rec / "events.npy", sample()[0][:-3])
    with pytest.raises(
        RecordingError, match=r"holds 4997 events, meta\.yaml counts\.events says 5000"
    ):
        read_recording(rec)


def test_write_rejects_bad_input(tmp_path):
    ev, poses, labels, meta = sample()
    with pytest.raises(ValueError, match="meta: missing key 'camera'"):
        write_recording(tmp_path / "a", ev, poses, labels, {"source": "x"})
    with pytest.raises(ValueError, match=r"events: x\[\d+\]=\d+ outside the sensor"):
        write_recording(tmp_path / "b", ev, poses, labels, {**meta, "camera": CameraModel.pinhole(
            640, 360, 10.0).to_dict()})  # fmt: skip
    with pytest.raises(TypeError, match="poses: expected a PoseTrack or a structured array"):
        write_recording(tmp_path / "c", ev, [1, 2], labels, meta)
    assert not any(p.name.startswith(".") for p in tmp_path.iterdir())


def test_parse_duration():
    assert parse_duration_us("30s") == 30_000_000
    assert parse_duration_us("500ms") == 500_000
    assert parse_duration_us("250us") == 250
    assert parse_duration_us("2.5") == 2_500_000
    with pytest.raises(ValueError, match="duration 'abc': expected"):
        parse_duration_us("abc")


def test_simulate_cli_writes_a_reproducible_recording(tmp_path):
    out = tmp_path / "rec"
    scenario = str(REPO / "er_core/configs/scenarios/static_windows.yaml")
    cmd = [sys.executable, "-m", "eventradar", "simulate", "--scenario", scenario,
           "--out", str(out), "--duration", "300ms", "--seed", "4"]  # fmt: skip
    subprocess.run(cmd, check=True, capture_output=True, timeout=120)
    rec = read_recording(out)
    assert rec.meta["scenario"] == "static_windows" and rec.meta["seed"] == 4
    assert rec.events.size > 1000 and len(rec.poses) == 301
    assert rec.labels.size == 3 * 5 and set(rec.labels["class"]) == {"drone"}
    run = yaml.safe_load((out / "run.yaml").read_text())
    assert run["seeds"] == 4 and run["command"][:2] == ["eventradar", "simulate"]
    assert yaml.safe_load((out / "scenario.yaml").read_text())["name"] == "static_windows"
    again = subprocess.run(cmd, capture_output=True, text=True, timeout=120)
    assert again.returncode == 2 and "is not empty" in again.stderr
    cmd2 = [*cmd[:7], str(tmp_path / "rec2"), *cmd[8:]]
    subprocess.run(cmd2, check=True, capture_output=True, timeout=120)
    assert read_recording(tmp_path / "rec2").events.tobytes() == rec.events.tobytes()
