"""Which project files and functions one ``ScanEnv.step`` runs through (a structure figure).

    python bench/step_footprint.py [--id EventRadar/Scan-Fast-v0] [--steps 5]

Traces ``--steps`` random steps after a warm-up with ``sys.setprofile`` and prints, per
project file (``er_core``, ``er_env``, ``agents``, ``eventradar``), the distinct Python
functions entered (compiled numba kernels count as the one call that enters them). The
median over the steps is the figure quoted for "files and functions one step crosses".
"""

from __future__ import annotations

import argparse
import statistics
import sys
from collections import defaultdict
from pathlib import Path

import gymnasium as gym

import er_env  # noqa: F401  (registers the ids)

ROOT = Path(__file__).resolve().parents[1]
PACKAGES = ("er_core", "er_env", "agents", "eventradar")


def trace_step(env, action) -> dict[str, set[str]]:
    seen: dict[str, set[str]] = defaultdict(set)

    def profile(frame, event, arg):
        if event != "call":
            return
        path = Path(frame.f_code.co_filename)
        try:
            rel = path.resolve().relative_to(ROOT)
        except ValueError:
            return
        if rel.parts and rel.parts[0] in PACKAGES:
            seen[str(rel)].add(frame.f_code.co_qualname)

    sys.setprofile(profile)
    try:
        env.step(action)
    finally:
        sys.setprofile(None)
    return seen


def main() -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--id", default="EventRadar/Scan-Fast-v0")
    ap.add_argument("--steps", type=int, default=5)
    args = ap.parse_args()
    env = gym.make(args.id)
    env.reset(seed=0)
    env.action_space.seed(0)
    for _ in range(3):  # warm-up: compiled kernels, caches
        env.step(env.action_space.sample())
    runs = [trace_step(env, env.action_space.sample()) for _ in range(args.steps)]
    union: dict[str, set[str]] = defaultdict(set)
    for run in runs:
        for f, names in run.items():
            union[f] |= names
    print(f"{args.id}: one step, {args.steps} traced steps after a warm-up\n")
    print("| file | functions |")
    print("|---|---|")
    for f in sorted(union):
        print(f"| {f} | {len(union[f])} |")
    files = statistics.median(len(r) for r in runs)
    funcs = statistics.median(sum(len(v) for v in r.values()) for r in runs)
    total = sum(map(len, union.values()))
    print(f"\nmedian per step: {files:.0f} files, {funcs:.0f} functions "
          f"(union over the steps: {len(union)} files, {total})")  # fmt: skip
    return 0


if __name__ == "__main__":
    sys.exit(main())
