"""``eventradar benchmark``: the RL benchmark protocol, run end to end into one leaderboard.

```
eventradar benchmark [--tasks ScanEasy,Scan,ScanHard] [--algos ppo] [--train-seeds 0-9]
    [--steps N] [--episodes 10] [--workers 2] [--out bench_out]
```

The protocol (``docs/benchmark.md``): for every task id (``EventRadar/<task>-v0``) and
algorithm, one ``eventradar train`` run per training seed with the hyper-parameters of
``configs/agents/<algo>.yaml`` (budget: its ``n_timesteps`` unless ``--steps``), into
``OUT/runs/<task>/<algo>_s<seed>``; runs whose ``model.zip`` exists are kept (the benchmark
resumes). Then one ``eventradar evaluate`` per task with every baseline (random, raster,
sector_raster, greedy, oracle) and every run's final model on the first ``--episodes``
held-out seeds (``er_env.TEST_SEEDS``), into ``OUT/eval/<task>``. The leaderboard
(``OUT/leaderboard.md`` / ``.csv``) has one row per task and policy: normalised-score IQM
with its 95 % CI (random = 0, oracle = 1), P(> raster), and over all sectors the detection
probability, the Kaplan-Meier median latency with its CI, p90, breaches and false tracks
per minute; the per-sector tables are in each task's ``sectors.md``.
"""

from __future__ import annotations

import argparse
import csv
import sys
import time
from collections.abc import Sequence
from pathlib import Path

BASELINE_POLICIES = ("random", "raster", "sector_raster", "greedy", "oracle")
TASKS = ("ScanEasy", "Scan", "ScanHard")
COLUMNS = (
    "task", "policy", "seeds", "iqm", "iqm_lo", "iqm_hi", "p_improve_vs_raster", "p_detect",
    "lat_median_s", "lat_median_lo", "lat_median_hi", "lat_p90_s", "breaches", "false_per_min",
)  # fmt: skip


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="eventradar benchmark", description=__doc__.splitlines()[0])
    p.add_argument("--tasks", default=",".join(TASKS), help="task names (EventRadar/<T>-v0)")
    p.add_argument("--algos", default="ppo", help="comma-separated SB3 algorithms to train")
    p.add_argument("--train-seeds", default="0-9", help="training seeds, e.g. 0-9 or 0,3")
    p.add_argument("--steps", type=int, help="training budget per run (default: the YAML's)")
    p.add_argument("--n-envs", type=int, default=2, help="training envs per run")
    p.add_argument("--episodes", type=int, default=10, help="held-out evaluation seeds")
    p.add_argument("--workers", type=int, default=2, help="parallel evaluation episodes")
    p.add_argument("--max-steps", type=int, help="cap every episode [steps] (quick checks only)")
    p.add_argument("--reps", type=int, default=2000, help="bootstrap replications")
    p.add_argument("--out", default="bench_out", help="output directory")
    return p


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


def main(argv: Sequence[str] | None = None) -> int:
    import gymnasium as gym

    import er_env  # noqa: F401
    from agents import evaluate, train
    from agents.evaluate import write_csv
    from agents.seeding import parse_seeds

    argv = list(sys.argv[1:] if argv is None else argv)
    args = build_parser().parse_args(argv)
    t0 = time.perf_counter()
    tasks = [t.strip() for t in args.tasks.split(",") if t.strip()]
    algos = [a.strip() for a in args.algos.split(",") if a.strip()]
    try:
        seeds = parse_seeds(args.train_seeds)
        for t in tasks:
            gym.spec(f"EventRadar/{t}-v0")
    except (ValueError, gym.error.Error) as exc:
        print(f"eventradar benchmark: {exc}", file=sys.stderr)
        return 2
    out = Path(args.out)
    for task in tasks:
        env_id = f"EventRadar/{task}-v0"
        runs = []
        for algo in algos:
            for seed in seeds:
                run = out / "runs" / task / f"{algo}_s{seed}"
                runs.append(f"{algo}:{run / 'model.zip'}")
                if (run / "model.zip").is_file():
                    print(f"[benchmark] keep {run}", flush=True)
                    continue
                targv = ["--algo", algo, "--env", env_id, "--seed", str(seed), "--out", str(run),
                         "--n-envs", str(args.n_envs), "--no-progress", "--overwrite"]  # fmt: skip
                if args.steps is not None:
                    targv += ["--steps", str(args.steps)]
                if args.max_steps is not None:
                    targv += ["--max-episode-steps", str(args.max_steps),
                              "--eval-episodes", "1"]  # fmt: skip
                print(f"[benchmark] eventradar train {' '.join(targv)}", flush=True)
                if train.main(targv) != 0:
                    return 2
        eargv = ["--policies", ",".join([*BASELINE_POLICIES, *runs]), "--env", env_id,
                 "--episodes", str(args.episodes), "--workers", str(args.workers),
                 "--reps", str(args.reps), "--out", str(out / "eval" / task)]  # fmt: skip
        if args.max_steps is not None:
            eargv += ["--max-steps", str(args.max_steps)]
        print(f"[benchmark] eventradar evaluate {' '.join(eargv)}", flush=True)
        if evaluate.main(eargv) != 0:
            return 2
    rows = leaderboard(out, tasks)
    write_csv(out / "leaderboard.csv", rows, COLUMNS)
    table = markdown(rows)
    (out / "leaderboard.md").write_text(f"# EventRadar benchmark leaderboard\n\n{table}\n")
    print(f"\n{table}\n\nbenchmark done in {time.perf_counter() - t0:.0f} s; outputs in {out}/")
    return 0


if __name__ == "__main__":
    sys.exit(main())
