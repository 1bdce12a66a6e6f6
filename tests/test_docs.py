"""README.md and docs/ name only paths that exist (after a move, the docs move too)."""

from __future__ import annotations

import re
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
TOPS = ("er_core", "er_env", "agents", "eventradar", "bench", "docs", "tests", "configs")
PATH = re.compile(r"(?<![\w./-])((?:[\w.-]+/)+[\w.-]+)")
DOCS = [REPO / "README.md", *sorted((REPO / "docs").glob("*.md"))]


def named_paths(text: str) -> list[tuple[int, str]]:
    """(line, path) of every repository path a Markdown text names (placeholders such as
    ``<name>`` or ``ALGO`` left out)."""
    out = []
    for ln, line in enumerate(text.splitlines(), 1):
        for m in PATH.findall(line):
            p = m.rstrip(".,:;)")
            if p.split("/")[0] in TOPS and not re.search(r"[<>*{}]|/[A-Z]+\.", p):
                out.append((ln, p))
    return out


@pytest.mark.parametrize("doc", DOCS, ids=lambda p: p.name)
def test_docs_name_existing_paths(doc):
    missing = [f"{doc.name}:{ln}: {p}" for ln, p in named_paths(doc.read_text())
               if not (REPO / p).exists()]  # fmt: skip
    assert not missing, "\n".join(missing)


def test_the_path_finder_sees_paths_and_skips_placeholders():
    text = "see `er_core/sage/memory.py`, er_env/configs/<name>.yaml and agents/configs/ALGO.yaml"
    # a placeholder ends the path before it: its directory is still checked
    assert named_paths(text) == [(1, "er_core/sage/memory.py"), (1, "er_env/configs")]
