"""CHG-LISTA throughput on one core: windows/s at batch 1, 32, 1024, against the FFT peak.

Run: ``.venv/bin/python bench/bench_chg.py`` (sets one thread for torch/OpenMP/BLAS).
Prints FLOPs per window of the default (N, M, F, K), achieved GFLOP/s, this core's
measured float32 matmul GFLOP/s and the ms per 32-window batch. Every number is the
median of repeated runs. The compute path (``verify_counts``) and the full path from
event timestamps (``verify_events``, ~2000 events per ROI) are both timed.
"""

from __future__ import annotations

import os

for _var in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ[_var] = "1"

import time  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402

from er_core.chg import HarmonicVerifier  # noqa: E402


def median_seconds(fn, repeats: int, min_time_s: float = 0.2) -> float:
    """Median wall time of ``fn()`` over ``repeats`` runs (after a warm-up)."""
    fn()
    times = []
    t_end = time.perf_counter() + min_time_s
    while len(times) < repeats or time.perf_counter() < t_end:
        t0 = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t0)
        if len(times) > 200:
            break
    return float(np.median(times))


def matmul_gflops() -> float:
    """This core's float32 GEMM rate [GFLOP/s] (best of a few square sizes, median timing)."""
    best = 0.0
    for n in (256, 512, 1024):
        a = torch.randn(n, n)
        b = torch.randn(n, n)
        dt = median_seconds(lambda a=a, b=b: a @ b, 15)
        best = max(best, 2 * n**3 / dt / 1e9)
    return best


def main() -> int:
    """Run the benchmark and print the table."""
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
    for path in ("counts", "events"):
        for batch in (1, 32, 1024):
            counts = rng.poisson(2.5, size=(batch, cfg.n_bins)).astype(np.float32)
            trains = [np.sort(rng.integers(0, cfg.window_us, 2000)) for _ in range(batch)]
            reps = 50 if batch < 1024 else 7

            def run(v, counts=counts, trains=trains, path=path):
                if path == "counts":
                    return v.verify_counts(counts)
                return v.verify_events(trains, 0, cfg.window_us)

            dt_chg = median_seconds(lambda: run(chg), reps)
            dt_fft = median_seconds(lambda: run(fft), reps)
            gflops = flops * batch / dt_chg / 1e9
            results[(path, batch)] = dt_chg
            print(
                f"| {path} | {batch} | {batch / dt_chg:,.0f} | {batch / dt_fft:,.0f} | "
                f"{dt_chg * 1e3:.2f} | {gflops:.1f} | {peak / gflops:.2f}x |"
            )
    print()
    ms32 = results[("events", 32)] * 1e3
    wps = 1024 / results[("counts", 1024)]
    ratio = peak / (flops * 1024 / results[("counts", 1024)] / 1e9)
    print(
        f"targets: >= 5000 win/s at batch 1024: {wps:,.0f} ({'ok' if wps >= 5000 else 'MISS'}); "
        f"32-window batch < 5 ms: {ms32:.2f} ms ({'ok' if ms32 < 5 else 'MISS'}); "
        f"within 3x of matmul rate: {ratio:.2f}x ({'ok' if ratio <= 3 else 'MISS'})"
    )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
