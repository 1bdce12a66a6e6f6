"""``eventradar replay``: an episode recorded by the env, replayed by two policies in follow
mode, gives the same per-sector tables for both (the recording decides where the camera
looked) and the detected drone's latency of the live episode."""

from __future__ import annotations

import csv

import pytest
import yaml

from er_env import ScanEnv
from er_env.backends import SyntheticBackend
from eventradar.cli import main
from tests.env.env_helpers import absolute_action, drone_bearing, one_drone_config


@pytest.fixture(scope="module")
def recorded(tmp_path_factory):
    root = tmp_path_factory.mktemp("rec")
    cfg, scenario = one_drone_config(range_m=400.0, binning=2)
    env = ScanEnv(
        cfg, backend=SyntheticBackend(scenario, intruders=cfg.task.intruders, binning=2),
        record_to=root,
    )  # fmt: skip
    env.reset(seed=7)
    a = absolute_action(env, *drone_bearing())
    for _ in range(16):
        _, _, term, _, info = env.step(a)
        if term:
            break
    env.close()
    cfg_path = root / "env.yaml"
    cfg_path.write_text(
        yaml.safe_dump(
            {"inherit": "scan", "task": {"perimeter_m": 100.0}, "action": {"type": "continuous"}}
        )
    )
    return env.recorder.written[0], cfg_path, info["sectors"]["runway"]["latencies_s"]


def test_replay_command_writes_the_evaluate_tables(recorded, tmp_path, capsys):
    rec, cfg_path, latencies = recorded
    assert latencies, "the live episode detected its drone"
    out = tmp_path / "out"
    rc = main(["replay", str(rec), "--policy", "raster,random", "--env-config", str(cfg_path),
               "--out", str(out)])  # fmt: skip
    assert rc == 0
    for name in ("episodes.csv", "targets.csv", "sectors.csv", "sectors.md", "run.yaml"):
        assert (out / name).is_file(), name
    rows = list(csv.DictReader((out / "sectors.csv").read_text().splitlines()))
    runway = {r["policy"]: r for r in rows if r["sector"] == "runway"}
    assert runway["raster"]["detected"] == runway["random"]["detected"] == "1"
    assert float(runway["raster"]["lat_mean_s"]) == pytest.approx(latencies[0], abs=1e-3)
    run = yaml.safe_load((out / "run.yaml").read_text())
    assert run["config"]["mode"] == "follow" and run["command"][:2] == ["eventradar", "replay"]
    assert "runway" in capsys.readouterr().out


def test_replay_command_names_bad_input(recorded, tmp_path, capsys):
    rec, *_ = recorded
    out = ["--out", str(tmp_path / "out")]
    assert main(["replay", str(tmp_path / "nope"), "--policy", "raster", *out]) == 2
    assert "nope: no such recording or event file" in capsys.readouterr().err
    assert main(["replay", str(rec), "--policy", "raster", "--crop", "big", *out]) == 2
    assert "--crop 'big': expected WIDTHxHEIGHT" in capsys.readouterr().err
