"""Run records: what reproduces a command's outputs, written the same way by every command.

A record holds the command line as typed (program and sub-command included), the resolved
config, the seeds, the package versions and the machine, then whatever the command adds
(wall time, results). ``write_run_record`` puts it in ``run.yaml`` beside the outputs;
``run_record`` returns the mapping for commands that store it elsewhere (the verifier's
weights sidecar). Versions are read from the installed distributions' metadata, so this
module imports nothing beyond the standard library and pyyaml (``er_core`` stays free of
gymnasium and stable-baselines3).
"""

from __future__ import annotations

import platform
from collections.abc import Mapping, Sequence
from importlib import metadata
from pathlib import Path
from typing import Any

import yaml

import er_core

VERSIONED = ("numpy", "scipy", "torch", "gymnasium", "stable-baselines3", "numba")
"""Distributions whose versions a record lists (those installed)."""


def versions() -> dict[str, str]:
    """Versions of EventRadar, Python and the installed distributions of :data:`VERSIONED`."""
    out = {"eventradar": er_core.__version__, "python": platform.python_version()}
    for name in VERSIONED:
        try:
            out[name.replace("-", "_")] = metadata.version(name)
        except metadata.PackageNotFoundError:
            continue
    return out


def cpu_model() -> str:
    """The CPU's model name (``/proc/cpuinfo`` where there is one)."""
    try:
        for line in Path("/proc/cpuinfo").read_text().splitlines():
            if line.startswith("model name"):
                return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown"


def run_record(
    command: Sequence[str],
    *,
    config: Mapping[str, Any] | None = None,
    seeds: Any = None,
    **extra: Any,
) -> dict[str, Any]:
    """The record of one run.

    Args:
        command: the full command line, e.g. ``["eventradar", "detect", "rec/"]``.
        config: the resolved config (plain mappings; see :func:`er_core.config.to_mapping`).
        seeds: the seeds the run used (an int, a list or a mapping).
        **extra: further entries (results, wall time, paths).
    """
    record: dict[str, Any] = {
        "command": [str(c) for c in command],
        "versions": versions(),
        "cpu": cpu_model(),
        "platform": platform.platform(),
    }
    if config is not None:
        record["config"] = dict(config)
    if seeds is not None:
        record["seeds"] = seeds
    record.update(extra)
    return record


def write_run_record(out: str | Path, command: Sequence[str], **kwargs: Any) -> Path:
    """Write :func:`run_record` as ``out/run.yaml`` (``out`` is created); returns the path."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "run.yaml"
    path.write_text(yaml.safe_dump(run_record(command, **kwargs), sort_keys=False))
    return path
