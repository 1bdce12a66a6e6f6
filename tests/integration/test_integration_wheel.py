"""The built wheel works on its own: configs, weights and the shipped policy are inside it.

Regression: ``pip install .`` (a wheel, not ``-e``) gave a package whose ``import er_env``
failed, because the env read ``configs/*.yaml`` from the source checkout.
"""

from __future__ import annotations

import os
import shutil
import subprocess
import sys
import zipfile
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[2]
SKIP = (".git", ".venv", "build", "*.egg-info", "__pycache__", ".*_cache", "runs", "out", "docs")

PROBE = """
import sys, gymnasium as gym
import er_core, er_env, agents, eventradar
where = sys.argv[1]
for m in (er_core, er_env, agents, eventradar):
    assert m.__file__.startswith(where), (m.__name__, m.__file__)
env = gym.make("EventRadar/Scan-v0")
obs, info = env.reset(seed=0)
obs, reward, terminated, truncated, info = env.step(env.action_space.sample())
assert obs["memory"].shape == (7, 20, 94) and not terminated
from agents.policies import PRETRAINED_PATH
assert PRETRAINED_PATH.is_file()
print("ok", sorted(info["rewards"]))
"""


@pytest.fixture(scope="module")
def installed(tmp_path_factory) -> tuple[Path, Path]:
    tmp = tmp_path_factory.mktemp("wheel")
    # a clean copy: setuptools builds in ``build/`` beside the sources, and a stale one
    # would carry deleted modules into the wheel
    src = tmp / "src"
    shutil.copytree(REPO, src, ignore=shutil.ignore_patterns(*SKIP))
    pip = [sys.executable, "-m", "pip", "--disable-pip-version-check", "-q"]
    subprocess.run(
        [*pip, "wheel", str(src), "--no-deps", "--no-build-isolation", "-w", str(tmp / "dist")],
        check=True, capture_output=True, cwd=tmp,
    )  # fmt: skip
    (wheel,) = (tmp / "dist").glob("eventradar-*.whl")
    target = tmp / "site"
    subprocess.run([*pip, "install", "--no-deps", "--target", str(target), str(wheel)],
                   check=True, capture_output=True, cwd=tmp)  # fmt: skip
    return wheel, target


def _env(target: Path) -> dict[str, str]:
    return {**os.environ, "PYTHONPATH": str(target), "OMP_NUM_THREADS": "1"}


def test_wheel_ships_configs_weights_and_the_policy(installed):
    wheel, _ = installed
    names = set(zipfile.ZipFile(wheel).namelist())
    for name in (
        "er_core/configs/pipeline/default.yaml",
        "er_core/configs/scenarios/scan_site.yaml",
        "er_core/configs/chg/v1.yaml",
        "er_core/chg/weights/chg_lista_v1.npz",
        "er_env/configs/scan.yaml",
        "agents/configs/ppo.yaml",
        "agents/pretrained/ppo_scan.zip",
        "eventradar/cli.py",
    ):
        assert name in names, name
    assert not any(n.startswith(("tests/", "bench/", "configs/")) for n in names)


def test_installed_wheel_runs_an_env_step_from_outside_the_checkout(installed, tmp_path):
    _, target = installed
    res = subprocess.run([sys.executable, "-c", PROBE, str(target)], cwd=tmp_path,
                         env=_env(target), capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    assert res.stdout.startswith("ok [")


def test_installed_wheel_command_line_help(installed, tmp_path):
    _, target = installed
    script = target / "bin" / "eventradar"
    exe = [str(script)] if script.is_file() else [sys.executable, "-m", "eventradar"]
    res = subprocess.run([*exe, "--help"], cwd=tmp_path, env=_env(target),
                         capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr[-2000:]
    for name in ("simulate", "detect", "train", "evaluate", "bench"):
        assert f"  {name} " in res.stdout
