"""The code's shape: imports run one way between the layers, no import cycles, and no module
reads another module's private (underscore) attributes.

Layers, lowest first: ``er_core`` (algorithms) <- ``er_env`` (Gymnasium glue) <- ``agents``
(policies, training, evaluation) <- ``eventradar`` (the command line). A module may import
its own layer and those below it. Every import counts, function-level ones included: a
lazy import is a way to defer a cost, not to hide a cycle.
"""

from __future__ import annotations

import ast
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
LAYERS = ("er_core", "er_env", "agents", "eventradar")


def _modules() -> dict[str, Path]:
    out = {}
    for pkg in LAYERS:
        for path in sorted((REPO / pkg).rglob("*.py")):
            rel = path.relative_to(REPO).with_suffix("")
            parts = rel.parts[:-1] if rel.name == "__init__" else rel.parts
            out[".".join(parts)] = path
    return out


MODULES = _modules()


def _imports(name: str, path: Path) -> list[tuple[int, str]]:
    """(line, module) of every import of a project module in ``path``, resolved to the
    most specific module that exists (``from a.b import c`` is ``a.b.c`` if that is a
    module, else ``a.b``)."""
    tree = ast.parse(path.read_text(), str(path))
    is_pkg = path.name == "__init__.py"
    out = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Import):
            targets = [a.name for a in node.names]
        elif isinstance(node, ast.ImportFrom):
            base = node.module or ""
            if node.level:
                anchor = name.split(".")[: len(name.split(".")) - node.level + is_pkg]
                base = ".".join([*anchor, base] if base else anchor)
            targets = [f"{base}.{a.name}" if f"{base}.{a.name}" in MODULES else base
                       for a in node.names]  # fmt: skip
        else:
            continue
        for target in targets:
            while target and target not in MODULES:
                target = target.rpartition(".")[0]
            if target and target != name:
                out.append((node.lineno, target))
    return out


GRAPH = {name: _imports(name, path) for name, path in MODULES.items()}


def _layer(module: str) -> int:
    return LAYERS.index(module.split(".")[0])


def test_layers_import_downwards_only():
    upward = [
        f"{MODULES[m].relative_to(REPO)}:{line}: {m} imports {t}"
        for m, edges in GRAPH.items()
        for line, t in edges
        if _layer(t) > _layer(m)
    ]
    assert not upward, "\n".join(upward)


def _cycles() -> list[list[str]]:
    """Strongly connected components of more than one module (Tarjan)."""
    index: dict[str, int] = {}
    low: dict[str, int] = {}
    stack: list[str] = []
    on: set[str] = set()
    out: list[list[str]] = []

    def visit(v: str) -> None:
        index[v] = low[v] = len(index)
        stack.append(v)
        on.add(v)
        for _, w in GRAPH[v]:
            if w not in index:
                visit(w)
                low[v] = min(low[v], low[w])
            elif w in on:
                low[v] = min(low[v], index[w])
        if low[v] == index[v]:
            comp = []
            while True:
                w = stack.pop()
                on.discard(w)
                comp.append(w)
                if w == v:
                    break
            if len(comp) > 1:
                out.append(sorted(comp))

    for v in GRAPH:
        if v not in index:
            visit(v)
    return out


def test_no_import_cycles():
    cycles = _cycles()
    assert not cycles, "\n".join(" <-> ".join(c) for c in cycles)


def _private_reads(path: Path, root: Path = REPO) -> list[str]:
    """``obj._name`` where ``obj`` is not ``self``/``cls``/``super()`` and ``_name`` is not
    bound in this module (a module may use its own classes' private parts), and
    ``from m import _name`` of another module."""
    tree = ast.parse(path.read_text(), str(path))
    own: set[str] = set()
    for node in ast.walk(tree):
        if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef | ast.ClassDef):
            own.add(node.name)
        elif isinstance(node, ast.Attribute) and isinstance(node.ctx, ast.Store):
            own.add(node.attr)
        elif isinstance(node, ast.Name) and isinstance(node.ctx, ast.Store):
            own.add(node.id)
    found = []
    for node in ast.walk(tree):
        if isinstance(node, ast.Attribute) and node.attr.startswith("_"):
            if node.attr.startswith("__") or node.attr in own:
                continue
            v = node.value
            if isinstance(v, ast.Name) and v.id in ("self", "cls"):
                continue
            if isinstance(v, ast.Call) and getattr(v.func, "id", "") == "super":
                continue
            found.append(f"{path.relative_to(root)}:{node.lineno}: {ast.unparse(node)}")
        elif isinstance(node, ast.ImportFrom):
            for a in node.names:
                if a.name.startswith("_") and not a.name.startswith("__"):
                    found.append(f"{path.relative_to(root)}:{node.lineno}: imports {a.name}")
    return found


@pytest.mark.parametrize("layer", LAYERS)
def test_no_module_reads_another_modules_private_names(layer):
    found = [f for name, path in MODULES.items() if name.startswith(layer)
             for f in _private_reads(path)]  # fmt: skip
    assert not found, "\n".join(found)


def test_the_checks_see_what_they_look_for(tmp_path):
    """The private-name check and the graph on hand-built sources and known edges."""
    src = tmp_path / "m.py"
    src.write_text(
        "import x\nfrom y import _z\nx.obj._hidden\nself._fine\nsuper()._build()\n"
        "class A:\n    _mine = 1\nA()._mine\n"
    )
    found = [f.split(": ", 1)[1] for f in _private_reads(src, tmp_path)]
    assert found == ["imports _z", "x.obj._hidden"] or found == ["x.obj._hidden", "imports _z"]
    assert GRAPH["er_core.pipeline"] and {t for _, t in GRAPH["er_core.pipeline"]} >= {
        "er_core.tracker",
        "er_core.evidence",
    }
    assert {t for _, t in GRAPH["eventradar.__main__"]} == {"eventradar.cli"}


MAX_FUNCTION_LINES = 80


def test_no_function_is_longer_than_80_lines():
    """Long functions hide their stages: split them into named steps instead."""
    long = []
    for path in MODULES.values():
        for node in ast.walk(ast.parse(path.read_text(), str(path))):
            if isinstance(node, ast.FunctionDef | ast.AsyncFunctionDef):
                n = node.end_lineno - node.lineno + 1
                if n > MAX_FUNCTION_LINES:
                    long.append(f"{path.relative_to(REPO)}:{node.lineno}: {node.name} ({n})")
    assert not long, "\n".join(long)
