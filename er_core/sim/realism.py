"""Realism check: simulated sensor noise vs real event recordings (``shared/data/real``).

    python -m er_core.sim.realism [--real DIR] [--seconds S]

Prints, for the simulator's static-camera noise (background activity + hot pixels, day and
night) and for the two ROS 2 bags in ``ros_event_camera/`` (EVT3 payloads inside sqlite3
``.db3`` files, read by :mod:`er_core.io`'s ``rosbag`` format), the event rate per
pixel (mean, and quantiles over pixels) and the distribution of per-pixel inter-event
intervals (quantiles). The real bags are *scenes* (an indoor room under 120 Hz flicker; an
HD scene with no dominant periodicity), not dark static recordings, so their rates are an
upper bound on sensor noise; the quietest pixels and the long-interval tail are the
comparable part.
"""

from __future__ import annotations

import argparse
import dataclasses
from pathlib import Path

import numpy as np

from er_core.io import open_events

REAL_BAGS = (
    "ros_event_camera/event_camera_py/test_events_1/test_events_1.db3",
    "ros_event_camera/event_camera_codecs/test_data_evt3_trigger/test_data_evt3_trigger_0.db3",
)


def default_real_dir() -> Path:
    """``<repo>/../shared/data/real`` (the layout of ``tests/tests_paths.SHARED_REAL``)."""
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "real"


# --------------------------------------------------------------------------- statistics
@dataclasses.dataclass
class NoiseStats:
    name: str
    width: int
    height: int
    duration_s: float
    n_events: int
    on_fraction: float
    rate_px_hz: float  # mean events per pixel per second
    rate_quantiles_hz: np.ndarray  # per-pixel rate at quantiles RATE_Q
    active_fraction: float  # pixels with at least one event
    iei_quantiles_us: np.ndarray  # per-pixel inter-event intervals at IEI_Q
    iei_short_fraction: float  # intervals below 1 ms (bursts, flicker, edges)


RATE_Q = (0.5, 0.9, 0.99, 0.999)
IEI_Q = (0.05, 0.25, 0.5, 0.75, 0.95)


def noise_stats(name: str, ev: np.ndarray, width: int, height: int) -> NoiseStats:
    dur = max(1, int(ev["t"][-1] - ev["t"][0])) * 1e-6
    pix = ev["y"].astype(np.int64) * width + ev["x"]
    counts = np.bincount(pix, minlength=width * height)
    order = np.lexsort((ev["t"], pix))
    sp, st = pix[order], ev["t"][order]
    same = sp[1:] == sp[:-1]
    iei = (st[1:] - st[:-1])[same]
    return NoiseStats(
        name, width, height, dur, int(ev.size), float(ev["p"].mean()),
        float(ev.size / (width * height) / dur),
        np.quantile(counts / dur, RATE_Q), float((counts > 0).mean()),
        np.quantile(iei, IEI_Q) if iei.size else np.full(len(IEI_Q), np.nan),
        float((iei < 1000).mean()) if iei.size else float("nan"),
    )  # fmt: skip


def simulated_noise(lighting: str, seconds: float, seed: int = 0) -> np.ndarray:
    """Static camera, empty sky: only background activity and hot pixels."""
    from er_core.sim import SyntheticWorld, load_scenario

    base = load_scenario("default")
    scene = dataclasses.replace(
        base.scene, n_buildings=0, n_trees=0, n_masts=0, n_clouds=0, horizon_contrast=0.0
    )
    cfg = dataclasses.replace(base, scene=scene, targets=(), lighting=lighting)
    world = SyntheticWorld(cfg, seed=seed)
    n = round(seconds * 1e6 / cfg.window_us)
    return np.concatenate([world.step().events for _ in range(n)]), world


def table(rows: list[NoiseStats]) -> str:
    head = (
        f"| {'source':<34} | {'WxH':>9} | {'s':>5} | {'events':>8} | {'ON':>4} | "
        f"{'rate/px [Hz]':>12} | {'px rate p50/p90/p99/p99.9 [Hz]':>32} | {'active px':>9} | "
        f"{'IEI p5/p25/p50/p75/p95 [ms]':>34} | {'IEI<1ms':>7} |"
    )
    lines = [head, "|" + "|".join("-" * (len(c)) for c in head.split("|")[1:-1]) + "|"]
    for r in rows:
        rq = "/".join(f"{v:.3g}" for v in r.rate_quantiles_hz)
        iq = "/".join(f"{v / 1000:.3g}" for v in r.iei_quantiles_us)
        lines.append(
            f"| {r.name:<34} | {r.width}x{r.height:<4} | {r.duration_s:5.2f} | {r.n_events:>8} | "
            f"{r.on_fraction:4.2f} | {r.rate_px_hz:12.3g} | {rq:>32} | {r.active_fraction:9.3f} | "
            f"{iq:>34} | {r.iei_short_fraction:7.3f} |"
        )
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description="simulated noise vs real recordings")
    parser.add_argument("--real", type=Path, default=default_real_dir(), help="shared/data/real")
    parser.add_argument("--seconds", type=float, default=2.0, help="simulated noise duration")
    args = parser.parse_args(argv)
    rows = []
    for lighting in ("day", "night"):
        ev, world = simulated_noise(lighting, args.seconds)
        s = world.sensor
        rows.append(
            noise_stats(f"sim noise, {lighting} (static, empty)", ev, world.camera.width,
                        world.camera.height)
        )  # fmt: skip
        print(
            f"# sim {lighting}: configured BA {s.ba_rate_hz:.3g} Hz/px mean, "
            f"{s.hot_pix.size} hot pixels, {s.hot_rate_hz.sum():.0f} Hz in total"
        )
    found = 0
    for rel in REAL_BAGS:
        path = args.real / rel
        if not path.exists():
            print(f"# note: {path} not found; real rows skipped")
            continue
        with open_events(path) as stream:
            ev, w, h = stream.read_all(), stream.width, stream.height
        found += 1
        rows.append(noise_stats(f"real: {Path(rel).stem}", ev, w, h))
        print(f"# {Path(rel).name}: {ev.size} events ({int(ev['p'].sum())} ON), {w}x{h}")
    print(table(rows))
    if not found:
        print(f"# no real recordings under {args.real}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
