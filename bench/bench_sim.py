"""Synthetic-world benchmark: events/s and wall time per 100 ms window on one core.

Cases: the ``default`` scenario while scanning (60 deg/s sweep over the site) and while
dwelling (gimbal at rest on its hovering drone: ``dwell-1``; on the three drones of
``translation``, two of them moving: ``dwell-3``), at 1280x720 and at 640x360 (same field
of view). Prints medians (the machine is shared).

    OMP_NUM_THREADS=1 python bench/bench_sim.py [--windows N]
"""

from __future__ import annotations

import argparse
import dataclasses
import os
import time

os.environ.setdefault("OMP_NUM_THREADS", "1")

import numpy as np

from er_core.sim import SyntheticWorld, load_scenario, warm_up
from er_core.sim.scan import make_scan


def bench(case: str, binning: int, windows: int) -> dict:
    name = "translation" if case == "dwell-3" else "default"
    cfg = load_scenario(name)
    cfg = dataclasses.replace(cfg, camera=dataclasses.replace(cfg.camera, binning=binning))
    dwell = case.startswith("dwell")
    if dwell:
        az = 0.5 * sum(cfg.scan.az_range_deg) if case == "dwell-3" else cfg.targets[0].az_deg
        rng = (az, az)
        cfg = dataclasses.replace(
            cfg, scan=dataclasses.replace(cfg.scan, pattern="stare", az_range_deg=rng)
        )
    world = SyntheticWorld(cfg, seed=0)
    if dwell:
        world.gimbal.reset(np.radians(cfg.scan.az_range_deg[0]), np.radians(cfg.scan.el_deg[0]))
    scan = make_scan(cfg.scan)
    for _ in range(5):  # warm-up: kernels loaded, buffers grown, the sweep under way
        scan(world, world.t_us)
        world.step()
    times, gen, emit = [], [], []
    for _ in range(windows):
        scan(world, world.t_us)
        t = time.perf_counter()
        rec = world.step().record
        times.append(time.perf_counter() - t)
        gen.append(rec.counts["generated"])
        emit.append(rec.counts["emitted"])
        assert not dwell or not rec.moving
    times, gen, emit = np.array(times), np.array(gen), np.array(emit)
    return {
        "case": case,
        "res": f"{world.camera.width}x{world.camera.height}",
        "ms": float(np.median(times) * 1e3),
        "p90_ms": float(np.percentile(times, 90) * 1e3),
        "gen": float(np.median(gen)),
        "emit": float(np.median(emit)),
        "gen_mev_s": float(np.median(gen / times) / 1e6),
        "emit_mev_s": float(np.median(emit / times) / 1e6),
    }


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--windows", type=int, default=40, help="timed windows per case")
    args = parser.parse_args()
    warm_up()
    print(
        f"{'case':<10} {'res':>9} {'ms/window':>10} {'p90 ms':>8} {'generated':>10} "
        f"{'emitted':>9} {'gen Mev/s':>10} {'emit Mev/s':>10}"
    )
    for case in ("scanning", "dwell-1", "dwell-3"):
        for binning in (1, 2):
            n = args.windows if case == "scanning" else 5 * args.windows
            r = bench(case, binning, n)
            print(
                f"{r['case']:<10} {r['res']:>9} {r['ms']:>10.2f} {r['p90_ms']:>8.2f} "
                f"{r['gen']:>10.0f} {r['emit']:>9.0f} {r['gen_mev_s']:>10.1f} "
                f"{r['emit_mev_s']:>10.1f}"
            )
    print("targets: >= 20 Mev/s generated while scanning; a dwelling window < 0.5 ms")


if __name__ == "__main__":
    main()
