"""The examples of README.md and docs/*.md work: every Python block runs (a block that
needs a device or a recording it cannot have here is compiled and skipped, naming it; one
that reads the README's simulated ``rec/`` gets it from a fixture), and every documented
``eventradar ...`` command line parses with its command's own parser (the job never runs).
"""

from __future__ import annotations

import argparse
import re
import shlex
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]
BLOCK = re.compile(r"^```(\w*)[^\n]*\n(.*?)^```", re.M | re.S)

NEEDS = {
    ("drive.md", 0): "a gimbal on /dev/ttyACM0",
    ("env.md", 0): "the recordings rec/ and wide.raw of its text",
    ("gimbal.md", 0): "a gimbal on /dev/ttyACM0",
}
"""(doc, Python block index) -> what it needs that a test machine lacks."""
READS_REC = {("README.md", 0)}
"""Python blocks that read the recording ``rec/`` the README simulates."""


def code_blocks(text: str, lang: str | None = None) -> list[str]:
    """The fenced blocks of a Markdown text (of one language, when given), in order."""
    return [body for tag, body in BLOCK.findall(text) if lang is None or tag == lang]


def python_blocks() -> list[tuple[str, int, str]]:
    return [(doc.name, i, body) for doc in DOCS
            for i, body in enumerate(code_blocks(doc.read_text(), "python"))]  # fmt: skip


def cli_examples(text: str) -> list[str]:
    """The ``eventradar ...`` lines of a text's code blocks: continuations joined, comments
    and a trailing ``&`` dropped, ``[--opt a|b]`` taken as ``--opt a``."""
    out = []
    for body in code_blocks(text):
        joined = re.sub(r"\\\n\s*", " ", body)
        for line in joined.splitlines():
            line = line.split("  #")[0].split(" # ")[0].strip().removesuffix("&").strip()
            if not line.startswith("eventradar "):
                continue
            line = re.sub(r"\[([^\]]*)\]", r"\1", line)
            out.append(" ".join(re.sub(r"(\S+?)\|\S+", r"\1", line).split()))
    return out


class Parsed(BaseException):
    """Raised by the patched ``parse_args`` once the options parsed: the job never runs."""


@pytest.fixture
def parse_only(monkeypatch):
    original = argparse.ArgumentParser.parse_args

    def parse_args(self, args=None, namespace=None):
        original(self, args, namespace)
        raise Parsed

    monkeypatch.setattr(argparse.ArgumentParser, "parse_args", parse_args)


@pytest.fixture
def simulated_rec(tmp_path, monkeypatch):
    from er_core.sim.config import load_scenario
    from er_core.sim.record import simulate

    monkeypatch.chdir(tmp_path)
    simulate(load_scenario("default"), "rec", 300_000, 0, log=lambda *a: None)


@pytest.mark.parametrize(("doc", "index", "code"), python_blocks(), ids=lambda v: str(v)[:12])
def test_python_blocks_run(doc, index, code, request, tmp_path, monkeypatch):
    compiled = compile(code, f"{doc}:python block {index}", "exec")
    if (doc, index) in NEEDS:
        pytest.skip(f"{doc} block {index} needs {NEEDS[doc, index]} (compiled only)")
    if (doc, index) in READS_REC:
        request.getfixturevalue("simulated_rec")
    else:
        monkeypatch.chdir(tmp_path)
    exec(compiled, {"__name__": "__docs__"})


def test_the_marked_blocks_exist():
    have = {(doc, i) for doc, i, _ in python_blocks()}
    assert set(NEEDS) | READS_REC <= have


def all_cli_examples() -> list[tuple[str, str]]:
    return [(doc.name, line) for doc in DOCS for line in cli_examples(doc.read_text())]


@pytest.mark.parametrize(("doc", "line"), all_cli_examples(), ids=lambda v: str(v)[:40])
def test_documented_command_lines_parse(doc, line, parse_only, tmp_path, monkeypatch, capsys):
    from eventradar.cli import main

    monkeypatch.chdir(tmp_path)
    argv = shlex.split(line)[1:]
    with pytest.raises(Parsed):
        rc = main(argv)
        pytest.fail(f"{doc}: {line!r} did not reach its parser (exit {rc}): "
                    f"{capsys.readouterr().err}")  # fmt: skip


def test_the_example_finder_joins_lines_and_takes_the_first_alternative():
    text = (
        "```\neventradar detect rec/ --out o [--scorer chg|comb]   # note\n"
        "eventradar drive --port p \\\n    --policy raster &\nmake demo\n```\n"
    )
    assert cli_examples(text) == [
        "eventradar detect rec/ --out o --scorer chg",
        "eventradar drive --port p --policy raster",
    ]
    assert len(all_cli_examples()) >= 20
