"""End to end: simulated episodes -> SAGE -> CHG-LISTA -> tracks, and the detect CLI."""

import dataclasses
import math
import subprocess
import sys

import numpy as np
import pytest
import yaml

from er_core.chg import HarmonicVerifier
from er_core.detect import detect_windows, world_windows
from er_core.evidence import IntegrationConfig
from er_core.pipeline import EventRadar, PipelineConfig
from er_core.sim import SyntheticWorld
from er_core.sim.config import load_scenario


@pytest.fixture(scope="module")
def verifier():
    return HarmonicVerifier.pretrained()


def stare_at_one_drone(range_m: float):
    cfg = load_scenario("static_windows")
    target = dataclasses.replace(cfg.targets[0], az_deg=0.5, range_m=range_m)
    el_deg = math.degrees(math.asin(target.alt_m / range_m))  # the camera stares at it
    scan = dataclasses.replace(cfg.scan, pattern="stare", az_range_deg=(0.0, 1.0), el_deg=(el_deg,))
    return dataclasses.replace(cfg, targets=(target,), scan=scan)


def run_episode(cfg, seed, n_windows, verifier):
    world = SyntheticWorld(cfg, seed=seed)
    world.reset(seed=seed)
    radar = EventRadar(world.camera, verifier=verifier)
    return detect_windows(radar, world_windows(world, n_windows))


def test_one_hovering_drone_gives_one_confirmed_track_at_its_bearing_and_blade_pass(verifier):
    run = run_episode(stare_at_one_drone(500.0), 4, 50, verifier)
    labels = run.all_labels()
    drone = labels[labels["class"] == "drone"]
    az, el = float(drone["az_rad"].mean()), float(drone["el_rad"].mean())
    blade_hz = float(drone["freq_hz"].mean())
    confirmed = [t for t in run.tracks if t.confirmed]
    assert len(confirmed) == 1
    (track,) = confirmed
    assert math.degrees(math.hypot((track.az_rad - az) * math.cos(el), track.el_rad - el)) < 0.05
    assert track.freq_hz == pytest.approx(blade_hz, rel=0.03)
    assert len(run.tracks) == 1  # no duplicate or spurious tentative tracks
    # its detections carry `confirmed` from the confirming window on
    flags = [(t, d.confirmed) for t, ds in zip(run.t_us, run.detections, strict=True) for d in ds
             if d.track_id == track.track_id]  # fmt: skip
    assert len(flags) >= 3 and all(c == (t >= track.confirmed_us) for t, c in flags)


def test_no_confirmed_track_without_a_drone_among_birds_kites_and_aircraft(verifier):
    cfg = dataclasses.replace(load_scenario("kite_distractor"), targets=())
    run = run_episode(cfg, 3, 60, verifier)
    classes = set(run.all_labels()["class"])
    assert {"kite", "bird", "aircraft"} <= classes and "drone" not in classes
    assert sum(len(d) for d in run.detections) > 100  # the distractors were proposed
    assert not any(t.confirmed for t in run.tracks)


def test_detector_is_deterministic(verifier):
    cfg = stare_at_one_drone(700.0)
    a = run_episode(cfg, 1, 12, verifier)
    b = run_episode(cfg, 1, 12, verifier)
    key = [[(d.bbox, round(d.confidence, 6), d.freq_hz) for d in ds] for ds in a.detections]
    assert key == [[(d.bbox, round(d.confidence, 6), d.freq_hz) for d in ds] for ds in b.detections]


def test_detect_cli_on_a_simulated_recording(tmp_path):
    rec = tmp_path / "rec"
    out = tmp_path / "out"
    exe = [sys.executable, "-m", "eventradar"]
    sim = ["simulate", "--scenario", "static_windows", "--duration", "1.5s", "--seed", "2"]
    subprocess.run([*exe, *sim, "--out", str(rec)], check=True, capture_output=True)
    det = ["detect", str(rec), "--out", str(out), "--no-progress"]
    res = subprocess.run([*exe, *det], check=True, capture_output=True, text=True)
    assert "| EventRadar (ours, overall) |" in res.stdout
    assert "| EventRadar (paper, field data) | 0.911 | 0.991 | 0.949 | 0.990 |" in res.stdout
    for name in ("detections.csv", "tracks.csv", "table.md", "table.csv", "detect.png", "run.yaml"):
        assert (out / name).is_file(), name
    rows = np.genfromtxt(out / "detections.csv", delimiter=",", names=True)
    assert rows.size > 0 and set(np.unique(rows["accepted"])) <= {0.0, 1.0}
    check_detect_run_record_names_the_sub_command(out / "run.yaml", det)


def check_detect_run_record_names_the_sub_command(path, det):
    """Regression: ``detect``'s run.yaml held its argv without the sub-command."""
    run = yaml.safe_load(path.read_text())
    assert run["command"] == ["eventradar", *det]
    assert run["config"]["pipeline"]["window_us"] == 100_000 and "sage" in run["config"]
    assert run["versions"]["eventradar"] and run["scorer"] == "chg"


