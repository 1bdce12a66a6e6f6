"""Issue 22, point 2: one output rule for every command, and a Ctrl-C that leaves no
half-written output under the final name (:mod:`er_core.outputs`)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

from er_core.outputs import Interrupted, output_folder, prepare_output
from eventradar.cli import main, run_command

COMMANDS = {
    "simulate": [],
    "detect": ["no_such_recording"],
    "ablate": [],
    "evaluate": ["--policies", "raster"],
    "train": ["--algo", "ppo"],
    "replay": ["no_such_recording", "--policy", "raster"],
    "drive": ["--protocol", "gbl1", "--port", "loop://", "--policy", "raster"],
    "benchmark": [],
    "demo": [],
}


@pytest.fixture
def full(tmp_path):
    out = tmp_path / "out"
    out.mkdir()
    (out / "scores.md").write_text("a previous run")
    return out


@pytest.mark.parametrize("name", sorted(COMMANDS))
def test_every_command_refuses_a_non_empty_output_folder(name, full, capsys):
    assert main([name, *COMMANDS[name], "--out", str(full)]) == 2
    assert capsys.readouterr().err == (
        f"eventradar {name}: {full} is not empty (1 entries); --overwrite clears it first\n"
    )
    assert (full / "scores.md").read_text() == "a previous run"


def test_calibrate_refuses_an_existing_yaml(tmp_path, capsys):
    site = tmp_path / "site.yaml"
    site.write_text("pipeline: {}\n")
    assert main(["calibrate", "no_such_recording", "--out", str(site)]) == 2
    assert capsys.readouterr().err == (
        f"eventradar calibrate: {site} exists; --overwrite replaces it\n"
    )


@pytest.mark.parametrize("name", [*sorted(COMMANDS), "calibrate"])
def test_every_command_says_the_rule_in_its_help(name, capsys):
    with pytest.raises(SystemExit):
        main([name, "--help"])
    assert "--overwrite" in capsys.readouterr().out


def test_make_demo_reruns_into_its_folder():
    makefile = (Path(__file__).resolve().parents[2] / "Makefile").read_text()
    assert "eventradar demo --overwrite" in makefile


def test_overwrite_clears_the_folder_first(full):
    assert not prepare_output(full, overwrite=True).exists()
    empty = full.parent / "empty"
    empty.mkdir()
    assert not prepare_output(empty, overwrite=False).exists()


def test_overwrite_never_clears_the_folder_it_runs_in(full, monkeypatch):
    monkeypatch.chdir(full)
    with pytest.raises(ValueError, match="holds this folder or a checkout"):
        prepare_output(full, overwrite=True)
    assert (full / "scores.md").exists()


def test_a_ctrl_c_sets_the_partial_output_aside(full):
    with pytest.raises(Interrupted) as exc, output_folder(full, overwrite=True) as out:
        out.mkdir()
        (out / "episodes.csv").write_text("half")
        raise KeyboardInterrupt
    aside = full.parent / "out.interrupted"
    assert str(exc.value) == f"interrupted (Ctrl-C); partial output kept in {aside}"
    assert not full.exists()
    assert (aside / "episodes.csv").read_text() == "half"


def test_a_ctrl_c_ends_a_command_with_one_line(full, capsys):
    def job(argv):
        with output_folder(argv[0], overwrite=True) as out:
            out.mkdir()
            raise KeyboardInterrupt

    def bare(argv):
        raise KeyboardInterrupt

    assert run_command("evaluate", job, [str(full)]) == 130
    aside = full.parent / "out.interrupted"
    assert capsys.readouterr().err == (
        f"eventradar evaluate: interrupted (Ctrl-C); partial output kept in {aside}\n"
    )
    assert run_command("train-verifier", bare, []) == 130
    assert capsys.readouterr().err == "eventradar train-verifier: interrupted (Ctrl-C)\n"


def test_the_readme_states_the_rule():
    readme = (Path(__file__).resolve().parents[2] / "README.md").read_text()
    assert "refuses a non-empty `--out` unless `--overwrite`" in readme


def test_a_ctrl_c_with_worker_processes_prints_one_line_and_keeps_no_final_folder(tmp_path):
    """Issue 22, point 2: evaluate --workers 2 stopped by a terminal's Ctrl-C (SIGINT to
    the whole process group, workers included) once the bar shows the workers' steps."""
    import os
    import select
    import signal
    import subprocess
    import sys
    import time

    repo = Path(__file__).resolve().parents[2]
    out = tmp_path / "eval"
    cmd = [sys.executable, "-m", "eventradar", "evaluate", "--policies", "raster,greedy",
           "--env", "EventRadar/ScanEasy-Fast-v0", "--episodes", "2", "--max-steps", "1000",
           "--workers", "2", "--no-normalise", "--out", str(out)]  # fmt: skip
    env = dict(os.environ, PYTHONPATH=str(repo), OMP_NUM_THREADS="1")
    proc = subprocess.Popen(cmd, stderr=subprocess.PIPE, stdout=subprocess.PIPE, env=env,
                            cwd=tmp_path, start_new_session=True)  # fmt: skip
    seen, deadline = b"", time.monotonic() + 180  # a cold numba cache compiles for a while
    try:
        while time.monotonic() < deadline and not re.search(rb"\| [1-9]\d*/\d+ steps", seen):
            if select.select([proc.stderr], [], [], 1.0)[0]:
                chunk = os.read(proc.stderr.fileno(), 65536)
                if not chunk:
                    break
                seen += chunk
        os.killpg(proc.pid, signal.SIGINT)
        _, rest = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            os.killpg(proc.pid, signal.SIGKILL)
    err = (seen + rest).decode()
    assert proc.returncode == 130, err
    assert "Traceback" not in err and "KeyboardInterrupt" not in err
    lines = [ln for ln in err.replace("\r", "\n").splitlines() if ln.startswith("eventradar")]
    aside = tmp_path / "eval.interrupted"
    assert lines == [
        f"eventradar evaluate: interrupted (Ctrl-C); partial output kept in {aside} "
        "(run.yaml; none of the 4 episodes had finished)"
    ], err
    assert not out.exists() and (aside / "run.yaml").is_file()
