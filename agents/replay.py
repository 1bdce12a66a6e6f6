"""Scan policies on a recording: :func:`replay` of a :class:`ReplayConfig`
(``eventradar replay REC --policy P --mode follow|crop --out DIR``).

Each policy plays the recording through the env's replay backend (``er_env.replay``):
in ``follow`` mode the recording's own attitudes place the windows and the policy's commands
are only logged (every policy sees the same windows: the per-sector latencies are those of
the recorded scan, scored by this env's detector and task book); in ``crop`` mode the policy
points a virtual camera inside the recorded field of view. The outputs are those of
``eventradar evaluate`` without the normalised scores (they need the random and oracle
policies on synthetic scenarios): ``episodes.csv``, ``targets.csv``, ``sectors.md/.csv``,
``latency_cdf.png`` and ``run.yaml``; the definitions are in :mod:`agents.evaluate`.
Episodes are seeded (``seeds``): the seed draws the virtual gimbal's encoder noise in crop
mode and any randomness of the policy; a follow-mode replay is the same for every seed.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from agents.evaluate import Entry, run_episode, write_tables
from agents.records import write_record


@dataclass(frozen=True)
class ReplayConfig:
    """One replay evaluation.

    Args:
        recording: a recording directory or an event file (``er_env.replay``).
        policies: policy specs (:mod:`agents.policies`).
        mode: ``follow`` or ``crop``.
        env_config: the env config (a name in ``er_env/configs`` or a YAML path): the
            detector, the task's sectors, the action and observation types.
        backend: further replay backend options (``crop``, ``hfov_deg``, ``start_s``,
            ``duration_s``, ...).
        seeds: one episode per seed and policy.
        out: output directory.
    """

    recording: Path
    policies: tuple[str, ...]
    mode: str = "follow"
    env_config: str = "scan"
    backend: dict[str, Any] = field(default_factory=dict)
    seeds: tuple[int, ...] = (0,)
    reps: int = 2000
    out: Path = Path("out/replay")

    normalise = False  # what agents.evaluate.write_tables asks

    def __post_init__(self) -> None:
        if isinstance(self.policies, str) or not self.policies:
            raise ValueError(f"policies={self.policies!r}: give a sequence of policy specs")
        if self.mode not in ("follow", "crop"):
            raise ValueError(f"mode={self.mode!r} must be follow or crop")
        if not self.seeds or len(set(self.seeds)) != len(self.seeds):
            raise ValueError(f"seeds={self.seeds!r} must be distinct and at least one")
        object.__setattr__(self, "recording", Path(self.recording))
        object.__setattr__(self, "out", Path(self.out))
        object.__setattr__(self, "policies", tuple(self.policies))


def replay_env(cfg: ReplayConfig) -> Any:
    """The env that plays ``cfg.recording``."""
    from er_env import ScanEnv

    return ScanEnv(
        cfg.env_config,
        backend="replay",
        recording=str(cfg.recording),
        mode=cfg.mode,
        **cfg.backend,
    )


def _entries(cfg: ReplayConfig) -> list[Entry]:
    from agents.policies import parse_spec, policy_label

    entries = []
    for spec in cfg.policies:
        parse_spec(spec)  # an unknown spec fails before anything runs
        entries.append(Entry(spec, policy_label(spec), {}, False))
    if len({e.label for e in entries}) != len(entries):
        raise ValueError(f"policies {list(cfg.policies)} name the same policy twice")
    return entries


def replay(cfg: ReplayConfig, command: Sequence[str] = ()) -> dict[str, Any]:
    """Play every policy on the recording (one episode per seed) and write the tables.

    Returns:
        The run record, as written to ``run.yaml``.
    """
    import torch

    from agents.policies import load_policy

    t_start = time.perf_counter()
    torch.set_num_threads(1)
    entries = _entries(cfg)
    config = {
        "recording": str(cfg.recording),
        "mode": cfg.mode,
        "env_config": cfg.env_config,
        "backend": dict(cfg.backend),
        "policies": [{"spec": e.spec, "label": e.label} for e in entries],
    }
    write_record(cfg.out, command, cfg, config=config, seeds=list(cfg.seeds))
    env = replay_env(cfg)
    try:
        for e in entries:
            for k, seed in enumerate(cfg.seeds):
                policy = load_policy(e.spec, env, seed=seed)
                ep, targets = run_episode(env, policy, seed)
                e.episodes.append({"policy": e.label, "spec": e.spec, "episode": k, **ep})
                e.targets += [{"policy": e.label, "seed": seed, "episode": k, **t} for t in targets]
        sectors = [s.name for s in env.unwrapped.task.sectors]
    finally:
        env.close()
    head = f"{cfg.recording} ({cfg.mode} mode), {len(cfg.seeds)} episode(s) per policy"
    notes = ["replay: no normalised scores (they need random and oracle on synthetic seeds)"]
    tables = write_tables(cfg, entries, entries, sectors, notes, head)
    print(tables)
    return write_record(
        cfg.out, command, cfg, config=config, seeds=list(cfg.seeds),
        wall_s=round(time.perf_counter() - t_start, 1), notes=notes,
    )  # fmt: skip
