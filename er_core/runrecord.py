"""Run records: what reproduces a command's outputs, written the same way by every command.

A record holds the command line as typed (program and sub-command included), the resolved
config, the seeds, the package versions and the machine, when the run started and when the
record was written (UTC, ISO 8601), then whatever the command adds (wall time, results).
A job that writes its record when it starts and again when it ends keeps the first
``started_utc`` (:func:`write_run_record` reads it back from the same command's record).
``write_run_record`` puts it in ``run.yaml`` beside the outputs;
``run_record`` returns the mapping for commands that store it elsewhere (the verifier's
weights sidecar). Versions are read from the installed distributions' metadata, so this
module imports nothing beyond the standard library and pyyaml (``er_core`` stays free of
gymnasium and stable-baselines3).
"""

from __future__ import annotations

import platform
from collections.abc import Mapping, Sequence
from datetime import UTC, datetime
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


def utc_now() -> str:
    """The current time, UTC, ISO 8601 to the second (``2026-12-21T17:48:39+00:00``)."""
    return datetime.now(UTC).isoformat(timespec="seconds")


def run_record(
    command: Sequence[str],
    *,
    config: Mapping[str, Any] | None = None,
    seeds: Any = None,
    started_utc: str | None = None,
    **extra: Any,
) -> dict[str, Any]:
    """The record of one run.

    Args:
        command: the full command line, e.g. ``["eventradar", "detect", "rec/"]``.
        config: the resolved config (plain mappings; see :func:`er_core.config.to_mapping`).
        seeds: the seeds the run used (an int, a list or a mapping).
        started_utc: when the run started (:func:`utc_now`); None: now.
        **extra: further entries (results, wall time, paths).
    """
    now = utc_now()
    record: dict[str, Any] = {
        "command": [str(c) for c in command],
        "started_utc": started_utc or now,
        "written_utc": now,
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
    """Write :func:`run_record` as ``out/run.yaml`` (``out`` is created); returns the path.
    A record already there from the same command gives its ``started_utc`` (the job's
    second write, when it completes the record)."""
    out = Path(out)
    out.mkdir(parents=True, exist_ok=True)
    path = out / "run.yaml"
    if "started_utc" not in kwargs and path.is_file():
        old = yaml.safe_load(path.read_text()) or {}
        if old.get("command") == [str(c) for c in command]:
            kwargs["started_utc"] = old.get("started_utc")
    path.write_text(yaml.safe_dump(run_record(command, **kwargs), sort_keys=False))
    return path
