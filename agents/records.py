"""Run records of the agents' jobs: :mod:`er_core.runrecord` plus the job's own config.

``run.yaml`` beside a job's outputs holds the command, versions and machine (written by
:func:`er_core.runrecord.write_run_record`), the resolved ``config``, the ``seeds``, the
job's frozen config dataclass as given (``args``), then what the job adds (timings,
results). Jobs write it when they start and again, completed, when they finish.
"""

from __future__ import annotations

import sys
from collections.abc import Mapping, Sequence
from pathlib import Path
from typing import Any

import yaml

from er_core.config import to_mapping
from er_core.runrecord import write_run_record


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
    path = write_run_record(
        out,
        list(command) or list(sys.orig_argv),
        config=to_mapping(config),
        seeds=to_mapping(seeds),
        args=to_mapping(args),
        **extra,
    )
    return yaml.safe_load(path.read_text())
