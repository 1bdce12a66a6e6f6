"""``eventradar gimbal-emulator``: an emulated GBL1 or MAVLink gimbal on a pseudo-terminal.

It prints one JSON line ``{"port": ..., "protocol": ...}`` (open that port with the link),
then one JSON line per event (``unplugged``, ``plugged``) and per control command. With
``--control`` it reads commands from standard input, one a line: ``set crc_flip=0.05 ...``,
``stall SECONDS``, ``unplug SECONDS``, ``truth``, ``quit`` (see
:class:`er_core.gimbal.emulator.Emulator`); end of input stops it, as do SIGINT and SIGTERM.
"""

from __future__ import annotations

import argparse
import math
import signal
import sys


def _window(text: str) -> tuple[float, float]:
    at, _, length = text.partition(":")
    try:
        out = (float(at), float(length))
    except ValueError:
        raise argparse.ArgumentTypeError(
            f"{text!r} must be AT:FOR in seconds, e.g. 3:0.5"
        ) from None
    if out[0] < 0 or out[1] <= 0:
        raise argparse.ArgumentTypeError(f"{text!r}: AT must be >= 0 and FOR > 0")
    return out


def _parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(
        prog="eventradar gimbal-emulator", description="an emulated gimbal device on a pty"
    )
    p.add_argument("--protocol", choices=("gbl1", "mavlink"), required=True)
    p.add_argument(
        "--pty",
        action="store_true",
        required=True,
        help="serve on a new pseudo-terminal (the only transport)",
    )
    p.add_argument(
        "--link", default=None, help="also make this symlink to the pty, kept across --unplug"
    )
    p.add_argument("--scenario", default="default", help="scenario whose gimbal: is emulated")
    p.add_argument("--feedback-hz", type=float, default=500.0, help="GBL1 FEEDBACK rate")
    p.add_argument(
        "--status-hz",
        type=float,
        default=10.0,
        help="MAVLink ATTITUDE_STATUS rate until the host sets one",
    )
    p.add_argument(
        "--clock-offset-s", type=float, default=1000.0, help="device clock reading at start [s]"
    )
    p.add_argument("--clock-drift-ppm", type=float, default=0.0, help="device clock error")
    p.add_argument("--watchdog-ms", type=float, default=500.0)
    p.add_argument("--sync-hz", type=float, default=0.0, help="SYNC_PULSE edges per second")
    p.add_argument("--no-timesync", action="store_true", help="MAVLink: ignore TIMESYNC")
    p.add_argument("--seed", type=int, default=0)
    p.add_argument("--duration", type=float, default=math.inf, help="stop after [s]")
    faults = p.add_argument_group("fault injection")
    faults.add_argument("--crc-flip", type=float, default=0.0, help="P(flipped byte) per frame")
    faults.add_argument("--stray-sof", type=float, default=0.0, help="P(stray SOF) per frame")
    faults.add_argument("--byte-drop", type=float, default=0.0, help="P(lost byte) per frame")
    faults.add_argument("--chunking", action="store_true", help="random write chunks")
    faults.add_argument(
        "--stall",
        type=_window,
        action="append",
        default=[],
        metavar="AT:FOR",
        help="no feedback from AT for FOR seconds (repeatable)",
    )
    faults.add_argument(
        "--unplug",
        type=_window,
        action="append",
        default=[],
        metavar="AT:FOR",
        help="close the port from AT for FOR seconds (repeatable)",
    )
    p.add_argument("--control", action="store_true", help="read control commands on stdin")
    return p


def gimbal_emulator(argv: list[str]) -> int:
    args = _parser().parse_args(argv)
    from er_core.config import ConfigError
    from er_core.gimbal.devices import make_emulator
    from er_core.gimbal.emulator import EmulatorConfig, Faults
    from er_core.sim.config import load_scenario

    try:
        cfg = EmulatorConfig(
            args.protocol,
            load_scenario(args.scenario).gimbal,
            feedback_hz=args.feedback_hz,
            status_hz=args.status_hz,
            clock_offset_s=args.clock_offset_s,
            clock_drift_ppm=args.clock_drift_ppm,
            watchdog_ms=args.watchdog_ms,
            sync_hz=args.sync_hz,
            timesync=not args.no_timesync,
            seed=args.seed,
        )
        faults = Faults(args.crc_flip, args.stray_sof, args.byte_drop, args.chunking)
        for key in ("crc_flip", "stray_sof", "byte_drop"):
            faults.set(key, str(getattr(faults, key)))
        emu = make_emulator(cfg, link=args.link, faults=faults, out=sys.stdout)
    except (ConfigError, ValueError, ImportError, OSError) as exc:
        print(f"eventradar gimbal-emulator: {exc}", file=sys.stderr)
        return 2
    schedule = sorted(
        [(at, f"stall {d}") for at, d in args.stall]
        + [(at, f"unplug {d}") for at, d in args.unplug]
    )

    def stop(signum: int, frame: object) -> None:
        emu.running = False

    for s in (signal.SIGINT, signal.SIGTERM):
        signal.signal(s, stop)
    emu.run(sys.stdin if args.control else None, args.duration, schedule)
    return 0


COMMANDS = {
    "gimbal-emulator": (
        "an emulated GBL1 / MAVLink gimbal on a pty (prints the port)",
        gimbal_emulator,
    ),
}
