"""Render the README's clip: a raster sweep over the default scan task.

    OMP_NUM_THREADS=1 .venv/bin/python docs/make_scan_clip.py [--steps 90] [--out FILE.mp4]

The ``EventRadar/Scan-v0`` env (seed 0, its ``discrete_grid`` actions) is driven through the
FOV tiles of its field of regard in boustrophedon order, ``--dwell`` windows per tile; each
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

import cv2
import gymnasium as gym
import torch

import er_env  # noqa: F401


def raster_order(rows: int, cols: int) -> list[int]:
    """Tile indices of a boustrophedon over a rows x cols grid (row-major ids)."""
    return [
        r * cols + (c if r % 2 == 0 else cols - 1 - c) for r in range(rows) for c in range(cols)
    ]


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
    env.reset(seed=args.seed)
    rows, cols = env.unwrapped.action.shape
    order = raster_order(rows, cols)
    frame = env.render()
    h, w = frame.shape[:2]
    fps = env.metadata["render_fps"]
    out = cv2.VideoWriter(args.out, cv2.VideoWriter_fourcc(*"mp4v"), fps, (w, h))
    out.write(frame[..., ::-1])
    for k in range(args.steps):
        _, _, terminated, truncated, _ = env.step(order[(k // args.dwell) % len(order)])
        out.write(env.render()[..., ::-1])
        if terminated or truncated:
            break
    out.release()
    env.close()
    size_mb = Path(args.out).stat().st_size / 1e6
    print(f"{args.out}: {k + 1} steps, {w}x{h} at {fps} fps, {size_mb:.2f} MB")


if __name__ == "__main__":
    main()
