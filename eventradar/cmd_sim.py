"""``eventradar simulate``: a synthetic recording (events + poses + labels) from a scenario."""

from __future__ import annotations

import argparse
import sys


def simulate(argv: list[str]) -> int:
    parser = argparse.ArgumentParser(prog="eventradar simulate")
    parser.add_argument(
        "--scenario",
        default="default",
        help="scenario name or YAML path",
    )
    parser.add_argument("--out", required=True, help="recording directory to create")
    parser.add_argument("--duration", default="10s", help="e.g. 30s, 500ms (default 10s)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--format", choices=("npy", "h5"), default="npy", help="event file")
    args = parser.parse_args(argv)
    from er_core.config import ConfigError
    from er_core.io.recording import parse_duration_us
    from er_core.sim.config import load_scenario
    from er_core.sim.record import simulate as simulate_recording

    try:
        cfg = load_scenario(args.scenario)
        duration_us = parse_duration_us(args.duration)
        simulate_recording(
            cfg, args.out, duration_us, args.seed, events_format=args.format,
            command=["eventradar", "simulate", *argv],
        )  # fmt: skip
    except (ConfigError, ValueError, FileExistsError, ImportError) as exc:
        print(f"eventradar simulate: {exc}", file=sys.stderr)
        return 2
    return 0


COMMANDS = {
    "simulate": ("write a synthetic recording (events + poses + labels) from a scenario", simulate)
}
