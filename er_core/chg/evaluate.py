"""Evaluate CHG-LISTA and every baseline on the held-out synthetic split.

``python -m er_core.chg.evaluate [--n 600] [--seed 2024] [--events]`` prints, per
difficulty level, AP (rotor vs all hard negatives, ranked by confidence), AP without the
mains-flicker negatives (which CHG rejects by their locked frequency, see
:mod:`er_core.chg.scoring`; this column isolates the recovery), frequency accuracy
(estimate within max(2 Hz, 3 %) of any rotor BPF, over positives), and TPR / FPR at each
scorer's shipped 1 %-FP threshold, for chg, comb, cs, fft, count and hsum (the
resolved-comb harmonic sum with an octave check, :mod:`er_core.chg.baselines`); plus the
octave-trap and pure-tone splits and drones whose every rotor has a blade-pass frequency
of exactly 100, 110 (control) or 120 Hz (easy level; positives only: frequency accuracy
and TPR). Every window carries its polarities (the signed ON - OFF series); the harmonic
read-out of CHG (weights v3) reads them, the baselines and the ratios read-out do not.
The split uses seed 2024, disjoint from the training stream (seed 0 children), same
generator family (:mod:`er_core.chg.synth`). ``--events`` renders event timestamps and
polarities and goes through ``verify_events`` (slower).
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np
import torch

from er_core.chg.synth import (
    DIFFICULTY,
    KINDS,
    SPECIALS,
    freq_correct,
    synth_counts,
    synth_events,
    synth_special_counts,
)
from er_core.chg.verifier import SCORERS, HarmonicVerifier

MAINS_DRONES_HZ = (100.0, 110.0, 120.0)  # drones at the mains lines, and a control


def average_precision(score: np.ndarray, label: np.ndarray) -> float:
    """AP of a ranking (ties broken by order), label (B,) bool."""
    order = np.argsort(-score, kind="stable")
    y = label[order]
    if not y.any():
        return float("nan")
    precision = np.cumsum(y) / np.arange(1, y.size + 1)
    return float(np.sum(precision * y) / y.sum())


def evaluate(
    n: int = 600, seed: int = 2024, events: bool = False, weights: str | None = None
) -> list[dict]:
    """Rows of {level, scorer, ap, ap_no_mains, freq_acc, tp_rate, fp_rate}; ``weights``:
    a weights file (default: the shipped default), whose geometry and thresholds every
    scorer uses."""
    verifiers = {name: HarmonicVerifier.pretrained(name, weights=weights) for name in SCORERS}
    cfg = verifiers["chg"].config
    mains = KINDS.index("mains")
    rows = []
    for i, level in enumerate(DIFFICULTY):
        rng = np.random.default_rng([seed, i])
        if events:
            batch = synth_events(rng, n, cfg.window_us, difficulty=level, polarity=True)
        else:
            batch = synth_counts(rng, n, cfg.n_bins, cfg.window_us, difficulty=level, polarity=True)
        pos, keep = batch.is_rotor, batch.kind != mains
        for name, v in verifiers.items():
            if events:
                res = v.verify_events(
                    batch.timestamps_us, 0, cfg.window_us, polarities=batch.polarities
                )
            else:
                res = v.verify_counts(batch.counts, signed=batch.signed)
            rows.append(
                {
                    "level": level,
                    "scorer": name,
                    "ap": average_precision(res.confidence, pos),
                    "ap_no_mains": average_precision(res.confidence[keep], pos[keep]),
                    "freq_acc": float(freq_correct(res.freq_hz[pos], batch.freqs_hz[pos]).mean()),
                    "fp_rate": float(np.mean(res.is_rotor[~pos])),
                    "tp_rate": float(np.mean(res.is_rotor[pos])),
                }
            )
    specials = [
        (kind, synth_special_counts(rng, n // 3, cfg.n_bins, cfg.window_us, kind, polarity=True))
        for kind, rng in (
            (k, np.random.default_rng([seed, 10 + i])) for i, k in enumerate(SPECIALS)
        )
    ]
    for i, f_hz in enumerate(MAINS_DRONES_HZ):
        rng = np.random.default_rng([seed, 20 + i])
        batch = synth_counts(
            rng,
            n // 3,
            cfg.n_bins,
            cfg.window_us,
            difficulty="easy",
            negative_fraction=0.0,
            polarity=True,
            bpf_hz=f_hz,
        )
        specials.append((f"bpf {f_hz:g} Hz", batch))
    for kind, batch in specials:
        for name, v in verifiers.items():
            res = v.verify_counts(batch.counts, signed=batch.signed)
            nan = float("nan")
            rows.append(
                {
                    "level": kind,
                    "scorer": name,
                    "ap": nan,
                    "ap_no_mains": nan,
                    "freq_acc": float(freq_correct(res.freq_hz, batch.freqs_hz).mean()),
                    "fp_rate": nan,
                    "tp_rate": float(np.mean(res.is_rotor)),
                }
            )
    return rows


def format_table(rows: list[dict]) -> str:
    """Markdown table of the evaluation rows."""
    lines = [
        "| level | scorer | AP | AP w/o mains | freq acc | TPR@thr | FPR@thr |",
        "|---|---|---|---|---|---|---|",
    ]

    def f(x: float) -> str:
        return "-" if np.isnan(x) else f"{x:.3f}"

    for r in rows:
        lines.append(
            f"| {r['level']} | {r['scorer']} | {f(r['ap'])} | {f(r['ap_no_mains'])} | "
            f"{f(r['freq_acc'])} | {f(r['tp_rate'])} | {f(r['fp_rate'])} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    parser = argparse.ArgumentParser(prog="python -m er_core.chg.evaluate")
    parser.add_argument("--n", type=int, default=600, help="windows per level (half negatives)")
    parser.add_argument("--seed", type=int, default=2024)
    parser.add_argument("--events", action="store_true", help="go through verify_events")
    parser.add_argument("--weights", default=None, help="weights file (default: shipped)")
    args = parser.parse_args(argv)
    torch.set_num_threads(1)
    t0 = time.perf_counter()
    rows = evaluate(args.n, args.seed, args.events, args.weights)
    print(format_table(rows))
    print(f"\n{args.n} windows per level, seed {args.seed}, {time.perf_counter() - t0:.1f} s")
    return 0


if __name__ == "__main__":
    sys.exit(main())
