"""Detector wall time per 100 ms window on one core, 1280x720, split by stage.

Windows come from the synthetic world (``static_windows`` scenario: raster with dwells and
60-150 deg/s slews between them, hovering drones, the default site's clutter); each window
is classified as *dwell* (gimbal rate < 1 deg/s) or *scan* and timed through
``EventRadar.process``: SAGE anchoring + memory (``anchor``, ``explain``, ``update``),
proposal, CHG-LISTA verification with the evidence pooling per bearing, and the rest
(crossing-rate veto, tracker, detections). Each column is its own median, so they need not
add up to the total's. Target (issue 19, item 5): <= 10 ms per scanning window.

    OMP_NUM_THREADS=1 python bench/bench_detector.py [--windows 120] [--scorer chg] [--cpu]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402
from types import SimpleNamespace  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from er_core.chg import HarmonicVerifier  # noqa: E402
from er_core.detect import world_windows  # noqa: E402
from er_core.pipeline import EventRadar  # noqa: E402
from er_core.sim import SyntheticWorld  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--windows", type=int, default=120)
    ap.add_argument("--scorer", default="chg")
    ap.add_argument("--scenario", default="static_windows")
    ap.add_argument("--cpu", action="store_true", help="time in this thread's CPU time (a "
                    "shared machine: other jobs' load does not count), not wall time")  # fmt: skip
    args = ap.parse_args()
    torch.set_num_threads(1)
    clock = time.thread_time if args.cpu else time.perf_counter
    if args.cpu:  # the stages' own timers read the same clock
        import er_core.pipeline
        import er_core.sage.memory

        er_core.pipeline.time = er_core.sage.memory.time = SimpleNamespace(perf_counter=clock)
    world = SyntheticWorld(args.scenario, seed=0)
    world.reset(seed=0)
    windows = list(world_windows(world, args.windows))
    radar = EventRadar(world.camera, verifier=HarmonicVerifier.pretrained(scorer=args.scorer))
    for w in windows[:5]:  # warm the compiled kernels
        radar.process(w.events, w.poses, t0_us=w.t0_us, t1_us=w.t1_us)
    radar.reset()
    rows: dict[str, list] = {"dwell": [], "scan": []}
    for w in windows:
        t = clock()
        dets = radar.process(w.events, w.poses, t0_us=w.t0_us, t1_us=w.t1_us)
        total = clock() - t
        st = radar.memory.stats
        kind = "scan" if st.rate_rad_s >= math.radians(1.0) else "dwell"
        rows[kind].append(
            (w.events.size, st.anchor_s + st.explain_s + st.update_s, st.proposal_s,
             radar.timing["verify_s"], total, len(radar.last_candidates), len(dets),
             st.anchor_s, st.explain_s, st.update_s,
             total - st.anchor_s - st.explain_s - st.update_s - st.proposal_s
             - radar.timing["verify_s"])
        )  # fmt: skip
    print(f"EventRadar detector, {args.scenario}, 1280x720, scorer {args.scorer}, one core, "
          f"{'CPU' if args.cpu else 'wall'} time")  # fmt: skip
    print()
    print("| window | n | events (median) | SAGE memory [ms] (anchor / explain / write) "
          "| proposal [ms] | CHG-LISTA + pooling [ms] | rest [ms] | total [ms] "
          "| p90 total [ms] | candidates |")  # fmt: skip
    print("|---|---|---|---|---|---|---|---|---|---|")
    for kind, r in rows.items():
        if not r:
            continue
        a = np.array(r, float)
        med = np.median(a, axis=0)
        split = " / ".join(f"{v * 1e3:.1f}" for v in med[7:10])
        print(f"| {kind} | {len(r)} | {med[0]:.0f} | {med[1] * 1e3:.2f} ({split}) | "
              f"{med[2] * 1e3:.2f} | "
              f"{med[3] * 1e3:.2f} | {med[10] * 1e3:.2f} | {med[4] * 1e3:.2f} | "
              f"{np.percentile(a[:, 4], 90) * 1e3:.2f}"
              f" | {med[5]:.0f} |")  # fmt: skip


if __name__ == "__main__":
    main()
