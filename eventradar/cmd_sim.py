"""``eventradar simulate``: a synthetic recording (events + poses + labels) from a scenario."""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from eventradar.options import add_output, attach_values

DESCRIPTION = (
    "Simulate a recording of the synthetic world: the scenario's scan drives the gimbal and "
    "the sensor model writes events, gimbal poses and ground-truth labels (the input of "
    "eventradar detect, calibrate and replay). A 1280x720 scan writes tens of MB per "
    "simulated second; the size written is printed at the end."
)


def scenario_list() -> str:
    """The packaged scenarios, one a line with their descriptions (for ``--help``)."""
    from er_core.config import known_names, packaged, resolve_mapping

    directory = packaged("er_core", "configs", "scenarios")
    lines = ["packaged scenarios (--scenario NAME; or a YAML path, which may `inherit: NAME`):"]
    for name in known_names(directory):
        doc = resolve_mapping(directory / f"{name}.yaml", "scenario", directory)
        lines.append(f"  {name:<18} {doc.get('description', '')}")
    return "\n".join(lines)


def drone_free(cfg):
    """``cfg`` without its drones (fixed targets and random ones), distractors kept: the
    drone-free site recording ``eventradar calibrate`` needs."""
    import dataclasses

    return dataclasses.replace(
        cfg,
        name=f"{cfg.name}_no_drones",
        targets=(),
        random_targets=dataclasses.replace(cfg.random_targets, count=0),
    )


def simulate_parser() -> argparse.ArgumentParser:
    parser = argparse.ArgumentParser(
        prog="eventradar simulate",
        description=DESCRIPTION,
        epilog=scenario_list(),
        formatter_class=argparse.RawDescriptionHelpFormatter,
    )
    parser.add_argument("--scenario", default="default", help="scenario name or YAML path")
    add_output(parser, what="recording folder")
    parser.add_argument("--duration", default="10s", help="e.g. 30s, 500ms (default 10s)")
    parser.add_argument("--seed", type=int, default=0, help="episode seed (default 0)")
    parser.add_argument("--format", choices=("npy", "h5"), default="npy", help="event file")
    parser.add_argument(
        "--no-drones",
        action="store_true",
        help="leave the scenario's drones out (birds, kites, insects kept): a site recording "
        "for eventradar calibrate",
    )
    parser.add_argument("--no-progress", action="store_true", help="no progress bar")
    return parser


def folder_mb(path: Path) -> float:
    """The size of the files under ``path`` [MB]."""
    return sum(p.stat().st_size for p in path.rglob("*") if p.is_file()) / 1e6


def simulate(argv: list[str]) -> int:
    args = simulate_parser().parse_args(attach_values(argv, ("--duration",)))
    from er_core.config import ConfigError
    from er_core.io.recording import parse_duration_us
    from er_core.outputs import output_folder
    from er_core.sim.config import load_scenario
    from er_core.sim.record import simulate as simulate_recording

    try:
        cfg = load_scenario(args.scenario)
        if args.no_drones:
            cfg = drone_free(cfg)
        duration_us = parse_duration_us(args.duration)
        with output_folder(args.out, overwrite=args.overwrite) as out:
            simulate_recording(
                cfg, out, duration_us, args.seed, events_format=args.format,
                command=["eventradar", "simulate", *argv], progress=not args.no_progress,
            )  # fmt: skip
    except (ConfigError, ValueError, FileExistsError, ImportError) as exc:
        print(f"eventradar simulate: {exc}", file=sys.stderr)
        return 2
    mb = folder_mb(out)
    print(f"{out}: {mb:.1f} MB ({mb / (duration_us * 1e-6):.1f} MB per simulated second)")
    return 0


COMMANDS = {
    "simulate": ("write a synthetic recording (events + poses + labels) from a scenario", simulate)
}
