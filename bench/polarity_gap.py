"""The polarity veto's gap: pooled polarity imbalance of drones against that of drifting
clouds, the measurement behind ``pipeline.polarity_veto`` (0.5).

The detector runs with the polarity veto at 0.99999 (it vetoes only fully one-sided
bearings, so every other candidate is scored as without it). Drones: every candidate at
or above the threshold on ``static_windows`` (``--windows`` windows per seed; its
precision is ~1.0, so these are drones). Clouds: the accepted detections of a drone-free
``sweep`` pan over the default site (``--pan-rate``, ``--pan-seconds``; all false; the
crossing veto on). Printed per group: the count and quantiles of the imbalance |ON - OFF|
/ (ON + OFF) pooled over the bearing's evidence cell, and of each window's own.

    OMP_NUM_THREADS=1 python bench/polarity_gap.py [--seeds 1,2,3] [--windows 200]
        [--pan-rate 0.5] [--pan-seconds 600]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from slow_pan import drone_free  # noqa: E402

from er_core.detect import world_windows  # noqa: E402
from er_core.evidence import polarity_imbalance  # noqa: E402
from er_core.pipeline import EventRadar, PipelineConfig, polarity_counts  # noqa: E402
from er_core.sim import SyntheticWorld, load_scenario  # noqa: E402

QUANTILES = (0, 1, 5, 50, 95, 99, 100)


def imbalances(cfg, seed: int, n_windows: int, accepted_only: bool) -> tuple[list, list]:
    """(pooled, own) imbalance of every candidate at or above the threshold (or accepted)."""
    world = SyntheticWorld(cfg, seed=seed)
    pipe = dataclasses.replace(PipelineConfig.default(), polarity_veto=0.99999)
    radar = EventRadar(world.camera, pipe)
    pooled, own = [], []
    for w in world_windows(world, n_windows):
        dets = radar.process(w.events, w.poses, t0_us=w.t0_us, t1_us=w.t1_us)
        if not dets:
            continue
        rois = [w.events["p"][c.event_index] for c in radar.last_candidates]
        on, n = polarity_counts(rois).T
        mine = polarity_imbalance(np.abs(2 * on - n), n)
        for k, d in enumerate(dets):
            if d.accepted if accepted_only else d.confidence >= radar.threshold:
                pooled.append(float(radar.evidence.pooled_imbalance[k]))
                own.append(float(mine[k]))
    return pooled, own


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seeds", default="1,2,3", help="static_windows seeds (drones)")
    ap.add_argument("--windows", type=int, default=200, help="static_windows windows per seed")
    ap.add_argument("--pan-rate", type=float, default=0.5, help="drone-free pan [deg/s]")
    ap.add_argument("--pan-seconds", type=float, default=600.0, help="pan length [s]")
    ap.add_argument("--seed", type=int, default=0, help="the pan's seed")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    print("$ python bench/polarity_gap.py " + " ".join(sys.argv[1:] if argv is None else argv))
    groups = {"drones (static_windows)": ([], [])}
    for s in (int(v) for v in args.seeds.split(",")):
        p, o = imbalances(load_scenario("static_windows"), s, args.windows, False)
        groups["drones (static_windows)"][0].extend(p)
        groups["drones (static_windows)"][1].extend(o)
    base = load_scenario("default").scan
    scan = dataclasses.replace(base, pattern="sweep", az_range_deg=(-15.0, 15.0),
                               rate_deg_s=args.pan_rate)  # fmt: skip
    cfg = drone_free("default", "crossing", scan)
    n = round(args.pan_seconds * 1e6 / cfg.window_us)
    groups[f"pan {args.pan_rate} deg/s, accepted (false)"] = imbalances(cfg, args.seed, n, True)
    head = " ".join(f"{f'q{q}':>6}" for q in QUANTILES)
    print(f"{'group':<36} {'which':<7} {'n':>6} {head}")
    for name, (pooled, own) in groups.items():
        for which, v in (("pooled", pooled), ("own", own)):
            qs = np.percentile(v, QUANTILES) if v else np.full(len(QUANTILES), np.nan)
            print(f"{name:<36} {which:<7} {len(v):6d} " + " ".join(f"{q:6.3f}" for q in qs))
    return 0


if __name__ == "__main__":
    sys.exit(main())
