"""Every shipped artefact (verifier weights, policies) against the record beside it: its
sha256, how it is reproduced (``bit-for-bit`` by a documented command, checked here where
that is cheap, or ``frozen`` with the measured reason), and that command in the docs."""

from __future__ import annotations

import hashlib
import json
import shlex
import subprocess
import sys

import pytest
import yaml
from tests_paths import REPO as ROOT

ARTEFACTS = {  # shipped file -> the record beside it
    "er_core/chg/weights/chg_lista_v1.npz": "er_core/chg/weights/chg_lista_v1.json",
    "er_core/chg/weights/chg_lista_v2.npz": "er_core/chg/weights/chg_lista_v2.json",
    "er_core/chg/weights/chg_lista_v3.npz": "er_core/chg/weights/chg_lista_v3.json",
    "agents/pretrained/ppo_scan.zip": "agents/pretrained/ppo_scan.yaml",
}


def _record(path: str) -> dict:
    text = (ROOT / path).read_text()
    return json.loads(text) if path.endswith(".json") else yaml.safe_load(text)


def _docs_text() -> str:
    """README.md and docs/*.md with whitespace runs folded (commands wrap over lines)."""
    parts = [ROOT / "README.md", *sorted((ROOT / "docs").glob("*.md"))]
    return " ".join(" ".join(p.read_text().replace("\\\n", " ").split()) for p in parts)


def test_every_shipped_weights_or_policy_file_is_listed():
    shipped = {
        str(p.relative_to(ROOT))
        for pattern in ("er_core/chg/weights/*.npz", "agents/pretrained/*.zip")
        for p in ROOT.glob(pattern)
    }
    assert shipped == set(ARTEFACTS)


@pytest.mark.parametrize("artefact", sorted(ARTEFACTS))
def test_artefact_matches_its_recorded_digest_and_documented_command(artefact):
    rec = _record(ARTEFACTS[artefact])
    assert hashlib.sha256((ROOT / artefact).read_bytes()).hexdigest() == rec["sha256"]
    how = rec["reproduce"]
    assert how["status"] in ("bit-for-bit", "frozen")
    assert " ".join(how["command"].split()) in _docs_text(), how["command"]
    if how["status"] == "frozen":
        assert "measured" in how["reason"] or "not retrained" in how["reason"]


def test_v1_recipe_is_the_config_the_shipped_v1_was_trained_with():
    from er_core.chg.config import load_config, saved_mapping

    recipe = saved_mapping(load_config(ROOT / "er_core/configs/chg/v1.yaml"))
    shipped = _record(ARTEFACTS["er_core/chg/weights/chg_lista_v1.npz"])["config"]
    assert recipe.pop("reference") == "dense"  # a record without it is v1's dense read-out
    assert recipe == shipped


@pytest.mark.parametrize("version", ["v2", "v3"])
def test_v2_v3_rebuild_bit_for_bit_from_v1_with_their_recorded_commands(tmp_path, version):
    rec = _record(ARTEFACTS[f"er_core/chg/weights/chg_lista_{version}.npz"])
    assert rec["reproduce"]["status"] == "bit-for-bit"
    argv = shlex.split(rec["reproduce"]["command"])
    assert argv[:3] == ["python", "-m", "er_core.chg.train"]
    out = tmp_path / f"chg_lista_{version}.npz"
    argv[argv.index("--out") + 1] = str(out)
    res = subprocess.run([sys.executable, *argv[1:]], cwd=ROOT, capture_output=True, text=True)
    assert res.returncode == 0, res.stderr
    assert hashlib.sha256(out.read_bytes()).hexdigest() == rec["sha256"]
    assert json.loads(out.with_suffix(".json").read_text())["sha256"] == rec["sha256"]
