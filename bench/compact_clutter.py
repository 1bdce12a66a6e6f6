"""The detector on compact static clutter (issue 19): the ``compact_clutter`` scenario
(a short-sweep raster over ~300 point-like static features; a hovering drone that appears
at 8 s), with SAGE's ring over observed bins (the default) against the ring over time
bins (env v0's), on the same simulated windows.

    OMP_NUM_THREADS=1 python bench/compact_clutter.py [--seeds 1,2,3] [--duration-s 16]

Per seed and ring: verified candidates per window in the sweep and dwell windows of the
4 s before the drone appears (the background has been swept several times by then); the
share of windows before it appears with an accepted (false) detection (issue 19's bar:
<= 0.05); the drone's rank by support among the window's candidates once it is there
(dwell / sweep windows, share at rank 1 and within the top 3); the time from its
appearance to its first confirmed track; and the paper's columns after it appears.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from er_core.detect import DetectionRun, detect_windows, world_windows  # noqa: E402
from er_core.pipeline import EventRadar  # noqa: E402
from er_core.pose import angular_distance_rad  # noqa: E402
from er_core.sage import SageConfig  # noqa: E402
from er_core.sim import SyntheticWorld, load_scenario  # noqa: E402

BEFORE_S = 4.0  # candidates are counted over this long before the drone appears [s]
MATCH_RAD = math.radians(0.1)


def drone_rank(dets, lab) -> int | None:
    """Rank (1 = largest support) of the window's candidate on the visible drone, 0 if none
    is on it, None without a visible drone."""
    sel = lab[(lab["class"] == "drone") & (lab["visible"] == 1)] if lab is not None else []
    if len(sel) == 0:
        return None
    order = sorted(dets, key=lambda d: -d.support)
    for k, d in enumerate(order, 1):
        if angular_distance_rad(d.az_rad, d.el_rad, sel["az_rad"][0], sel["el_rad"][0]) < MATCH_RAD:
            return k
    return 0


def summarise(run: DetectionRun, moving: list[bool], appear_us: int) -> dict[str, float]:
    t = np.array(run.t_us)
    n_cand = np.array([len(d) for d in run.detections])
    warm = (t >= appear_us - BEFORE_S * 1e6) & (t < appear_us)
    mv = np.array(moving)
    pre = t < appear_us
    false_win = np.array([any(d.accepted for d in ds) for ds in run.detections])
    after = zip(run.detections, run.labels, moving, t, strict=True)
    ranks = [(m, drone_rank(ds, lab)) for ds, lab, m, ti in after if ti >= appear_us]
    ranks = [(m, r) for m, r in ranks if r is not None]
    confirmed = [tr.confirmed_us for tr in run.tracks if tr.confirmed_us is not None
                 and tr.confirmed_us >= 0 and tr.confirmed_us >= appear_us]  # fmt: skip
    out = {
        "cand_sweep": float(np.median(n_cand[warm & mv])) if (warm & mv).any() else math.nan,
        "cand_sweep90": float(np.quantile(n_cand[warm & mv], 0.9))
        if (warm & mv).any()
        else math.nan,
        "cand_dwell": float(np.median(n_cand[warm & ~mv])) if (warm & ~mv).any() else math.nan,
        "false_windows": float(false_win[pre].mean()),
        "confirm_s": (min(confirmed) - appear_us) * 1e-6 if confirmed else math.nan,
    }
    for name, want in (("dwell", False), ("sweep", True)):
        r = np.array([k for m, k in ranks if m == want])
        out[f"top1_{name}"] = float((r == 1).mean()) if r.size else math.nan
        out[f"top3_{name}"] = float(((r >= 1) & (r <= 3)).mean()) if r.size else math.nan
    return out


def run_ring(scenario, seed: int, n_windows: int, ring: str):
    world = SyntheticWorld(scenario, seed=seed)
    world.reset(seed=seed)
    sage = SageConfig.default()
    sage = sage.replace(persistence=sage.persistence.replace(ring=ring))
    radar = EventRadar(world.camera, sage=sage)
    moving: list[bool] = []

    def windows():
        for w in world_windows(world, n_windows):
            R = w.poses.at(np.linspace(w.t0_us, w.t1_us - 1, 11).astype(np.int64))
            yaw = np.arctan2(R[:, 0, 2], R[:, 2, 2])
            moving.append(bool(np.ptp(yaw) > math.radians(0.05)))
            yield w

    return detect_windows(radar, windows()), moving


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3")
    ap.add_argument("--duration-s", type=float, default=16.0)
    ap.add_argument("--scenario", default="compact_clutter")
    args = ap.parse_args()
    torch.set_num_threads(1)
    scenario = load_scenario(args.scenario)
    appear_us = round(min(t.appear_s for t in scenario.targets) * 1e6)
    n_windows = round(args.duration_s * 1e6 / scenario.window_us)
    print(f"{args.scenario}: {args.duration_s:g} s per seed, drone appears at "
          f"{appear_us * 1e-6:g} s; candidates over the {BEFORE_S:g} s before it\n")  # fmt: skip
    print("| seed | ring | cands/sweep win (median, 90 %) | cands/dwell win | windows with a false "
          "accept before it appears | drone top-1 in dwells | top-3 in sweeps | appearance to "
          "confirmation [s] | P.3 | R.3 | F1.3 | mAP.3 |")  # fmt: skip
    print("|" + "---|" * 12)
    for seed in [int(s) for s in args.seeds.split(",")]:
        for ring in ("observed", "time"):
            run, moving = run_ring(scenario, seed, n_windows, ring)
            s = summarise(run, moving, appear_us)
            m = run.report(range_bins_m=()).overall
            print(f"| {seed} | {ring} | {s['cand_sweep']:.0f}, {s['cand_sweep90']:.0f} | "
                  f"{s['cand_dwell']:.0f} | {s['false_windows']:.3f} | {s['top1_dwell']:.2f} | "
                  f"{s['top3_sweep']:.2f} | {s['confirm_s']:.1f} | {m['P.3']:.3f} | "
                  f"{m['R.3']:.3f} | {m['F1.3']:.3f} | {m['mAP.3']:.3f} |", flush=True)  # fmt: skip


if __name__ == "__main__":
    main()
