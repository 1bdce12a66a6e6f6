"""The ``eventradar`` command line: one sub-command per job, dispatched by name.

Each command group is a module of this package with a ``COMMANDS`` mapping, name -> (one
line of help, function taking the remaining argv and returning an exit code). Groups are
imported when listed or run; the library packages they call are imported inside each
command, so ``eventradar --help`` stays light (no torch, gymnasium or stable-baselines3).

Every command that writes a folder follows one rule (:mod:`er_core.outputs`): a non-empty
``--out`` is refused unless ``--overwrite``, which clears it first; a Ctrl-C prints one
line and leaves the partial output under ``<out>.interrupted``.
"""

from __future__ import annotations

import importlib
import sys
from collections.abc import Callable, Sequence

GROUPS = ("cmd_agents", "cmd_sim", "cmd_detector", "cmd_io", "cmd_bench", "cmd_gimbal")
"""Command-group modules of this package, in the order ``--help`` lists them."""

Command = tuple[str, Callable[[list[str]], int]]


def commands() -> dict[str, Command]:
    """Every sub-command by name (groups in :data:`GROUPS` order)."""
    out: dict[str, Command] = {}
    for group in GROUPS:
        module = importlib.import_module(f"eventradar.{group}")
        for name, cmd in module.COMMANDS.items():
            if name in out:
                raise RuntimeError(f"eventradar.{group}: command {name!r} is defined twice")
            out[name] = cmd
    return out


def main(argv: Sequence[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv[:1] in (["--version"], ["-V"]):
        from eventradar import __version__

        print(f"eventradar {__version__}")
        return 0
    table = commands()
    if not argv or argv[0] in ("-h", "--help"):
        print("usage: eventradar [--version] <command> [options]\n\ncommands:")
        for name, (help_text, _) in table.items():
            print(f"  {name:<16} {help_text}")
        return 0 if argv else 2
    name, rest = argv[0], argv[1:]
    if name not in table:
        print(f"eventradar: unknown command {name!r} (valid: {', '.join(table)})",
              file=sys.stderr)  # fmt: skip
        return 2
    return run_command(name, table[name][1], rest)


def run_command(name: str, fn: Callable[[list[str]], int], argv: list[str]) -> int:
    """``fn(argv)``; a Ctrl-C ends it with one line on stderr (what was kept, when the
    command follows :mod:`er_core.outputs`) and exit code 130, not a traceback."""
    import signal

    from er_core.outputs import Interrupted

    # a process started in the background by a non-interactive shell inherits SIGINT
    # ignored, and Python then never raises KeyboardInterrupt: Ctrl-C (or a SIGINT sent to
    # the job) must still stop the command the same way
    if signal.getsignal(signal.SIGINT) is signal.SIG_IGN:
        signal.signal(signal.SIGINT, signal.default_int_handler)
    try:
        return fn(argv)
    except Interrupted as exc:
        print(f"eventradar {name}: {exc}", file=sys.stderr)
    except KeyboardInterrupt:
        print(f"eventradar {name}: interrupted (Ctrl-C)", file=sys.stderr)
    return 130


if __name__ == "__main__":
    sys.exit(main())
