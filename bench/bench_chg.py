"""CHG-LISTA throughput on one core: windows/s at batch 1, 32, 1024, against the FFT peak,
and a comparison of weights versions or source trees.

Run: ``.venv/bin/python bench/bench_chg.py`` (sets one thread for torch/OpenMP/BLAS).
Prints FLOPs per window of the default (N, M, F, K), achieved GFLOP/s, this core's
measured float32 matmul GFLOP/s and the ms per 32-window batch. Every number is the
median of repeated runs. The compute path (``verify_counts``) and the full path from
event timestamps (``verify_events``, ~2000 events per ROI) are both timed; the
detector's path adds each event's polarity (``verify_events(polarities=)``: weights v3
read the signed series too).

Comparison: ``--compare v2 v3 v2@../old-checkout`` times each variant (weights name, or
name@source tree: that tree's ``er_core`` is imported) in its own process, the variants
alternated ``--rounds`` times so that a shared machine's load falls on all of them alike,
in CPU time of the process (``time.process_time``), and prints medians over the rounds
with ratios to the first variant. A tree from before the polarities path times that
column as n/a.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import argparse  # noqa: E402
import json  # noqa: E402
import subprocess  # noqa: E402
import sys  # noqa: E402
import time  # noqa: E402
from pathlib import Path  # noqa: E402

import numpy as np  # noqa: E402

BATCHES = (1, 32, 1024)
PATHS = ("counts", "events", "polarities")


def median_seconds(fn, repeats: int, min_time_s: float = 0.2, clock=time.perf_counter) -> float:
    """Median time of ``fn()`` over ``repeats`` runs (after a warm-up)."""
    fn()
    times = []
    t_end = time.perf_counter() + min_time_s
    while len(times) < repeats or time.perf_counter() < t_end:
        t0 = clock()
        fn()
        times.append(clock() - t0)
        if len(times) > 200:
            break
    return float(np.median(times))


def matmul_gflops() -> float:
    """This core's float32 GEMM rate [GFLOP/s] (best of a few square sizes, median timing)."""
    import torch

    best = 0.0
    for n in (256, 512, 1024):
        a = torch.randn(n, n)
        b = torch.randn(n, n)
        dt = median_seconds(lambda a=a, b=b: a @ b, 15)
        best = max(best, 2 * n**3 / dt / 1e9)
    return best


def inputs(cfg, batch: int, rng: np.random.Generator):
    """Poisson count series, ~2000-event trains and their polarities of one batch."""
    counts = rng.poisson(2.5, size=(batch, cfg.n_bins)).astype(np.float32)
    trains = [np.sort(rng.integers(0, cfg.window_us, 2000)) for _ in range(batch)]
    pols = [rng.integers(0, 2, 2000).astype(np.uint8) for _ in range(batch)]
    return counts, trains, pols


def runner(v, path: str, counts, trains, pols):
    """The call that ``path`` times."""
    w = v.config.window_us
    if path == "counts":
        return lambda: v.verify_counts(counts)
    if path == "events":
        return lambda: v.verify_events(trains, 0, w)
    return lambda: v.verify_events(trains, 0, w, polarities=pols)


def worker(weights: str, tree: str | None) -> dict:
    """ms per batch of each (path, batch) for one weights name, in process CPU time;
    ``tree``: import ``er_core`` from that source tree instead of the installed one."""
    if tree:
        # the editable install's finder precedes sys.path: drop it for the other tree
        sys.meta_path[:] = [f for f in sys.meta_path if "editable" not in repr(f).lower()]
        sys.path.insert(0, str(Path(tree).resolve()))
    import torch

    from er_core.chg import HarmonicVerifier
    from er_core.chg.verifier import default_weights_path

    torch.set_num_threads(1)
    print(f"er_core from {Path(sys.modules['er_core'].__file__).parent.parent}", file=sys.stderr)
    v = HarmonicVerifier.pretrained(weights=default_weights_path().parent / f"{weights}.npz")
    rng = np.random.default_rng(0)
    out = {}
    for batch in BATCHES:
        data = inputs(v.config, batch, rng)
        for path in PATHS:
            fn = runner(v, path, *data)
            try:
                dt = median_seconds(fn, 30 if batch < 1024 else 5, clock=time.process_time)
            except TypeError:  # a tree without the polarities keyword
                dt = float("nan")
            out[f"{path}/{batch}"] = dt * 1e3
    return out


