"""The RL benchmark protocol, run end to end into one leaderboard (``eventradar benchmark``):
:func:`benchmark` of a :class:`BenchmarkConfig`.

The protocol (``docs/benchmark.md``): for every task id (``EventRadar/<task>-v0``) and
algorithm, one training (:func:`agents.train.train`) per training seed with the
hyper-parameters of ``agents/configs/<algo>.yaml`` (budget: its ``n_timesteps`` unless
``steps``), into ``OUT/runs/<task>/<algo>_s<seed>``; runs whose ``model.zip`` exists are
kept (the benchmark resumes). Then one evaluation (:func:`agents.evaluate.evaluate`) per
task with every baseline (random, raster, sector_raster, greedy, oracle) and every run's
final model on the first ``episodes`` held-out seeds (``er_env.TEST_SEEDS``), into
``OUT/eval/<task>``. The leaderboard
(``OUT/leaderboard.md`` / ``.csv``) has one row per task and policy: normalised-score IQM
with its 95 % CI (random = 0, oracle = 1), P(> raster), and over all sectors the detection
probability, the Kaplan-Meier median latency with its CI, p90, breaches and false tracks
per minute; the per-sector tables are in each task's ``sectors.md``.
"""

from __future__ import annotations

import csv
import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from agents.train import Algo, check_algo

BASELINE_POLICIES = ("random", "raster", "sector_raster", "greedy", "oracle")
TASKS = ("ScanEasy", "Scan", "ScanHard")
COLUMNS = (
    "task", "policy", "seeds", "iqm", "iqm_lo", "iqm_hi", "p_improve_vs_raster", "p_detect",
    "lat_median_s", "lat_median_lo", "lat_median_hi", "lat_p90_s", "breaches", "false_per_min",
)  # fmt: skip


@dataclass(frozen=True)
class BenchmarkConfig:
    """The benchmark's options.

    Args:
        tasks: task names (the ids ``EventRadar/<task>-v0``).
        algos: SB3 algorithms to train.
        train_seeds: training seeds (one run per algorithm and seed).
        steps: training budget per run [env steps]; None: the recipe's ``n_timesteps``.
        n_envs: training envs per run.
        episodes: held-out evaluation seeds.
        workers: parallel evaluation episodes.
        max_steps: cap on every episode [windows] (quick checks only); None: the id's.
        reps: bootstrap replications.
        out: output directory.
        resume: the command line keeps a non-empty ``out`` and its finished runs
            (``--resume``) instead of applying the output rule.

    Raises:
        TypeError: a sequence given as one string.
        ValueError: an unknown algorithm, or no training seed.
    """

    tasks: tuple[str, ...] = TASKS
    algos: tuple[Algo, ...] = ("ppo",)
    train_seeds: tuple[int, ...] = tuple(range(10))
    steps: int | None = None
    n_envs: int = 2
    episodes: int = 10
    workers: int = 2
    max_steps: int | None = None
    reps: int = 2000
    out: Path = Path("bench_out")
    resume: bool = False

    def __post_init__(self) -> None:
        for name in ("tasks", "algos", "train_seeds"):
            value = getattr(self, name)
            if isinstance(value, str):
                raise TypeError(f"{name}={value!r} must be a sequence, not one string")
            object.__setattr__(self, name, tuple(value))
        for algo in self.algos:
            check_algo(algo)
        if not self.train_seeds:
            raise ValueError("train_seeds=() names no seed")
        object.__setattr__(self, "out", Path(self.out))

    def training(self, task: str, algo: Algo, seed: int) -> Any:
        """The :class:`agents.train.TrainConfig` of one run (its directory resumes)."""
        from agents.train import TrainConfig

        quick: dict[str, Any] = {}
        if self.max_steps is not None:  # a quick check: short episodes, one evaluation episode
            quick = {"max_episode_steps": self.max_steps, "eval_episodes": 1}
        return TrainConfig(
            algo, self.run_dir(task, algo, seed), env_id=f"EventRadar/{task}-v0",
            steps=self.steps, seed=seed, n_envs=self.n_envs, progress=True, overwrite=True,
            **quick,
        )  # fmt: skip

    def run_dir(self, task: str, algo: str, seed: int) -> Path:
        """``out/runs/<task>/<algo>_s<seed>``."""
        return self.out / "runs" / task / f"{algo}_s{seed}"

    def evaluation(self, task: str, models: Sequence[str]) -> Any:
        """The :class:`agents.evaluate.EvaluateConfig` of one task: the baselines and
        ``models`` (policy specs)."""
        from agents.evaluate import EvaluateConfig

        return EvaluateConfig(
            (*BASELINE_POLICIES, *models), env_id=f"EventRadar/{task}-v0",
            episodes=self.episodes, max_steps=self.max_steps, reps=self.reps,
            workers=self.workers, out=self.out / "eval" / task,
        )  # fmt: skip


def _read(path: Path) -> list[dict[str, str]]:
    with path.open() as f:
        return list(csv.DictReader(f))


def leaderboard(out: Path, tasks: Sequence[str]) -> list[dict[str, str]]:
    """Rows of the leaderboard from each task's ``scores.csv`` and ``sectors.csv``."""
    rows = []
    for task in tasks:
        ev = out / "eval" / task
        scores = {r["policy"]: r for r in _read(ev / "scores.csv")}
        sectors = {r["policy"]: r for r in _read(ev / "sectors.csv") if r["sector"] == "all"}
        for policy, s in scores.items():
            a = sectors.get(policy, {})
            rows.append(
                {"task": task, "policy": policy,
                 **{k: s.get(k, "") for k in ("seeds", "iqm", "iqm_lo", "iqm_hi",
                                              "p_improve_vs_raster")},
                 **{k: a.get(k, "") for k in ("p_detect", "lat_median_s", "lat_median_lo",
                                              "lat_median_hi", "lat_p90_s", "breaches",
                                              "false_per_min")}}
            )  # fmt: skip
    return rows


