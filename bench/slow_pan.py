"""False tracks of the detector on slow pans and gimbal settling over a drone-free site.

A constant image rate omega sweeps every static edge across the pixel columns at v = omega
/ IFOV px/s, and with ``edge_timing: crossing`` (``er_core.sim.edges``) each column fires
at that rate: 40-800 Hz, the verifier's band, for 0.22-4.5 deg/s through the default 50 mm
lens (0.37-7.4 deg/s at 30 mm). This script pans the gimbal over a scenario's site with its
drones removed (so every confirmed track is false) at each ``--rates`` value (the ``sweep``
pattern, back and forth over ``--az``), and runs the scenario's own scan (the raster of
``static_windows``: slews, then the settling response and dwells) as the settling case;
each under both edge timings. It prints per row: minutes simulated, accepted detections per
window, confirmed (false) tracks, false tracks per minute, and the median of the accepted
detections' fundamental over the image rate's v (1.0 or 2.0: a pixel-crossing line).

    OMP_NUM_THREADS=1 python bench/slow_pan.py [--rates 0.5,1,2,4,8] [--seconds 20]
        [--scenarios default,static_windows] [--seed 0] [--timings crossing,uniform]
        [--veto 0,1] [--polarity-veto 0.5] [--dump accepted.csv]

``--dump`` writes every accepted detection with its f / v and whether its track was
confirmed (the README's f / v of the false tracks comes from it).
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import sys  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from er_core.detect import detect_windows, world_windows  # noqa: E402
from er_core.pipeline import EventRadar, PipelineConfig  # noqa: E402
from er_core.sim import SyntheticWorld, load_scenario  # noqa: E402


def drone_free(name: str, timing: str, scan=None):
    """The scenario ``name`` without drones, with ``edge_timing`` and optionally its scan."""
    cfg = load_scenario(name)
    rt = dataclasses.replace(cfg.random_targets, count=0)
    cfg = dataclasses.replace(cfg, targets=(), random_targets=rt, edge_timing=timing)
    return dataclasses.replace(cfg, scan=scan) if scan is not None else cfg


def measure(
    windows, camera, veto_bins: float, rate_deg_s: float | None, polarity_veto: float = 1.0
) -> dict:
    """Run the default detector (``crossing_veto_bins`` and ``polarity_veto`` set) over the
    windows (an iterable: they are streamed, so a long run needs no more memory than a
    short one)."""
    pipe = dataclasses.replace(
        PipelineConfig.default(), crossing_veto_bins=veto_bins, polarity_veto=polarity_veto
    )
    radar = EventRadar(camera, pipe)
    spans: list[int] = []

    def counted():
        for w in windows:
            spans.append(w.t1_us - w.t0_us)
            yield w

    run = detect_windows(radar, counted())
    n = len(spans)
    acc = [d for ds in run.detections for d in ds if d.accepted]
    minutes = sum(spans) / 60e6
    false = sum(t.confirmed for t in run.tracks)
    v_hz = math.radians(rate_deg_s) / camera.ifov_rad if rate_deg_s is not None else math.nan
    ratio = float("nan")
    if rate_deg_s is not None and acc:
        ratio = float(np.median([d.freq_hz for d in acc if np.isfinite(d.freq_hz)]) / v_hz)
    confirmed = {t.track_id for t in run.tracks if t.confirmed}
    rows = [(d.t_us, math.degrees(d.az_rad), math.degrees(d.el_rad), d.freq_hz, d.freq_hz / v_hz,
             d.confidence, d.track_id, d.track_id in confirmed) for d in acc]  # fmt: skip
    return {"min": minutes, "acc/win": len(acc) / n, "false": false,
            "false/min": false / minutes, "f/v": ratio, "accepted": rows}  # fmt: skip


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--rates", default="0.5,1,2,4,8", help="pan rates [deg/s] ('': none)")
    ap.add_argument("--seconds", type=float, default=20.0, help="simulated time per row [s]")
    ap.add_argument("--az", default="-15,15", help="pan span [deg]")
    ap.add_argument(
        "--scenarios",
        default="default,static_windows",
        help="pans over the first; the others' own scans are the settling rows",
    )
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--timings", default="crossing,uniform", help="edge_timing values")
    ap.add_argument("--veto", default="0,1", help="crossing_veto_bins values (0: off)")
    ap.add_argument(
        "--polarity-veto",
        type=float,
        default=PipelineConfig.default().polarity_veto,
        help="polarity_veto (1: off; default: the detector's)",
    )
    ap.add_argument(
        "--dump",
        help="write every accepted detection (row, t, az, el, freq, f/v, confidence, track, "
        "confirmed) to this CSV",
    )
    args = ap.parse_args(argv)
    torch.set_num_threads(1)
    dump = []
    names = args.scenarios.split(",")
    az = tuple(float(a) for a in args.az.split(","))
    print("$ python bench/slow_pan.py " + " ".join(sys.argv[1:] if argv is None else argv))
    print(f"{'run':<30} {'timing':<9} {'veto':>4} {'min':>5} {'acc/win':>8} {'false':>6} "
          f"{'false/min':>9} {'f/v':>6}")  # fmt: skip
    rates = [float(r) for r in args.rates.split(",") if r]
    rows = [(names[0], r) for r in rates] + [(n, None) for n in names[1:]]
    for name, rate in rows:
        for timing in args.timings.split(","):
            scan = None
            if rate is not None:
                base = load_scenario(name).scan
                scan = dataclasses.replace(base, pattern="sweep", az_range_deg=az, rate_deg_s=rate)
            cfg = drone_free(name, timing, scan)
            n_windows = round(args.seconds * 1e6 / cfg.window_us)
            for veto in (float(v) for v in args.veto.split(",")):
                # the same seeded windows for every veto value, simulated again each time
                world = SyntheticWorld(cfg, seed=args.seed)
                windows = world_windows(world, n_windows)
                m = measure(windows, world.camera, veto, rate, args.polarity_veto)
                what = f"{name} pan {rate} deg/s" if rate is not None else f"{name} own scan"
                cols = f"{m['min']:5.2f} {m['acc/win']:8.3f} {m['false']:6d} {m['false/min']:9.2f}"
                print(f"{what:<30} {timing:<9} {veto:4.1f} {cols} {m['f/v']:6.2f}", flush=True)
                dump += [(what, timing, veto, *r) for r in m["accepted"]]
    if args.dump:
        import csv

        with open(args.dump, "w", newline="") as f:
            w = csv.writer(f)
            w.writerow(["run", "timing", "veto", "t_us", "az_deg", "el_deg", "freq_hz",
                        "f_over_v", "confidence", "track_id", "confirmed"])  # fmt: skip
            w.writerows(dump)
    return 0


if __name__ == "__main__":
    sys.exit(main())
