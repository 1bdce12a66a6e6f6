"""Real-time loop of ``eventradar drive`` on one core: per-window processing time and
lateness against the GBL1 device emulator (a separate process on a pty).

Rows: the ``sim`` source (hardware in the loop: the synthetic world rendered for the
reported attitude) at 1280x720, 640x360 and 320x180, and the ``replay`` source playing the
1280x720 session recorded by the first row (its events as recorded). The raster policy
scans (sweeps between tiles, the heavy windows), ``--seconds`` each. Processing = a step's
wall time less the wait for its window to end; lateness = how long after its window ended
the loop got to it; skipped = windows dropped by the backend's never-queue rule. The
machine is shared: read the medians.

    OMP_NUM_THREADS=1 python bench/bench_drive.py [--seconds 30]
"""

from __future__ import annotations

import argparse
import json
import os
import subprocess
import sys
import tempfile
import time
from pathlib import Path

os.environ.setdefault("OMP_NUM_THREADS", "1")
sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def _emulator(tmp: Path) -> tuple[subprocess.Popen, str]:
    link = tmp / "gimbal"
    proc = subprocess.Popen(
        [sys.executable, "-m", "eventradar", "gimbal-emulator", "--protocol", "gbl1", "--pty",
         "--link", str(link)],
        stdout=subprocess.PIPE, text=True,
    )  # fmt: skip
    port = json.loads(proc.stdout.readline())["port"]
    return proc, port


def _run(tmp: Path, name: str, seconds: float, binning: int, source: str, record: bool):
    from agents.drive import DriveConfig, drive

    proc, port = _emulator(tmp)
    try:
        cfg = DriveConfig(
            "gbl1", port, "raster", source=source, duration_s=seconds, binning=binning,
            out=tmp / f"out-{name}", record=tmp / f"rec-{name}" if record else None, quiet=True,
        )  # fmt: skip
        return drive(cfg, ["bench_drive.py"])
    finally:
        proc.terminate()
        proc.wait(10)
        time.sleep(1.0)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--seconds", type=float, default=30.0)
    a = ap.parse_args(argv)
    rows = []
    with tempfile.TemporaryDirectory() as d:
        tmp = Path(d)
        for binning, size in ((0, "1280x720"), (2, "640x360"), (4, "320x180")):
            rec = _run(tmp, f"sim{binning}", a.seconds, binning, "sim", binning == 0)
            rows.append((f"sim {size}", rec))
        session = tmp / "rec-sim0" / "episode_0000"
        rows.append(
            ("replay 1280x720", _run(tmp, "replay", a.seconds, 0, f"replay:{session}", False))
        )
    print(f"eventradar drive, GBL1 emulator, raster, {a.seconds:.0f} s per row, one core\n")
    head = "| source | windows | skipped | process p50/p90/p99/max [ms] | late p50/p90/p99 [ms] |"
    print(head)
    print("|---|---|---|---|---|")
    for name, r in rows:
        p, late = r["process_ms"], r["late_ms"]
        print(
            f"| {name} | {r['windows']} | {r['skipped_windows']} | {p['p50']:.1f}/"
            f"{p['p90']:.1f}/{p['p99']:.1f}/{p['max']:.1f} | {late['p50']:.1f}/"
            f"{late['p90']:.1f}/{late['p99']:.1f} |"
        )
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
