"""Env benchmark: steps/s of every registered id with a random policy, on one core, and the
split of a step's time (simulation / SAGE / CHG-LISTA / tracking + task + observation).

Each repeat resets with a fresh seed, warms up (numba kernels compile on first use) and
times ``--steps`` random steps (``--policy raster``: a boustrophedon over the grid tiles,
3 windows each, for context); the table shows medians over repeats of the per-step
medians (the machine is shared). Stages are timed by wrapping the env's parts, so the
env's own code is what runs.

    OMP_NUM_THREADS=1 .venv/bin/python bench/bench_env.py [--steps N] [--repeats R] [--ids ...]
"""

from __future__ import annotations

import argparse
import os
import platform
import sys
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
# the checkout's packages first (a stale editable install can shadow er_env)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np
import torch

import er_env

STAGES = ("sim", "sage", "chg", "obs")


def _timed(obj, name: str, acc: dict, key: str) -> None:
    fn = getattr(obj, name)

    def wrapper(*args, **kwargs):
        t = time.perf_counter()
        try:
            return fn(*args, **kwargs)
        finally:
            acc[key] += time.perf_counter() - t

    setattr(obj, name, wrapper)


def _policy(env, name: str, dwell: int = 3):
    """Random actions, or (for context) a raster over the discrete_grid tiles."""
    if name == "random":
        return lambda k: env.action_space.sample()
    rows, cols = env.unwrapped.action.shape
    order = [
        r * cols + (c if r % 2 == 0 else cols - 1 - c) for r in range(rows) for c in range(cols)
    ]
    return lambda k: order[(k // dwell) % len(order)]


def run(env_id: str, steps: int, warmup: int, seed: int, policy: str) -> dict[str, float]:
    env = gym.make(env_id, disable_env_checker=True)
    u = env.unwrapped
    acc = dict.fromkeys(STAGES, 0.0)
    _timed(u.backend, "read", acc, "sim")
    _timed(u.detector.memory, "process", acc, "sage")
    _timed(u.detector.verifier, "verify_events", acc, "chg")
    _timed(u.observation, "observe", acc, "obs")
    env.action_space.seed(seed)
    env.reset(seed=seed)
    act = _policy(env, policy)
    for k in range(warmup):
        env.step(act(k))
    per = {k: [] for k in (*STAGES, "total", "events")}
    for k in range(warmup, warmup + steps):
        a = act(k)
        for k in STAGES:
            acc[k] = 0.0
        t = time.perf_counter()
        _, _, term, trunc, _ = env.step(a)
        per["total"].append(time.perf_counter() - t)
        for k in STAGES:
            per[k].append(acc[k])
        frame = u.last_frame
        per["events"].append(frame.events.size)
        if term or trunc:
            env.reset()
    env.close()
    out = {k: float(np.median(v)) for k, v in per.items()}
    out["mean_total"] = float(np.mean(per["total"]))
    return out


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--steps", type=int, default=100)
    ap.add_argument("--warmup", type=int, default=10)
    ap.add_argument("--repeats", type=int, default=3)
    ap.add_argument("--ids", nargs="*", default=list(er_env.ENV_IDS))
    ap.add_argument("--policy", choices=("random", "raster"), default="random")
    args = ap.parse_args()
    torch.set_num_threads(1)
    print(
        f"# {platform.processor() or platform.machine()}, torch threads 1, "
        f"{args.steps} {args.policy} steps x {args.repeats} repeats, medians"
    )
    print(
        "| id | steps/s (median step) | steps/s (mean step) | events/step | sim ms | SAGE ms "
        "| CHG-LISTA ms | obs ms | other ms |"
    )
    print("|---|---|---|---|---|---|---|---|---|")
    for env_id in args.ids:
        reps = [
            run(env_id, args.steps, args.warmup, seed, args.policy) for seed in range(args.repeats)
        ]
        m = {k: float(np.median([r[k] for r in reps])) for k in reps[0]}
        other = m["total"] - sum(m[k] for k in STAGES)
        print(
            f"| {env_id} | {1 / m['total']:.0f} | {1 / m['mean_total']:.0f} | {m['events']:.0f} "
            f"| {1e3 * m['sim']:.2f} | {1e3 * m['sage']:.2f} | {1e3 * m['chg']:.2f} "
            f"| {1e3 * m['obs']:.2f} | {1e3 * max(other, 0):.2f} |",
            flush=True,
        )


if __name__ == "__main__":
    main()
