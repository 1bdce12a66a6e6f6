"""``eventradar convert``: an event file from one format into another."""

from __future__ import annotations

import argparse
import sys


def convert(argv: list[str]) -> int:
    from er_core.io import FORMATS, RecordingError, open_events, write_events

    writable = [n for n, f in FORMATS.items() if f.write is not None]
    parser = argparse.ArgumentParser(prog="eventradar convert")
    parser.add_argument("input", help="event file (format detected from its bytes)")
    parser.add_argument("output", help="file to write (never overwritten)")
    parser.add_argument("--format", choices=writable, help="output format (default: extension)")
    parser.add_argument("--width", type=int, help="sensor width [px] if the input has none")
    parser.add_argument("--height", type=int, help="sensor height [px] if the input has none")
    args = parser.parse_args(argv)
    try:
        with open_events(args.input) as stream:
            width = stream.width if stream.width is not None else args.width
            height = stream.height if stream.height is not None else args.height
            events = stream.read_all()
            src = stream.format
        out = write_events(args.output, events, args.format, width=width, height=height)
    except (RecordingError, ValueError, FileExistsError, ImportError) as exc:
        print(f"eventradar convert: {exc}", file=sys.stderr)
        return 2
    print(f"{args.input} ({src}) -> {out}: {events.size} events, sensor {width}x{height}")
    return 0


COMMANDS = {"convert": ("convert an event file between formats (er_core.io)", convert)}
