"""The ``eventradar`` command line: one sub-command per job, dispatched through a registry."""

from __future__ import annotations

import argparse
import subprocess
import sys
from collections.abc import Callable, Sequence
from pathlib import Path

import er_core

# name -> (help, function taking the remaining argv and returning an exit code)
COMMANDS: dict[str, tuple[str, Callable[[list[str]], int]]] = {}


def command(name: str, help: str) -> Callable[[Callable[[list[str]], int]], Callable]:
    def register(fn: Callable[[list[str]], int]) -> Callable[[list[str]], int]:
        COMMANDS[name] = (help, fn)
        return fn

    return register


@command("demo", "run the main job on the embedded default scenario")
def _demo(argv: list[str]) -> int:
    argparse.ArgumentParser(prog="eventradar demo").parse_args(argv)
    print(f"EventRadar {er_core.__version__}")
    print("The demo (scan policies compared on the default scenario) lands with the agents")
    print("issue; until then `make test` exercises what exists.")
    return 0


@command("bench", "run the performance suite in bench/ (source checkout) and print tables")
def _bench(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar bench")
    parser.add_argument("names", nargs="*", help="benchmark names (default: all), e.g. sage")
    args = parser.parse_args(argv)
    bench_dir = Path(er_core.__file__).resolve().parent.parent / "bench"
    scripts = sorted(bench_dir.glob("bench_*.py"))
    if not scripts:
        print(f"no benchmarks found under {bench_dir} (they live in the source checkout)")
        return 2
    if args.names:
        scripts = [s for s in scripts if s.stem.removeprefix("bench_") in args.names]
    rc = 0
    for script in scripts:
        print(f"== {script.stem} ==", flush=True)
        rc |= subprocess.call([sys.executable, str(script)])
    return rc


@command("train-verifier", "train the CHG-LISTA harmonic verifier (er_core.chg.train)")
def _train_verifier(argv: list[str]) -> int:
    from er_core.chg.train import main as train_main

    return train_main(argv)


@command("simulate", "write a synthetic recording (events + poses + labels) from a scenario")
def _simulate(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar simulate")
    parser.add_argument(
        "--scenario", default="default", help="scenario YAML path or name in configs/scenarios"
    )
    parser.add_argument("--out", required=True, help="recording directory to create")
    parser.add_argument("--duration", default="10s", help="e.g. 30s, 500ms (default 10s)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--format", choices=("npy", "h5"), default="npy", help="event file")
    args = parser.parse_args(argv)
    from er_core.config import ConfigError
    from er_core.io.recording import parse_duration_us
    from er_core.sim.config import load_scenario
    from er_core.sim.record import simulate

    try:
        cfg = load_scenario(args.scenario)
        duration_us = parse_duration_us(args.duration)
        simulate(
            cfg, args.out, duration_us, args.seed, events_format=args.format,
            command=["eventradar", "simulate", *argv],
        )  # fmt: skip
    except (ConfigError, ValueError, FileExistsError, ImportError) as exc:
        print(f"eventradar simulate: {exc}", file=sys.stderr)
        return 2
    return 0


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: eventradar <command> [options]\n\ncommands:")
        for name, (help_text, _) in COMMANDS.items():
            print(f"  {name:<16} {help_text}")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in COMMANDS:
        print(f"eventradar: unknown command {name!r} (valid: {', '.join(COMMANDS)})")
        return 2
    return COMMANDS[name][1](rest)


if __name__ == "__main__":
    sys.exit(main())
