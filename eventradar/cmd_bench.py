"""``eventradar bench``: the performance suite of the source checkout's ``bench/``."""

from __future__ import annotations

import argparse
import subprocess
import sys
from pathlib import Path


def bench(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar bench")
    parser.add_argument("names", nargs="*", help="benchmark names (default: all), e.g. sage")
    args = parser.parse_args(argv)
    bench_dir = Path(__file__).resolve().parent.parent / "bench"
    scripts = sorted(bench_dir.glob("bench_*.py"))
    if not scripts:
        print(f"no benchmarks found under {bench_dir} (they live in the source checkout)",
              file=sys.stderr)  # fmt: skip
        return 2
    if args.names:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in args.names]
    rc = 0
    for script in scripts:
        print(f"== {script.stem} ==", flush=True)
        rc |= subprocess.call([sys.executable, str(script)])
    return rc


COMMANDS = {
    "bench": ("run the performance suite in bench/ (source checkout) and print tables", bench)
}
