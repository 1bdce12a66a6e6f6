"""Run records of the agents' jobs: :mod:`er_core.runrecord` plus the job's own config.

``run.yaml`` beside a job's outputs holds the command, versions and machine (written by
:func:`er_core.runrecord.write_run_record`), the resolved ``config``, the ``seeds``, the
job's frozen config dataclass as given (``args``), then what the job adds (timings,
results). Jobs write it when they start and again, completed, when they finish.
"""

from __future__ import annotations

import dataclasses
import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml


def plain(value: Any) -> Any:
    """``value`` as plain YAML data: dataclasses and mappings as dicts, tuples as lists,
    paths as strings."""
    if dataclasses.is_dataclass(value) and not isinstance(value, type):
        return {f.name: plain(getattr(value, f.name)) for f in dataclasses.fields(value)}
    if isinstance(value, Mapping):
        return {k: plain(v) for k, v in value.items()}
    if isinstance(value, tuple | list):
        return [plain(v) for v in value]
    if isinstance(value, Path):
        return str(value)
    return value


def write_record(
    out: Path,
    command: Sequence[str],
    args: Any,
    *,
    config: Mapping[str, Any],
    seeds: Any,
    **extra: Any,
) -> dict[str, Any]:
    """Write ``out/run.yaml`` and return it as written.

    Args:
        out: the job's output directory (created).
        command: the command line that ran the job; empty: this process's own
            (``sys.orig_argv``), e.g. a script calling the job from Python.
        args: the job's config dataclass, stored under ``args``.
        config: the resolved config.
        seeds: the seeds the job used.
        **extra: further entries (timings, results).
    """
    from er_core.runrecord import write_run_record

    path = write_run_record(
        out,
        list(command) or list(sys.orig_argv),
        config=plain(config),
        seeds=plain(seeds),
        args=plain(args),
        **extra,
    )
    return yaml.safe_load(path.read_text())