def compare(variants: list[str], rounds: int) -> int:
    """Alternate the variants' worker processes and print the median table."""
    here = Path(__file__).resolve()
    runs: dict[str, list[dict]] = {v: [] for v in variants}
    for r in range(rounds):
        for variant in variants:
            name, _, tree = variant.partition("@")
            weights = name if name.startswith("chg_lista_") else f"chg_lista_{name}"
            cmd = [sys.executable, str(here), "--worker", weights]
            res = subprocess.run(
                [*cmd, "--tree", tree] if tree else cmd, capture_output=True, text=True,
                check=True, cwd=here.parent,
            )  # fmt: skip
            runs[variant].append(json.loads(res.stdout.strip().splitlines()[-1]))
        print(f"round {r + 1}/{rounds} done", file=sys.stderr)
    keys = [f"{p}/{b}" for b in BATCHES for p in PATHS]
    med = {v: {k: float(np.median([x[k] for x in runs[v]])) for k in keys} for v in variants}
    base = variants[0]
    print(f"ms per batch, CPU time, median of {rounds} alternated rounds (ratio to {base})")
    print()
    print("| path / batch | " + " | ".join(variants) + " |")
    print("|---|" + "---|" * len(variants))
    for k in keys:
        cells = []
        for v in variants:
            m = med[v][k]
            ratio = m / med[base][k] if v != base and np.isfinite(m * med[base][k]) else None
            cells.append("n/a" if not np.isfinite(m) else f"{m:.2f}" + (
                f" ({ratio:.2f}x)" if ratio is not None else ""))  # fmt: skip
        print(f"| {k} | " + " | ".join(cells) + " |")
    return 0


def main(argv: list[str] | None = None) -> int:
    """Run the benchmark and print the table."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument(
        "--compare",
        nargs="+",
        metavar="WEIGHTS[@TREE]",
        help="variants to compare, e.g. v2 v3 v2@../old (the first is the baseline)",
    )
    ap.add_argument("--rounds", type=int, default=5, help="alternations of --compare")
    ap.add_argument("--worker", help=argparse.SUPPRESS)
    ap.add_argument("--tree", help=argparse.SUPPRESS)
    args = ap.parse_args(argv)  # fmt: skip
    if args.worker:
        print(json.dumps(worker(args.worker, args.tree)))
        return 0
    if args.compare:
        return compare(args.compare, args.rounds)

    import torch

    from er_core.chg import HarmonicVerifier

    torch.set_num_threads(1)
    rng = np.random.default_rng(0)
    chg = HarmonicVerifier.pretrained()
    fft = HarmonicVerifier.pretrained(scorer="fft")
    cfg = chg.config
    flops = cfg.flops_per_window
    peak = matmul_gflops()
    print(
        f"config: N={cfg.n_bins} M={cfg.m_sketch} F={cfg.n_freqs} K={cfg.n_layers} "
        f"atoms={cfg.n_atoms} grid {cfg.f_min_hz:g}-{cfg.freqs_hz[-1]:g} Hz "
        f"step {cfg.f_step_hz:g} Hz"
    )
    print(
        f"FLOPs/window (chg): {flops / 1e6:.2f} MFLOP; measured matmul: {peak:.1f} GFLOP/s (1 core)"
    )
    print()
    print("| path | batch | chg win/s | fft win/s | chg ms/batch | chg GFLOP/s | peak/achieved |")
    print("|---|---|---|---|---|---|---|")
    results = {}
    for batch in BATCHES:
        data = inputs(cfg, batch, rng)
        for path in PATHS:
            reps = 50 if batch < 1024 else 7
            dt_chg = median_seconds(runner(chg, path, *data), reps)
            dt_fft = median_seconds(runner(fft, path, *data), reps)
            gflops = flops * batch / dt_chg / 1e9
            results[(path, batch)] = dt_chg
            print(
                f"| {path} | {batch} | {batch / dt_chg:,.0f} | {batch / dt_fft:,.0f} | "
                f"{dt_chg * 1e3:.2f} | {gflops:.1f} | {peak / gflops:.2f}x |"
            )
    print()
    ms32 = results[("polarities", 32)] * 1e3
    wps = 1024 / results[("counts", 1024)]
    ratio = peak / (flops * 1024 / results[("counts", 1024)] / 1e9)
    print(
        f"targets: >= 5000 win/s at batch 1024: {wps:,.0f} ({'ok' if wps >= 5000 else 'MISS'}); "
        f"32-window batch (with polarities) < 5 ms: {ms32:.2f} ms "
        f"({'ok' if ms32 < 5 else 'MISS'}); "
        f"within 3x of matmul rate: {ratio:.2f}x ({'ok' if ratio <= 3 else 'MISS'})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