def _fmt(v: str) -> str:
    try:
        x = float(v)
    except ValueError:
        return v or "-"
    if x != x:
        return "-"
    return f"{x:.3g}" if abs(x) < 1000 else f"{x:.0f}"


def markdown(rows: list[dict[str, str]]) -> str:
    head = ("task", "policy", "seeds", "IQM [95 % CI]", "P(> raster)", "p_detect",
            "median latency s [95 % CI]", "p90 s", "breaches", "false/min")  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for r in rows:
        cells = (
            r["task"], r["policy"], r["seeds"],
            f"{_fmt(r['iqm'])} [{_fmt(r['iqm_lo'])}, {_fmt(r['iqm_hi'])}]",
            _fmt(r["p_improve_vs_raster"]), _fmt(r["p_detect"]),
            f"{_fmt(r['lat_median_s'])} [{_fmt(r['lat_median_lo'])}, {_fmt(r['lat_median_hi'])}]",
            _fmt(r["lat_p90_s"]), _fmt(r["breaches"]), _fmt(r["false_per_min"]),
        )  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


class JobClock:
    """The benchmark's jobs (trainings and evaluations) counted, with the time left
    estimated from the mean of the finished ones (rough: a training and an evaluation
    differ; each job shows its own bar with its own estimate)."""

    def __init__(self, total: int) -> None:
        self.total, self.done, self.t0 = total, 0, time.perf_counter()

    def start(self, what: str) -> None:
        """Say which job starts, how far the benchmark is and what is left."""
        elapsed = time.perf_counter() - self.t0
        left = ""
        if self.done:
            left = f", about {_hms(elapsed / self.done * (self.total - self.done))} left"
        print(f"[benchmark {self.done + 1}/{self.total}] {what} ({_hms(elapsed)} elapsed{left})",
              flush=True)  # fmt: skip

    def finish(self) -> None:
        self.done += 1


def _hms(seconds: float) -> str:
    s = round(seconds)
    return f"{s // 3600}:{s % 3600 // 60:02d}:{s % 60:02d}"


def _train_all(cfg: BenchmarkConfig, task: str, command: Sequence[str], clock: JobClock) -> list:
    """Every run of a task (kept where its model exists); their policy specs."""
    from agents.train import summary, train

    specs = []
    for algo in cfg.algos:
        for seed in cfg.train_seeds:
            tc = cfg.training(task, algo, seed)
            specs.append(f"{algo}:{tc.out / 'model.zip'}")
            if (tc.out / "model.zip").is_file():
                print(f"[benchmark] keep {tc.out}", flush=True)
                clock.total -= 1
                continue
            clock.start(f"train {algo} seed {seed} on {tc.env_id}: {tc.out}")
            print(summary(train(tc, command)))
            clock.finish()
    return specs


def _config(cfg: BenchmarkConfig) -> dict[str, Any]:
    """The resolved config of the benchmark's run.yaml."""
    return {
        "env_ids": [f"EventRadar/{t}-v0" for t in cfg.tasks],
        "algos": list(cfg.algos),
        "baselines": list(BASELINE_POLICIES),
        "steps": cfg.steps,
        "episodes": cfg.episodes,
        "max_steps": cfg.max_steps,
    }


def benchmark(cfg: BenchmarkConfig, command: Sequence[str] = ()) -> list[dict[str, str]]:
    """Run the protocol (see the module docstring); returns the leaderboard's rows.

    Args:
        cfg: the benchmark.
        command: the command line that ran it, recorded in every run's and evaluation's
            run.yaml (their own configs are under ``args``) and in ``out/run.yaml``;
            empty: this process's.

    Raises:
        ValueError, FileNotFoundError, FileExistsError, gymnasium.error.Error: as
            :func:`agents.train.train` and :func:`agents.evaluate.evaluate` (an unknown
            task before anything runs).
    """
    import gymnasium as gym

    import er_env  # noqa: F401
    from agents.evaluate import evaluate, write_csv
    from agents.records import write_record
    from agents.seeding import held_out_seeds

    t0 = time.perf_counter()
    for t in cfg.tasks:
        gym.spec(f"EventRadar/{t}-v0")
    seeds = {"train": list(cfg.train_seeds), "test": held_out_seeds(cfg.episodes)}
    write_record(cfg.out, command, cfg, config=_config(cfg), seeds=seeds)
    clock = JobClock(len(cfg.tasks) * (len(cfg.algos) * len(cfg.train_seeds) + 1))
    for task in cfg.tasks:
        models = _train_all(cfg, task, command, clock)
        ec = cfg.evaluation(task, models)
        clock.start(f"evaluate {len(ec.policies)} policies on {ec.env_id}: {ec.out}")
        evaluate(ec, command)
        clock.finish()
    out = cfg.out
    rows = leaderboard(out, cfg.tasks)
    write_csv(out / "leaderboard.csv", rows, COLUMNS)
    table = markdown(rows)
    (out / "leaderboard.md").write_text(f"# EventRadar benchmark leaderboard\n\n{table}\n")
    wall = time.perf_counter() - t0
    write_record(out, command, cfg, config=_config(cfg), seeds=seeds, wall_time_s=round(wall, 1))
    print(f"\n{table}\n\nbenchmark done in {wall:.0f} s; outputs in {out}/")
    return rows
