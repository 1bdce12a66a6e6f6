"""Realism check: simulated sensor noise vs real event recordings (``shared/data/real``).

    python -m er_core.sim.realism [--real DIR] [--seconds S]

Prints, for the simulator's static-camera noise (background activity + hot pixels, day and
night) and for the two ROS 2 bags in ``ros_event_camera/`` (EVT3 payloads inside sqlite3
``.db3`` files, decoded here with a small sqlite3 + CDR + EVT3 reader), the event rate per
pixel (mean, and quantiles over pixels) and the distribution of per-pixel inter-event
intervals (quantiles). The real bags are *scenes* (an indoor room under 120 Hz flicker; an
HD scene with no dominant periodicity), not dark static recordings, so their rates are an
upper bound on sensor noise; the quietest pixels and the long-interval tail are the
comparable part.

EVT3 decoding follows the Prophesee format (see ``research/events_sim_formats.md`` 3.4):
16-bit words, TIME_HIGH loop rule ``previous_high >= new_high + 2048``, words before the
first TIME_HIGH skipped, the last TIME_LOW wins.
"""

from __future__ import annotations

import argparse
import dataclasses
import sqlite3
import struct
from pathlib import Path

import numba
import numpy as np

from er_core.events import EVENTS_DTYPE

REAL_BAGS = (
    "ros_event_camera/event_camera_py/test_events_1/test_events_1.db3",
    "ros_event_camera/event_camera_codecs/test_data_evt3_trigger/test_data_evt3_trigger_0.db3",
)


def default_real_dir() -> Path:
    """``<repo>/../shared/data/real`` (the layout of ``tests/tests_paths.SHARED_REAL``)."""
    return Path(__file__).resolve().parents[3] / "shared" / "data" / "real"


# --------------------------------------------------------------------------- ROS 2 bag
def _align(off: int, n: int) -> int:
    return off + (-off % n)


def parse_event_packet(blob: bytes) -> tuple[int, int, str, bytes]:
    """CDR (little endian) ``event_camera_msgs/msg/EventPacket`` -> (width, height,
    encoding, events bytes). Alignment is relative to the end of the 4-byte encapsulation."""
    if blob[:2] != b"\x00\x01":
        raise ValueError(f"EventPacket: expected CDR little-endian encapsulation, got {blob[:4]!r}")
    d = memoryview(blob)[4:]
    off = 8  # header.stamp: int32 sec, uint32 nanosec
    (n,) = struct.unpack_from("<I", d, off)
    off += 4 + n  # header.frame_id
    off = _align(off, 4)
    height, width = struct.unpack_from("<II", d, off)
    off = _align(off + 8, 8) + 16  # seq, time_base (uint64)
    (n,) = struct.unpack_from("<I", d, off)
    encoding = bytes(d[off + 4 : off + 4 + n]).rstrip(b"\x00").decode()
    off += 4 + n + 1  # encoding, is_bigendian
    off = _align(off, 4)
    (n,) = struct.unpack_from("<I", d, off)
    return width, height, encoding, bytes(d[off + 4 : off + 4 + n])


def read_ros2_evt3_bag(path: str | Path) -> tuple[np.ndarray, int, int]:
    """Events (EVENTS_DTYPE, sorted), width, height of an EVT3 EventPacket bag."""
    con = sqlite3.connect(f"file:{path}?mode=ro", uri=True)
    try:
        rows = con.execute("SELECT data FROM messages ORDER BY timestamp, id").fetchall()
    finally:
        con.close()
    chunks, width, height = [], 0, 0
    for (blob,) in rows:
        width, height, enc, payload = parse_event_packet(blob)
        if enc != "evt3":
            raise ValueError(f"{path}: encoding {enc!r}, only evt3 is supported")
        chunks.append(payload)
    words = np.frombuffer(b"".join(chunks), dtype="<u2")
    out = np.empty(words.size * 12, EVENTS_DTYPE)  # a VECT_12 word holds up to 12 events
    n = _decode_evt3(words, out["t"], out["x"], out["y"], out["p"])
    ev = out[:n]
    order = np.argsort(ev["t"], kind="stable")  # vectors may step back by a few us
    return ev[order], width, height


@numba.njit(cache=True)
def _decode_evt3(words, out_t, out_x, out_y, out_p) -> int:
    n = 0
    started = False
    loops = 0
    high = 0
    low = 0
    y = 0
    base_x = 0
    pol = 0
    for i in range(words.shape[0]):
        w = np.int64(words[i])
        kind = w >> 12
        if kind == 0x8:  # TIME_HIGH
            new = w & 0xFFF
            if started and high >= new + 2048:
                loops += 1
            high = new
            started = True
            continue
        if not started:
            continue
        t = (loops << 24) | (high << 12) | low
        if kind == 0x6:  # TIME_LOW
            low = w & 0xFFF
        elif kind == 0x0:  # ADDR_Y
            y = w & 0x7FF
        elif kind == 0x2:  # ADDR_X: one event
            out_t[n] = t
            out_x[n] = w & 0x7FF
            out_y[n] = y
            out_p[n] = (w >> 11) & 1
            n += 1
        elif kind == 0x3:  # VECT_BASE_X
            base_x = w & 0x7FF
            pol = (w >> 11) & 1
        elif kind == 0x4 or kind == 0x5:  # VECT_12 / VECT_8
            bits = 12 if kind == 0x4 else 8
            for b in range(bits):
                if (w >> b) & 1:
                    out_t[n] = t
                    out_x[n] = base_x + b
                    out_y[n] = y
                    out_p[n] = pol
                    n += 1
            base_x += bits
    return n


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
        ev, w, h = read_ros2_evt3_bag(path)
        found += 1
        rows.append(noise_stats(f"real: {Path(rel).stem}", ev, w, h))
        print(f"# {Path(rel).name}: {ev.size} events ({int(ev['p'].sum())} ON), {w}x{h}")
    print(table(rows))
    if not found:
        print(f"# no real recordings under {args.real}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
