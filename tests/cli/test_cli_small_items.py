"""Issue 22, point 8: the small things a newcomer trips over, each pinned down."""

from __future__ import annotations

import hashlib
from pathlib import Path

import pytest
import yaml

import er_core
from agents import policies
from er_core.ablate import BenchSet, kite_case, kite_summary
from er_core.camera import CameraModel
from eventradar.cli import main
from eventradar.options import attach_values

SHIPPED_V1 = Path(er_core.__file__).parent / "chg" / "weights" / "chg_lista_v1.npz"


def test_version_prints_the_package_version(capsys):
    assert main(["--version"]) == 0
    assert capsys.readouterr().out == f"eventradar {er_core.__version__}\n"


def test_simulate_help_describes_the_command_and_lists_the_scenarios(capsys):
    with pytest.raises(SystemExit) as exc:
        main(["simulate", "--help"])
    assert exc.value.code == 0
    out = capsys.readouterr().out
    assert "Simulate a recording of the synthetic world" in out
    assert "packaged scenarios (--scenario NAME" in out
    for name in ("default", "static_windows", "kite_distractor", "night"):
        assert f"\n  {name} " in out


def test_train_verifier_help_names_the_eventradar_command(capsys):
    with pytest.raises(SystemExit):
        main(["train-verifier", "--help"])
    assert capsys.readouterr().out.startswith("usage: eventradar train-verifier ")


def test_a_negative_duration_gets_one_clear_line(tmp_path, capsys):
    assert main(["simulate", "--out", str(tmp_path / "rec"), "--duration", "-1s"]) == 2
    assert capsys.readouterr().err == "eventradar simulate: duration '-1s' must be > 0\n"
    assert not (tmp_path / "rec").exists()


def test_attach_values_joins_only_dash_led_numbers():
    assert attach_values(["--duration", "-1s", "--seed", "1"], ("--duration",)) == [
        "--duration=-1s", "--seed", "1",
    ]  # fmt: skip
    assert attach_values(["--duration", "--seed"], ("--duration",)) == ["--duration", "--seed"]


def test_train_verifier_refuses_to_overwrite_the_shipped_weights(capsys):
    before = hashlib.sha256(SHIPPED_V1.read_bytes()).hexdigest()
    assert main(["train-verifier", "--out", str(SHIPPED_V1)]) == 2
    err = capsys.readouterr().err
    assert err.startswith("eventradar train-verifier: ")
    assert "is a file shipped with EventRadar; write elsewhere, or add --overwrite" in err
    assert hashlib.sha256(SHIPPED_V1.read_bytes()).hexdigest() == before


def test_the_readme_never_writes_into_the_shipped_weights():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert "--out er_core/chg/weights/" not in readme


def test_kite_case_without_candidates_warns_and_writes_no_blank_figure(tmp_path):
    lines = []
    bench = BenchSet("kite_distractor", CameraModel.default(), [])
    kite = kite_case(bench, verifier=None, path=tmp_path / "kite_case.png", log=lines.append)
    assert lines == [
        "kite case: no drone, kite or bird candidate in 0 windows; kite_case.png not written "
        "(a larger --scale has some)"
    ]
    assert not (tmp_path / "kite_case.png").exists()
    assert kite_summary(kite).splitlines() == [
        "  drone  no candidate", "  kite   no candidate", "  bird   no candidate",
    ]  # fmt: skip


def test_kite_summary_is_a_line_per_class():
    kite = {"drone_n": 3.0, "drone_median_confidence": 1.5, "drone_median_pooled_confidence": 2.25,
            "kite_n": 0.0, "bird_n": 0.0}  # fmt: skip
    assert kite_summary(kite).splitlines()[0] == (
        "  drone     3 candidates, median confidence 1.50 | 2.25"
    )


def test_a_run_folder_named_after_its_algorithm_keeps_its_parent_in_the_label():
    assert policies.policy_label("ppo:runs/ppo/model.zip") == "ppo:runs/ppo"
    assert policies.policy_label("ppo:runs/x/model.zip") == "ppo:x"


def _run(tmp_path: Path, env_id: str) -> str:
    run = tmp_path / "run"
    run.mkdir()
    (run / "model.zip").write_bytes(b"")
    (run / "run.yaml").write_text(yaml.safe_dump({"config": {"env_id": env_id}}))
    return f"ppo:{run / 'model.zip'}"


def test_a_fast_tier_model_on_a_full_id_is_warned_about(tmp_path):
    spec = _run(tmp_path, "EventRadar/ScanEasy-Fast-v0")
    assert policies.env_mismatch(spec, "EventRadar/ScanEasy-v0") == (
        f"policy {spec!r} was trained on EventRadar/ScanEasy-Fast-v0 and is evaluated on "
        "EventRadar/ScanEasy-v0: a model of the -Fast tier on another tier (its observations "
        "differ)"
    )
    assert policies.env_mismatch(spec, "EventRadar/ScanEasy-Fast-v0") is None
    assert policies.env_mismatch("raster", "EventRadar/ScanEasy-v0") is None


def test_simulate_reports_the_size_it_wrote(tmp_path):
    from eventradar.cmd_sim import folder_mb

    (tmp_path / "sub").mkdir()
    (tmp_path / "a.npy").write_bytes(b"x" * 1_000_000)
    (tmp_path / "sub" / "b.csv").write_bytes(b"x" * 500_000)
    assert folder_mb(tmp_path) == 1.5
