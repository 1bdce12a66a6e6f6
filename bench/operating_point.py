"""The detector's operating point in the env: per-window threshold x confirmation rule.

Plays validation episodes (``er_env.VAL_SEEDS``, never the test seeds) of fixed policies,
logs every verified candidate of every window (bearing, confidence, fundamental) with its
ground-truth match (a drone within 0.1 deg), then replays those logs through
:class:`er_core.pipeline.Tracker` for a grid of per-window thresholds, M-of-N rules and
frequency tolerances, and prints per rule: false confirmed tracks per minute, drones
confirmed (of those ever proposed) and the range at first confirmation.

The replay is open loop (a confirmed track's memory protection and the policies' reactions
belong to the logged run), so it ranks rules; `eventradar evaluate` measures the chosen one.

    OMP_NUM_THREADS=1 .venv/bin/python bench/operating_point.py [--episodes 3] [--cache DIR]
"""

from __future__ import annotations

import argparse
import os
import pickle
import sys
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))

import gymnasium as gym
import numpy as np
import torch

import er_env
from agents.policies import load_policy
from er_core.pipeline import Detection
from er_core.pose import angular_distances_rad
from er_core.tracker import Tracker, TrackerConfig

MATCH_DEG = 0.1  # a candidate within this of a true drone is that drone's
FIELDS = ("step", "az", "el", "conf", "freq", "drone", "range_m")


def log_episode(env_id: str, policy: str, seed: int) -> dict:
    """Every verified candidate of one episode, as a (n, 7) array of ``FIELDS``."""
    env = gym.make(env_id)
    pol = load_policy(policy, env)
    obs, _ = env.reset(seed=seed)
    if hasattr(pol, "reset"):
        pol.reset()
    rows, step, done = [], 0, False
    while not done:
        action, _ = pol.predict(obs, deterministic=True)
        obs, _, terminated, truncated, info = env.step(action)
        done = terminated or truncated
        truth = env.unwrapped.truth
        for d in info["detections"]:
            drone, rng = -1, -1.0
            if truth.track_id.size:
                dist = angular_distances_rad(truth.az_rad, truth.el_rad, d["az_rad"], d["el_rad"])
                k = int(np.argmin(dist))
                if np.degrees(dist[k]) < MATCH_DEG:
                    drone, rng = int(truth.track_id[k]), float(truth.range_m[k])
            rows.append((step, d["az_rad"], d["el_rad"], d["confidence"], d["freq_hz"], drone, rng))
        step += 1
    env.close()
    return {"rows": np.array(rows, float).reshape(-1, len(FIELDS)), "steps": step}


def replay(log: dict, threshold: float, cfg: TrackerConfig, window_us: int) -> list[tuple]:
    """Confirmed tracks of a logged episode under one rule: (drone id or -1, range at the
    first drone hit of the track, confirmation time)."""
    tracker = Tracker(cfg)
    rows = log["rows"]
    order = np.argsort(rows[:, 0], kind="stable")
    rows = rows[order]
    bounds = np.searchsorted(rows[:, 0], np.arange(log["steps"] + 1))
    members: dict[int, list[tuple[int, float]]] = {}
    for s in range(log["steps"]):
        win = rows[bounds[s] : bounds[s + 1]]
        win = win[(win[:, 3] >= threshold) & (win[:, 4] > 0)]
        dets = [
            Detection((0, 0, 1, 1), r[1], r[2], s * window_us, r[4], r[3], 0, accepted=True)
            for r in win
        ]
        tracker.update(s * window_us, dets)
        for r, d in zip(win, dets, strict=True):
            members.setdefault(d.track_id, []).append((int(r[5]), float(r[6])))
    out = []
    for tr in tracker.all_tracks():
        if tr.confirmed:
            hits = members[tr.track_id]
            drone_hits = [(i, rng) for i, rng in hits if i >= 0]
            if 2 * len(drone_hits) >= len(hits):  # mostly one drone's hits: a true track
                out.append((*drone_hits[0], tr.confirmed_us))
            else:
                out.append((-1, -1.0, tr.confirmed_us))
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--env", default="EventRadar/Scan-v0")
    ap.add_argument("--policies", default="oracle,greedy,raster")
    ap.add_argument("--episodes", type=int, default=3, help="validation seeds per policy")
    ap.add_argument("--thresholds", default="2.0,1.5,1.3,1.2,1.1,1.0")
    ap.add_argument("--rules", default="3/5,4/6,5/10", help="M/N confirmation rules")
    ap.add_argument("--tols", default="0,0.02,0.03,0.05", help="relative frequency tolerances")
    ap.add_argument("--cache", type=Path, default=Path("bench_out/operating_point"))
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    args.cache.mkdir(parents=True, exist_ok=True)
    window_us = int(gym.make(args.env).unwrapped.cfg.window_us)
    logs = {}
    for policy in args.policies.split(","):
        for seed in er_env.VAL_SEEDS[: args.episodes]:
            path = args.cache / f"{args.env.replace('/', '_')}_{policy}_{seed}.pkl"
            if not path.exists():
                print(f"logging {policy} seed {seed} ...", flush=True)
                path.write_bytes(pickle.dumps(log_episode(args.env, policy, seed)))
            logs[(policy, seed)] = pickle.loads(path.read_bytes())
    minutes = sum(lg["steps"] for lg in logs.values()) * window_us * 1e-6 / 60
    proposed = {(k, i) for k, lg in logs.items() for i in np.unique(lg["rows"][:, 5]) if i >= 0}
    print(f"\n{args.env}: {len(logs)} validation episodes ({args.policies}), {minutes:.1f} min, "
          f"{len(proposed)} drones ever proposed\n")  # fmt: skip
    print("| threshold | M/N | freq_tol | false tracks / min | drones confirmed | "
          "median range at confirmation [m] | confirmed beyond 1 km |")  # fmt: skip
    print("|---|---|---|---|---|---|---|")
    for thr in map(float, args.thresholds.split(",")):
        for rule in args.rules.split(","):
            m, n = map(int, rule.split("/"))
            for tol in map(float, args.tols.split(",")):
                cfg = TrackerConfig.default().replace(confirm_m=m, confirm_n=n, freq_tol=tol)
                false, first = 0, {}
                for key, lg in logs.items():
                    tracks = sorted(replay(lg, thr, cfg, window_us), key=lambda x: x[2])
                    for drone, rng, _ in tracks:
                        if drone < 0:
                            false += 1
                        else:
                            first.setdefault((key, drone), rng)
                r = np.array(list(first.values()))
                med = f"{np.median(r):.0f}" if r.size else "-"
                far = str(int(np.sum(r > 1000)))
                cells = (f"{thr:.2f}", f"{m}/{n}", f"{tol:g}", f"{false / minutes:.2f}",
                         f"{len(first)}/{len(proposed)}", med, far)  # fmt: skip
                print("| " + " | ".join(cells) + " |")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
