"""``eventradar drive`` end to end for 10 s against the device emulator in another process
(sim source, both protocols), and its recording replayed window for window."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import time

import pytest
import yaml

from er_core.io.recording import read_table
from er_env import ScanEnv
from er_env.recorder import DETECTION_DTYPE
from eventradar.cli import main
from tests.gimbal.gimbal_emulator_proc import REPO, EmulatorProc


@pytest.mark.parametrize("protocol", ["gbl1", "mavlink"])
def test_drive_runs_10_s_records_the_session_and_it_replays(protocol, tmp_path, capsys):
    if protocol == "mavlink":
        pytest.importorskip("pymavlink", reason="the [mavlink] extra")
    emu = EmulatorProc(tmp_path, protocol)
    try:
        rc = main([
            "drive", "--protocol", protocol, "--port", emu.port, "--policy", "raster",
            "--binning", "4", "--duration", "10s", "--record", str(tmp_path / "rec"),
            "--out", str(tmp_path / "out"),
        ])  # fmt: skip
        truth = emu.truth()
    finally:
        emu.close()
    assert rc == 0
    err = capsys.readouterr().err
    assert "link ok" in err and "stopped: duration 10.0 s" in err
    run = yaml.safe_load((tmp_path / "out" / "run.yaml").read_text())
    assert run["windows"] + run["skipped_windows"] >= 95  # 100 windows of 100 ms in 10 s
    assert run["late_ms"]["p50"] < 50 and run["stop"] == "duration 10.0 s"
    assert truth["rx_targets"] > 50  # commanded all along, then parked at (0, 0):
    assert abs(truth["yaw"]) < 1e-3 and abs(truth["pitch"]) < 1e-3
    rec = tmp_path / "rec" / "episode_0000"
    live = read_table(rec / "detections.csv", DETECTION_DTYPE)
    # replay: the same events and attitude samples (the windows the live loop skipped are
    # skipped there too), so the same detections window by window
    env = ScanEnv("scan", backend="replay", recording=str(rec), mode="follow")
    env.reset(seed=0)
    n = 0
    while True:
        _, _, _, trunc, info = env.step(0)
        mine = [(d["az_rad"], d["confidence"], d["accepted"]) for d in info["detections"]]
        theirs = live[live["t_us"] == info["t_us"]]
        assert mine == [(r["az_rad"], r["confidence"], bool(r["accepted"])) for r in theirs]
        n += 1
        if trunc:
            break
    assert info["replay"]["skipped_windows"] == run["skipped_windows"]
    env.close()
    assert n == run["windows"]


def test_ctrl_c_parks_the_gimbal_and_keeps_the_session(tmp_path):
    emu = EmulatorProc(tmp_path, "gbl1")
    env = dict(os.environ, PYTHONPATH=str(REPO), OMP_NUM_THREADS="1")
    cmd = [sys.executable, "-m", "eventradar", "drive", "--protocol", "gbl1", "--port", emu.port,
           "--policy", "raster", "--binning", "4", "--duration", "60s",
           "--record", str(tmp_path / "rec"), "--out", str(tmp_path / "out")]  # fmt: skip
    try:
        proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, env=env, cwd=REPO)
        seen = b""
        deadline = time.monotonic() + 180  # a cold numba cache compiles for a while
        while time.monotonic() < deadline and seen.count(b"\r") < 20:  # 20 status lines
            if select.select([proc.stderr], [], [], 1.0)[0]:
                chunk = os.read(proc.stderr.fileno(), 65536)
                if not chunk:
                    break
                seen += chunk
        moved = emu.truth()
        proc.send_signal(signal.SIGINT)
        err = (seen + proc.communicate(timeout=60)[1]).decode()
        parked = emu.truth()
    finally:
        emu.close()
    assert proc.returncode == 0, err
    last = err.replace("\r", "\n").strip().splitlines()[-1]
    assert last.startswith("stopped: interrupted (Ctrl-C or SIGTERM)"), last
    assert "Traceback" not in err
    assert abs(moved["yaw"]) > 1e-3  # the raster had moved it
    assert abs(parked["yaw"]) < 1e-3 and abs(parked["pitch"]) < 1e-3
    run = yaml.safe_load((tmp_path / "out" / "run.yaml").read_text())
    assert run["stop"].startswith("interrupted") and run["windows"] > 10
    assert (tmp_path / "rec" / "episode_0000" / "meta.yaml").is_file()
