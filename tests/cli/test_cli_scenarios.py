"""Issue 22, point 5: a drone-free recording for calibrate, and scenario files anywhere
that inherit a packaged scenario by name."""

from __future__ import annotations

import dataclasses

from er_core.sim.config import load_scenario
from eventradar.cmd_sim import drone_free, simulate_parser


def test_no_drones_drops_every_drone_and_keeps_the_distractors():
    cfg = load_scenario("kite_distractor")
    assert cfg.targets and cfg.distractors
    free = drone_free(cfg)
    assert free.targets == () and free.random_targets.count == 0
    assert free.distractors == cfg.distractors and free.scene == cfg.scene
    assert free.name == "kite_distractor_no_drones"
    many = drone_free(load_scenario("many_targets"))
    assert many.random_targets.count == 0 and many.targets == ()


def test_simulate_offers_no_drones():
    args = simulate_parser().parse_args(["--out", "x", "--no-drones"])
    assert args.no_drones
    assert "--no-drones" in simulate_parser().format_help()


def test_a_scenario_outside_the_package_inherits_a_packaged_one_by_name(tmp_path, monkeypatch):
    site = tmp_path / "elsewhere" / "my_site.yaml"
    site.parent.mkdir()
    site.write_text("inherit: static_windows\nname: my_site\nvisibility_m: 5000.0\n")
    monkeypatch.chdir(tmp_path)
    cfg = load_scenario(str(site))
    base = load_scenario("static_windows")
    assert (cfg.name, cfg.visibility_m) == ("my_site", 5000.0)
    assert dataclasses.replace(cfg, name=base.name, visibility_m=base.visibility_m) == base
