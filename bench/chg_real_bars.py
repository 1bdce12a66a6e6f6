"""Issue 20's real-data bars for one weights file, in both modes (timestamps alone and
with the polarities): the 504 Hz LED beacon's share of 100 ms windows within 0.5 % of
503.83 Hz at 30 m / 100 m (and where the misses are read), the 120 Hz lamp (ROS bag,
ROI x 320-399, y 0-79) read at 120 Hz +- 3 % and accepted, the negative control.

    OMP_NUM_THREADS=1 python bench/chg_real_bars.py [WEIGHTS.npz]

Data: ../shared/data/real (helpers in tests/chg/chg_real_data.py).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

import numpy as np
import torch

sys.path.insert(0, str(Path(__file__).resolve().parents[1] / "tests" / "chg"))
from chg_real_data import (
    FLICKER_BAG,
    NEGATIVE_BAG,
    load_bag_events,
    load_beacon_us,
)

from er_core.chg import HarmonicVerifier

WINDOW_US = 100_000
BEACON_HZ = 503.83


def _windows(t_us: np.ndarray, p: np.ndarray):
    """(trains, polarities, t0) of the complete windows with >= 8 events."""
    n = int((t_us[-1] - t_us[0]) // WINDOW_US)
    t0 = t_us[0] + WINDOW_US * np.arange(n)
    lo, hi = np.searchsorted(t_us, t0), np.searchsorted(t_us, t0 + WINDOW_US)
    keep = (hi - lo) >= 8
    t0, lo, hi = t0[keep], lo[keep], hi[keep]
    pairs = list(zip(lo, hi, strict=True))
    return [t_us[a:b] for a, b in pairs], [p[a:b] for a, b in pairs], t0


def main(argv: list[str] | None = None) -> int:
    """CLI entry point."""
    ap = argparse.ArgumentParser(prog="python bench/chg_real_bars.py")
    ap.add_argument("weights", nargs="?", default=None, help="weights file (default: shipped)")
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    v = HarmonicVerifier.pretrained(weights=args.weights)
    print(f"readout {v.config.readout}, threshold {v.threshold}")
    for name in ("504hz_30m", "504hz_100m"):
        trains, pols, t0 = _windows(*load_beacon_us(name))
        for mode, p in (("timestamps", None), ("polarities", pols)):
            res = v.verify_events(trains, t0, WINDOW_US, polarities=p)
            hit = np.abs(res.freq_hz - BEACON_HZ) <= 0.005 * BEACON_HZ
            vals, cnt = np.unique(np.round(res.freq_hz[~hit]), return_counts=True)
            misses = dict(zip(vals.tolist(), cnt.tolist(), strict=True))
            print(
                f"beacon {name} {mode}: {hit.mean():.3f} ({hit.sum()}/{hit.size}), misses {misses}"
            )
    t, x, y, p = load_bag_events(FLICKER_BAG)
    roi = (x >= 320) & (x < 400) & (y < 80)
    trains, pols, t0 = _windows(t[roi], p[roi])
    for mode, pp in (("timestamps", None), ("polarities", pols)):
        res = v.verify_events(trains, t0, WINDOW_US, polarities=pp)
        at = np.abs(res.freq_hz - 120.0) <= 0.03 * 120.0
        print(f"lamp {mode}: at 120 Hz {at.sum()}/{at.size}, accepted {res.is_rotor.sum()}")
        print(f"  freq {np.round(res.freq_hz, 1).tolist()}")
        print(f"  confidence {np.round(res.confidence, 2).tolist()}")
    t, _, _, p = load_bag_events(NEGATIVE_BAG)
    trains, pols, t0 = _windows(t, p)
    for mode, pp in (("timestamps", None), ("polarities", pols)):
        res = v.verify_events(trains, t0, WINDOW_US, polarities=pp)
        top, n_acc = res.confidence.max(), res.is_rotor.sum()
        print(f"negative {mode}: max confidence {top:.2f}, accepted {n_acc}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
