"""Render the README's clip: a raster sweep over the default scan task.

    OMP_NUM_THREADS=1 .venv/bin/python docs/make_scan_clip.py [--steps 90] [--out FILE.mp4]

The ``EventRadar/Scan-v0`` env (seed 0, its ``discrete_grid`` actions) is driven by the
``raster`` baseline (a boustrophedon over the FOV tiles, ``--dwell`` windows per tile); each
frame is the env's ``rgb_array`` panel (polar memory with sectors, gimbal path, field of
view and true targets; the event frame with candidate boxes; per-sector latencies). Written
with OpenCV (mp4v) at the env's ``render_fps``.
"""

from __future__ import annotations

import argparse
import os
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
# the checkout's packages first (a stale editable install can shadow er_env)
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import torch

import er_env  # noqa: F401
from agents.baselines import BASELINES
from er_env.render import record_clip


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="EventRadar/Scan-v0")
    ap.add_argument("--steps", type=int, default=90)
    ap.add_argument("--dwell", type=int, default=3, help="windows per tile")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--out", default=str(Path(__file__).with_name("scan_raster.mp4")))
    args = ap.parse_args()
    torch.set_num_threads(1)
    env = gym.make(args.env, render_mode="rgb_array")
    raster = BASELINES["raster"](env, dwell_steps=args.dwell)
    n = record_clip(env, raster, args.out, steps=args.steps, seed=args.seed)
    env.close()
    size_mb = Path(args.out).stat().st_size / 1e6
    print(f"{args.out}: {n} frames at {env.metadata['render_fps']} fps, {size_mb:.2f} MB")


if __name__ == "__main__":
    main()
