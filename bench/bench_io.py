"""Event-file throughput on one core: EVT 3.0 / 2.0, DAT, NumPy, HDF5 decode and write.

A generated ~5 M event stream over 20 s (crosses one EVT 3.0 2^24 us wrap; half noise, half
horizontal edge bursts of 2-24 px) is written to a temporary directory; decoding is timed
for ``er_core.io.evt`` and, on the same file in the same run, for the ``evt3`` package when
it is importable. DAT, ``.npy`` and HDF5 go through ``er_core.io.read_events`` /
``write_events`` (the dispatch), beside a plain read of the ``.npy`` file's bytes (the
disk-speed reference: the page cache, as every file here is freshly written). Prints
medians of ``--repeats`` runs (the machine is shared).

    NUMBA_NUM_THREADS=1 python bench/bench_io.py [--events N] [--repeats R]
"""

from __future__ import annotations

import argparse
import os
import tempfile
import time
from collections.abc import Callable
from pathlib import Path

os.environ.setdefault("NUMBA_NUM_THREADS", "1")

import numpy as np

from er_core.events import EVENTS_DTYPE
from er_core.io import read_events, write_events
from er_core.io.evt import read_evt, write_evt2, write_evt3

W, H = 1280, 720


def make_stream(n: int, duration_us: int, seed: int = 0) -> np.ndarray:
    """Half uniform noise, half bursts of consecutive pixels in one row at one time."""
    rng = np.random.default_rng(seed)
    lengths = rng.integers(2, 25, n // 13)
    lengths = lengths[: np.searchsorted(np.cumsum(lengths), n - n // 2)]
    burst = np.repeat(np.arange(lengths.size), lengths)
    within = np.arange(burst.size) - np.repeat(np.cumsum(lengths) - lengths, lengths)
    noise = n - burst.size
    ev = np.empty(noise + burst.size, EVENTS_DTYPE)
    ev["t"] = np.r_[
        rng.integers(0, duration_us, noise), rng.integers(0, duration_us, lengths.size)[burst]
    ]
    ev["x"] = np.r_[
        rng.integers(0, W, noise), rng.integers(0, W - 24, lengths.size)[burst] + within
    ]
    ev["y"] = np.r_[rng.integers(0, H, noise), rng.integers(0, H, lengths.size)[burst]]
    ev["p"] = np.r_[rng.integers(0, 2, noise), rng.integers(0, 2, lengths.size)[burst]]
    return ev[np.argsort(ev["t"], kind="stable")]


def median_s(run: Callable[[], object], repeats: int) -> float:
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        run()
        times.append(time.perf_counter() - start)
    return float(np.median(times))


def dispatch_rows(events: np.ndarray, tmp: Path, repeats: int) -> list[tuple]:
    """DAT, .npy and HDF5 through the dispatch, and the .npy file's bytes read as they are."""
    n, rows = events.size, []
    formats = ["dat", "npy"]
    try:
        import h5py  # noqa: F401

        formats.append("h5")
    except ImportError:
        rows.append(("h5", "h5py not installed", float("nan"), None))
    for fmt in formats:
        path = tmp / f"d.{fmt}"

        def write(path: Path = path) -> None:
            path.unlink(missing_ok=True)
            write_events(path, events, width=W, height=H)

        s = median_s(write, repeats)
        rows.append((f"{fmt} write", "er_core.io", n / s / 1e6, path.stat().st_size / n))
        assert np.array_equal(read_events(path), events), f"{fmt} round trip differs"
        s = median_s(lambda path=path: read_events(path), repeats)
        rows.append((f"{fmt} decode", "er_core.io", n / s / 1e6, None))
    s = median_s(lambda: (tmp / "d.npy").read_bytes(), repeats)
    rows.append(("npy bytes", "Path.read_bytes", n / s / 1e6, None))
    return rows


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--events", type=int, default=5_000_000)
    parser.add_argument("--repeats", type=int, default=5)
    args = parser.parse_args(argv)
    events = make_stream(args.events, 20_000_000)
    n = events.size
    rows = []
    with tempfile.TemporaryDirectory() as tmp:
        paths = {"evt3": Path(tmp, "a3.raw"), "evt2": Path(tmp, "a2.raw")}
        small = events[:1000]
        write_evt3(Path(tmp, "warm3.raw"), small, width=W, height=H)  # compile outside timing
        write_evt2(Path(tmp, "warm2.raw"), small, width=W, height=H)
        read_evt(Path(tmp, "warm3.raw"))
        read_evt(Path(tmp, "warm2.raw"))
        for fmt, writer in (("evt3", write_evt3), ("evt2", write_evt2)):
            path = paths[fmt]

            def write(path: Path = path, writer: Callable = writer) -> None:
                path.unlink(missing_ok=True)
                writer(path, events, width=W, height=H)

            s = median_s(write, args.repeats)
            rows.append((f"{fmt.upper()} write", "er_core", n / s / 1e6, path.stat().st_size / n))
        for fmt in ("evt3", "evt2"):
            back = read_evt(paths[fmt])
            assert np.array_equal(back, events), f"{fmt} round trip differs"
            s = median_s(lambda fmt=fmt: read_evt(paths[fmt]), args.repeats)
            rows.append((f"{fmt.upper()} decode", "er_core", n / s / 1e6, None))
            if fmt == "evt3":
                try:
                    import evt3
                except ImportError:
                    rows.append(("EVT3 decode", "evt3 (not installed)", float("nan"), None))
                    continue
                s = median_s(lambda: evt3.decode_file(str(paths["evt3"])), args.repeats)
                rows.append(("EVT3 decode", f"evt3 {evt3.__version__}", n / s / 1e6, None))
        rows += dispatch_rows(events, Path(tmp), args.repeats)
    print(f"{n:,} events over 20 s, medians of {args.repeats} runs, one core")
    print(f"{'op':<14} {'by':<22} {'M ev/s':>8} {'B/event':>8}")
    for op, by, rate, size in rows:
        print(f"{op:<14} {by:<22} {rate:8.1f} {'' if size is None else f'{size:8.2f}':>8}")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
