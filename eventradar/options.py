"""Options and argv handling shared by the commands (the output rule's flags, durations)."""

from __future__ import annotations

import argparse
from collections.abc import Sequence

from er_core.outputs import OVERWRITE_HELP


def add_output(
    parser: argparse.ArgumentParser, *, default: str | None = None, what: str = "output folder"
) -> None:
    """``--out`` (required without a ``default``) and ``--overwrite`` (the output rule of
    :mod:`er_core.outputs`), with the same help in every command."""
    suffix = f" (default {default})" if default else ""
    rule = "; must be absent or empty unless --overwrite"
    parser.add_argument("--out", default=default, required=default is None,
                        help=f"{what}{suffix}{rule}")  # fmt: skip
    parser.add_argument("--overwrite", action="store_true", help=OVERWRITE_HELP)


def overwrite_asked(argv: Sequence[str]) -> bool:
    """Whether ``argv`` asks for ``--overwrite`` (for jobs whose config does not carry it)."""
    parser = argparse.ArgumentParser(add_help=False, allow_abbrev=False)
    parser.add_argument("--overwrite", action="store_true")
    return parser.parse_known_args(list(argv))[0].overwrite


def attach_values(argv: Sequence[str], options: Sequence[str]) -> list[str]:
    """``["--duration", "-1s"]`` -> ``["--duration=-1s"]`` for the ``options`` given, so a
    value that starts with ``-`` reaches the command's own check (argparse would take it for
    an option and say only "expected one argument")."""
    out, i = [], 0
    while i < len(argv):
        arg, value = argv[i], argv[i + 1] if i + 1 < len(argv) else ""
        if arg in options and value[:1] == "-" and value[1:2] in set("0123456789."):
            out.append(f"{arg}={value}")
            i += 2
        else:
            out.append(arg)
            i += 1
    return out
