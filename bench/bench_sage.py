"""SAGE throughput on one core: a 100 ms window of 200k events at 1280x720, moving pose.

Prints a table of medians (events/s) for: scipy's per-event ``Slerp`` + ``apply`` (the
baseline a user would write), the exact per-event numpy slerp of ``PoseTrack``,
the fast projection (ray table + one rotation per sub-window + bearing cells), projection +
memory update (``SceneMemory.integrate``, the issue's target: >= 20 Mev/s), and the full
``SceneMemory.process`` (with candidate proposal, hot-pixel map and readout).

    OMP_NUM_THREADS=1 python bench/bench_sage.py [--events 200000] [--repeats 15]
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
from scipy.spatial.transform import Slerp  # noqa: E402

from er_core.camera import CameraModel  # noqa: E402
from er_core.events import EVENTS_DTYPE  # noqa: E402
from er_core.pose import PoseTrack  # noqa: E402
from er_core.sage import SceneMemory  # noqa: E402


def uniform_window(
    rng: np.random.Generator, n: int, t0_us: int, cam: CameraModel, poses: PoseTrack
) -> np.ndarray:
    """Worst case for caches: events uniformly over the sensor and the window."""
    ev = np.empty(n, EVENTS_DTYPE)
    ev["t"] = np.sort(rng.integers(t0_us, t0_us + 100_000, n))
    ev["x"] = rng.integers(0, cam.width, n)
    ev["y"] = rng.integers(0, cam.height, n)
    ev["p"] = rng.integers(0, 2, n)
    return ev


def dwell_window(rng: np.random.Generator, t0_us: int, cam: CameraModel) -> np.ndarray:
    """A dwell: 7k background-activity events and three 4x4 px targets of 1k events each."""
    n_noise, n_t = 7000, 1000
    xs = [rng.integers(0, cam.width, n_noise)]
    ys = [rng.integers(0, cam.height, n_noise)]
    for cx, cy in ((200, 100), (640, 300), (1000, 500)):
        xs.append(cx + rng.integers(0, 4, n_t))
        ys.append(cy + rng.integers(0, 4, n_t))
    n = n_noise + 3 * n_t
    ev = np.empty(n, EVENTS_DTYPE)
    ev["t"] = np.sort(rng.integers(t0_us, t0_us + 100_000, n))
    order = rng.permutation(n)  # times are random: shuffle which source each event is from
    ev["x"] = np.concatenate(xs)[order]
    ev["y"] = np.concatenate(ys)[order]
    ev["p"] = rng.integers(0, 2, n)
    return ev


def sweep_window(
    rng: np.random.Generator, n: int, t0_us: int, cam: CameraModel, poses: PoseTrack
) -> np.ndarray:
    """A scan window as the sensor sees it: 90% of the events from 60 static vertical edges
    (world-fixed, 30-300 px long) swept across the image, 10% background activity."""
    n_edge = int(0.9 * n)
    az_k = rng.uniform(math.radians(-40), math.radians(40), 60)
    el_lo = rng.uniform(math.radians(-1), math.radians(4), 60)
    len_k = rng.uniform(30, 300, 60) * cam.ifov_rad
    k = rng.choice(60, n_edge, p=len_k / len_k.sum())
    t = rng.integers(t0_us, t0_us + 100_000, n_edge)
    el = el_lo[k] + rng.uniform(0, 1, n_edge) * len_k[k]
    ce = np.cos(el)
    rays_W = np.stack([ce * np.sin(az_k[k]), -np.sin(el), ce * np.cos(az_k[k])], axis=1)
    rays_C = np.einsum("nji,nj->ni", poses.at(t), rays_W)
    x, y, ok = cam.ray_to_pixel(rays_C)
    m = int(ok.sum())
    n_noise = n - m
    ev = np.empty(n, EVENTS_DTYPE)
    ev["t"][:m] = t[ok]
    ev["x"][:m] = np.floor(x[ok] + 0.5)
    ev["y"][:m] = np.floor(y[ok] + 0.5)
    ev["t"][m:] = rng.integers(t0_us, t0_us + 100_000, n_noise)
    ev["x"][m:] = rng.integers(0, cam.width, n_noise)
    ev["y"][m:] = rng.integers(0, cam.height, n_noise)
    ev["p"] = rng.integers(0, 2, n)
    return ev[np.argsort(ev["t"], kind="stable")]


def median_s(fn, repeats: int) -> float:
    times = []
    for _ in range(repeats):
        t = time.perf_counter()
        fn()
        times.append(time.perf_counter() - t)
    return float(np.median(times))


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--events", type=int, default=200_000)
    ap.add_argument("--repeats", type=int, default=15)
    args = ap.parse_args()
    rng = np.random.default_rng(0)
    cam = CameraModel.default()
    _ = cam.ray_table
    # 60 deg/s yaw sweep with a 2 Hz, 1 deg pitch wobble; 1 kHz gimbal feedback
    t_pose = np.arange(0, 2_000_001, 1000, dtype=np.int64)
    yaw = math.radians(-30) + math.radians(60) * t_pose * 1e-6
    pitch = math.radians(3) + math.radians(1) * np.sin(2 * math.pi * 2 * t_pose * 1e-6)
    poses = PoseTrack.from_gimbal(t_pose, yaw, pitch)
    n = args.events
    print(f"SAGE, {n} events per 100 ms window, 1280x720, 60 deg/s sweep, one core; medians")
    print()
    print("| window | stage | ms / window | Mev/s | vs scipy slerp |")
    print("|---|---|---|---|---|")
    for label, make in (("sweep", sweep_window), ("uniform", uniform_window)):
        windows = [make(rng, n, k * 100_000, cam, poses) for k in range(args.repeats)]
        for row in bench_windows(cam, poses, windows, args.repeats):
            print(f"| {label} | " + " | ".join(row) + " |")
    # a dwell: camera still, 10k events (noise and three small targets)
    still = PoseTrack.from_gimbal(t_pose, np.full(t_pose.size, 0.1), np.full(t_pose.size, 0.05))
    windows = [dwell_window(rng, k * 100_000, cam) for k in range(args.repeats)]
    for row in bench_windows(cam, still, windows, args.repeats)[2:]:
        print("| dwell 10k | " + " | ".join(row) + " |")
    print()
    print(f"sub-window {SceneMemory(cam).cfg.max_rotation_err_px} px error bound")


def bench_windows(cam, poses, windows, repeats):
    n = windows[0].size
    ev0 = windows[0]
    rays_C = cam.rays_at(ev0["x"], ev0["y"])
    slerp = Slerp(poses.t_us.astype(float), poses.rotations)
    t_scipy = median_s(lambda: slerp(ev0["t"].astype(float)).apply(rays_C), 3)
    t_exact = median_s(lambda: poses.rays_to_world(rays_C, ev0["t"]), 3)
    mem = SceneMemory(cam)
    t_fast = median_s(lambda: mem.anchor(ev0, poses, 0, 100_000), repeats)

    def run(method):
        mem.reset()
        counter = iter(range(10**9))

        def once():
            k = next(counter) % len(windows)
            method(windows[k], poses, t0_us=k * 100_000, t1_us=(k + 1) * 100_000)

        for _ in range(len(windows)):  # one pass to warm the memory's pages
            once()
        return median_s(once, repeats)

    t_int = run(mem.integrate)
    t_proc = run(mem.process)
    rows = []
    for name, s in (
        ("scipy Slerp per event + apply (baseline)", t_scipy),
        ("exact per-event slerp, numpy (PoseTrack.rays_to_world)", t_exact),
        ("fast projection (directions + sub-window rotation + cells)", t_fast),
        ("projection + memory update (target >= 20 Mev/s)", t_int),
        ("full process(): + proposal, hot pixels, readout", t_proc),
    ):
        rows.append([name, f"{s * 1e3:.2f}", f"{n / s / 1e6:.1f}", f"{t_scipy / s:.1f}x"])
    return rows


if __name__ == "__main__":
    main()