def test_detect_cli_names_a_missing_recording(tmp_path):
    res = subprocess.run([sys.executable, "-m", "eventradar", "detect", str(tmp_path / "nope")],
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 2
    assert "nope: not a recording directory" in res.stderr


def test_pooling_a_bearings_windows_confirms_a_far_drone_that_single_windows_miss(verifier):
    # an M30T past the benchmark's far end: at 1500 m weights v3 confirm it from single
    # windows too (6 of 30 accepted), at 1800 m single windows miss it (3 accepted)
    cfg = stare_at_one_drone(1800.0)
    world = SyntheticWorld(cfg, seed=6)
    world.reset(seed=6)
    windows = list(world_windows(world, 30))
    runs = {}
    for k in (1, 16):
        pipe = PipelineConfig.default().replace(
            integration=IntegrationConfig.default().replace(windows=k)
        )
        runs[k] = detect_windows(EventRadar(world.camera, pipe, verifier=verifier), windows)
    per_window = [d for ds in runs[1].detections for d in ds]
    assert all(d.confidence == d.window_confidence for d in per_window)
    pooled = [d for ds in runs[16].detections for d in ds]
    assert all(d.confidence >= d.window_confidence for d in pooled)
    # the same windows: per window the drone is hardly ever accepted, pooled it is
    hits = {k: sum(d.accepted for ds in r.detections for d in ds) for k, r in runs.items()}
    assert hits[16] >= 3 * max(hits[1], 1)
    assert not any(t.confirmed for t in runs[1].tracks)
    assert [t.confirmed for t in runs[16].tracks].count(True) == 1


def test_calibrate_cli_writes_a_site_threshold_that_detect_reads(tmp_path):
    import yaml

    from er_core.config import resolve_mapping
    from er_core.sim.config import SCENARIO_DIR

    # static_windows' site and raster without its drones
    scen = resolve_mapping(SCENARIO_DIR / "static_windows.yaml")
    scen.update(name="site_only", targets=[])
    (tmp_path / "site_only.yaml").write_text(yaml.safe_dump(scen))
    exe = [sys.executable, "-m", "eventradar"]
    rec, out = tmp_path / "rec", tmp_path / "site.yaml"
    sim = ["simulate", "--scenario", str(tmp_path / "site_only.yaml"), "--duration", "2s"]
    subprocess.run([*exe, *sim, "--seed", "8", "--out", str(rec)], check=True, capture_output=True)
    cal = ["calibrate", str(rec), "--fp-per-window", "0.25", "--out", str(out), "--no-progress"]
    res = subprocess.run([*exe, *cal], capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    pipe = PipelineConfig.from_yaml(out)
    assert f"threshold {pipe.threshold:.4f}" in res.stdout
    assert "0.250 false detections per window over 20 windows" in res.stdout
    # a recording with drones is refused, naming why
    rec2 = tmp_path / "rec2"
    sim = ["simulate", "--scenario", "static_windows", "--duration", "0.5s", "--seed", "2"]
    subprocess.run([*exe, *sim, "--out", str(rec2)], check=True, capture_output=True)
    res = subprocess.run([*exe, "calibrate", str(rec2), "--out", str(out), "--overwrite",
                          "--no-progress"], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 2 and "calibrate on a drone-free recording" in res.stderr


def test_polarity_veto_rejects_one_sided_trains_and_keeps_the_drone(verifier):
    """SAGE and CHG-LISTA read event times only, so the same windows with every event made
    ON give the same candidates and confidences; the polarity veto rejects all of them (a
    one-sided train is an edge swept across the pixels, not a periodic brightness) and
    accepts the drone's own, balanced events."""
    from er_core.pipeline import polarity_counts

    cfg = stare_at_one_drone(700.0)
    world = SyntheticWorld(cfg, seed=1)
    world.reset(seed=1)
    windows = list(world_windows(world, 12))
    one_sided = []
    for w in windows:
        ev = w.events.copy()
        ev["p"] = 1
        one_sided.append(dataclasses.replace(w, events=ev))
    runs = {
        name: detect_windows(EventRadar(world.camera, verifier=verifier), ws)
        for name, ws in (("balanced", windows), ("one-sided", one_sided))
    }
    key = {n: [[(d.bbox, d.confidence) for d in ds] for ds in r.detections]
           for n, r in runs.items()}  # fmt: skip
    assert key["balanced"] == key["one-sided"]
    accepted = {n: sum(d.accepted for ds in r.detections for d in ds) for n, r in runs.items()}
    assert accepted["balanced"] >= 3 and accepted["one-sided"] == 0
    assert [t.confirmed for t in runs["balanced"].tracks].count(True) == 1
    # the counts themselves: 3 ON of 4 events, all ON, one OFF, none
    rois = [np.array(p, np.uint8) for p in ([1, 1, 0, 1], [1, 1, 1], [0], [])]
    assert polarity_counts(rois).tolist() == [[3, 4], [3, 3], [0, 1], [0, 0]]
