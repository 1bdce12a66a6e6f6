"""How the detector's table moves with the simulator's propeller yield.

No public recording of a drone at 0.7-1.5 km calibrates how many events a blade pass
makes (``er_core.sim.movers``: the model's one free factor, the scenario key
``propeller_gain``). This script steps ``static_windows`` (the paper's range-balanced hover
benchmark) at several gains, runs the full detector (SAGE -> CHG-LISTA, the shipped
weights) and prints, per gain: the drone's propeller events per window, the proposal
ceiling (R.3 over every verified candidate), the paper's columns at the verifier's
threshold, and the best F1.3 over all thresholds (an oracle operating point, to separate
"the evidence is there" from "the threshold is right"). With ``--ablation`` it also runs
the scoring ablation (frozen SAGE pool of the ablation benchmark) at each gain.

    OMP_NUM_THREADS=1 python bench/yield_sensitivity.py [--gains 1,2,4,8] [--windows 200]
        [--seed 1] [--pool-windows 16,1] [--ablation]

Each gain runs once per ``--pool-windows`` value (the detector's evidence pooling per
bearing, ``er_core.evidence``; 1 = the paper's per-window scores).

Found with it (December 2026, before issue 19's pixel-crossing timing, observed ring and
crossing veto; not re-run since): SAGE proposes 95-98 % of the drone windows at every gain;
at the shipped yield (gain 1, ~180 propeller events per drone window) the pooled detector
reaches mAP.3 0.87 / F1.3 0.61 at the verifier's threshold on seed 1 (per window: 0.48 / 0.16;
over seeds 1-5 pooled mAP.3 0.84-0.90, F1.3 0.55-0.63; README and docs/figures.md
have the current 5-seed table), and
at gain 4-8 it meets the paper's field row (mAP.3 0.96-0.98, F1.3 0.90-0.96, no false
positive), while per-window scoring stays at mAP.3 0.76-0.86: the remaining gap to the
paper is the simulated signal, which no public recording calibrates.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from er_core.detect import PAPER_ROW, DetectionRun, detect_windows, world_windows  # noqa: E402
from er_core.evidence import IntegrationConfig  # noqa: E402
from er_core.metrics import WindowDetections, detection_metrics  # noqa: E402
from er_core.pipeline import EventRadar, PipelineConfig  # noqa: E402
from er_core.sim import SyntheticWorld, load_scenario  # noqa: E402

COLUMNS = ("P.3", "R.3", "F1.3", "mAP.3", "FN.3", "FP/win.3", "CHR")


def drone_boxes(run: DetectionRun) -> dict[int, np.ndarray]:
    gt: dict[int, list] = {}
    for t, lab in zip(run.t_us, run.labels, strict=True):
        if lab is None:
            continue
        sel = (lab["class"] == "drone") & (lab["visible"] == 1)
        gt[t] = [[r["x0"], r["y0"], r["x1"], r["y1"]] for r in lab[sel]]
    return {k: np.asarray(v, float).reshape(-1, 4) for k, v in gt.items()}


def best_f1(run: DetectionRun) -> tuple[float, dict[str, float]]:
    """The threshold with the highest F1.3 over every verified candidate, and its metrics."""
    gt = drone_boxes(run)
    allp = run.predictions("all")
    scores = np.unique(np.concatenate([w.scores for w in allp]))
    best = (float("nan"), {"F1.3": -1.0})
    for thr in np.quantile(scores, np.linspace(0.5, 1.0, 60)):
        wins = [WindowDetections(w.t_us, w.boxes[w.scores >= thr], w.scores[w.scores >= thr])
                for w in allp]  # fmt: skip
        m = detection_metrics(wins, gt)
        if m["F1.3"] > best[1]["F1.3"]:
            best = (float(thr), m)
    return best


def drone_signal(run: DetectionRun) -> float:
    """Median events a visible drone put into a window (ground truth ``n_events``)."""
    n = [lab["n_events"][(lab["class"] == "drone") & (lab["visible"] == 1)]
         for lab in run.labels if lab is not None]  # fmt: skip
    return float(np.median(np.concatenate(n))) if n else float("nan")


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--gains", default="1,2,4,8")
    ap.add_argument("--windows", type=int, default=200)
    ap.add_argument("--seed", type=int, default=1)
    ap.add_argument("--scenario", default="static_windows")
    ap.add_argument("--pool-windows", default="16,1", help="evidence pooling per bearing")
    ap.add_argument("--ablation", action="store_true", help="also the scoring ablation")
    args = ap.parse_args()
    torch.set_num_threads(1)
    gains = [float(g) for g in args.gains.split(",")]
    base = load_scenario(args.scenario)
    rows, ablation = [], {}
    pools = [int(k) for k in args.pool_windows.split(",")]
    for g in gains:
        world = SyntheticWorld(dataclasses.replace(base, propeller_gain=g), seed=args.seed)
        world.reset(seed=args.seed)
        windows = list(world_windows(world, args.windows))
        for k in pools:
            pipe = PipelineConfig.default().replace(
                integration=IntegrationConfig.default().replace(windows=k)
            )
            run = detect_windows(EventRadar(world.camera, pipe), windows)
            at = run.report(range_bins_m=()).overall
            ceiling = run.report(range_bins_m=(), select="all").overall["R.3"]
            thr, best = best_f1(run)
            rows.append((g, k, drone_signal(run), ceiling, run.threshold, at, thr, best))
        if args.ablation:
            from er_core.ablate import benchmark_windows, freeze_pool, scoring_ablation
            from er_core.chg import HarmonicVerifier

            sets = list(benchmark_windows(propeller_gain=g))
            ablation[g] = scoring_ablation(freeze_pool(sets, HarmonicVerifier.pretrained()))
    print(f"{args.scenario}, seed {args.seed}, {args.windows} windows of 100 ms per gain; "
          "detector: SAGE + CHG-LISTA (shipped weights)\n")  # fmt: skip
    head = " | ".join(COLUMNS)
    print(f"| gain | pooled windows | drone events/win | proposal R.3 | thr | {head} | "
          "best-F1 thr | P.3 | R.3 | F1.3 |")  # fmt: skip
    print("|" + "---|" * (len(COLUMNS) + 9))
    for g, k, sig, ceil, thr0, at, thr, best in rows:
        cols = " | ".join(f"{at[c]:.3f}" for c in COLUMNS)
        print(f"| {g:g} | {k} | {sig:.0f} | {ceil:.3f} | {thr0:.2f} | {cols} | {thr:.2f} | "
              f"{best['P.3']:.3f} | {best['R.3']:.3f} | {best['F1.3']:.3f} |")  # fmt: skip
    paper = " | ".join(f"{PAPER_ROW[c]:.3f}" for c in COLUMNS)
    print(f"| paper (field data) | | | | | {paper} | | | | |")
    if ablation:
        print("\nscoring ablation on the frozen SAGE pool (Top1.3 / AP.3); "
              "paper Top1.3: chg 0.928, cs 0.856, fft 0.630, count 0.088\n")  # fmt: skip
        names = list(next(iter(ablation.values())))
        print("| gain | " + " | ".join(names) + " |")
        print("|" + "---|" * (len(names) + 1))
        for g, res in ablation.items():
            cells = " | ".join(f"{res[n]['Top1.3']:.3f} / {res[n]['AP.3']:.3f}" for n in names)
            print(f"| {g:g} | {cells} |")


if __name__ == "__main__":
    main()
