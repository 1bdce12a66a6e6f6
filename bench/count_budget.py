"""What a count tier of the synthetic backend could compress (issue 16): per env step,
the window's events by source, the SAGE memory entries they make, and the candidates.

Plays ``--steps`` random actions of an env id (after ``--warmup``) and prints, per source
of the simulator (``WindowRecord.counts``: scene structure, sky gradient, clouds, objects,
noise), the median events per step and its share; then, for the whole window as SAGE
anchors it, the events, the distinct (fine cell, 10 ms bin) pairs they fall in (what a
per-bin count representation would hold), the distinct fine cells (what a per-cell,
per-window one would hold), and the candidates proposed and verified per step. The ratio
events / entries bounds what counting can save in SAGE's per-entry passes.

    OMP_NUM_THREADS=1 python bench/count_budget.py [--id EventRadar/Scan-v0] [--steps 60]
"""

from __future__ import annotations

import os

os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse

import gymnasium as gym
import numpy as np
import torch

import er_env  # noqa: F401  (registers the ids)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--id", default="EventRadar/Scan-v0")
    ap.add_argument("--steps", type=int, default=60)
    ap.add_argument("--warmup", type=int, default=5)
    ap.add_argument("--seed", type=int, default=0)
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    env = gym.make(args.id)
    scan = env.unwrapped
    world, memory = scan.backend.world, scan.detector.memory
    steps: list[dict[str, float]] = []
    rec: dict[str, float] = {}

    step_world = world.step

    def world_step(*a, **k):
        out = step_world(*a, **k)
        rec.clear()
        rec.update(out.record.counts)
        return out

    anchor = memory.anchor

    def anchored(*a, **k):
        w = anchor(*a, **k)
        ok = w.cells >= 0
        bins = np.repeat(np.arange(w.bounds.size - 1), np.diff(w.bounds))
        rec["_events"] = w.t.size
        nb = w.bounds.size - 1  # the window's bins: one key per (cell, bin)
        rec["_cell_bins"] = np.unique(w.cells[ok].astype(np.int64) * nb + bins[ok]).size
        rec["_cells"] = np.unique(w.cells[ok]).size
        return w

    world.step, memory.anchor = world_step, anchored
    env.reset(seed=args.seed)
    env.action_space.seed(args.seed)
    for i in range(args.warmup + args.steps):
        env.step(env.action_space.sample())
        if i < args.warmup:
            continue
        rec["_candidates"] = len(scan.detector.last_candidates)
        rec["_verified"] = len(scan.snapshot.detections)
        steps.append(dict(rec))
    env.close()
    keys = sorted({k for r in steps for k in r})  # a source that did not fire counts 0
    per_step = {k: [float(r.get(k, 0)) for r in steps] for k in keys}
    # the world's sources; "static" (their sum), "generated" and "emitted" (after the
    # pixels' dead time) are totals
    sources = [k for k in ("scene", "sky", "clouds", "objects", "noise") if k in per_step]
    total = np.asarray(per_step["generated"])
    print(f"# {args.id}, {args.steps} random steps after {args.warmup}, seed {args.seed}")
    print("| source | events / step, median | mean | share of all steps' events |")
    print("|---|---|---|---|")
    for k in [*sources, "generated", "emitted"]:
        x = np.asarray(per_step[k])
        print(f"| {k} | {np.median(x):,.0f} | {x.mean():,.0f} | {x.sum() / total.sum():.2f} |")
    ev, cb, c = (np.asarray(per_step[k]) for k in ("_events", "_cell_bins", "_cells"))
    print()
    print(
        "| anchored events | (cell, bin) entries | cells | events / entry | events / cell "
        "| candidates | verified |"
    )
    print("|---|---|---|---|---|---|---|")
    cand, ver = np.median(per_step["_candidates"]), np.median(per_step["_verified"])
    print(f"| {np.median(ev):,.0f} | {np.median(cb):,.0f} | {np.median(c):,.0f} | "
          f"{np.median(ev / np.maximum(cb, 1)):.1f} | {np.median(ev / np.maximum(c, 1)):.1f} | "
          f"{cand:.0f} | {ver:.0f} |")  # fmt: skip
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
