"""Text event files (CSV / TXT): one event ``t,x,y,p`` per line, read in bounded chunks.

Format accepted::

    # comment lines (first non-blank character '#') and blank lines anywhere
    t,x,y,p                  optional header line before the first event, naming the
                             columns in this order (t | t_us | ts | timestamp, x, y,
                             p | pol | polarity | on; any case)
    12,640,360,1             fields separated by one comma or by whitespace
    15 641 360 0

- ``t`` is integer microseconds, or seconds with a decimal point (RPG / ECD ``events.txt``)
  converted exactly to microseconds, rounding half up on the 7th decimal. The unit is set by
  the first event line and holds for the whole file (in seconds every ``t`` has a point).
- ``p`` is 1 (ON) or the file's OFF value: 0, or -1 (mapped to 0). A file that uses both
  0 and -1 is refused, since one of them would then mean something else.
- Timestamps must not decrease; ``x`` and ``y`` must fit ``uint16``.

Design notes. Lines are parsed one by one in Python (about 1 M lines/s): text is an interchange
format for small files, and a per-line parser can name the exact line and its byte offset
for every error. Reading is in blocks of 1 MiB with lines capped at 4 KiB, so a binary file
mislabelled as text fails quickly with bounded memory instead of being buffered whole. The
first chunk is parsed when the file is opened, so a file that is not text fails at
``open_text``.
"""

from __future__ import annotations

import contextlib
import itertools
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from er_core.events import EVENTS_DTYPE, validate_events
from er_core.io.stream import CHUNK_EVENTS, EventStream, format_error, rename_new

COLUMN_NAMES = (
    ("t", "t_us", "ts", "timestamp"),
    ("x",),
    ("y",),
    ("p", "pol", "polarity", "on"),
)
"""Accepted header names of the four columns, in the required order."""
MAX_LINE_BYTES = 4096
_BLOCK_BYTES = 1 << 20
_U16 = 0xFFFF
_I64 = np.iinfo(np.int64)


def open_text(path: str | Path, *, chunk_events: int = CHUNK_EVENTS) -> EventStream:
    """Open a text event file as a stream of ``EVENTS_DTYPE`` chunks of at most ``chunk_events``.

    ``stream.header`` holds ``columns`` (the header line's names, or None) and ``t_unit``
    (``"us"`` or ``"s"``, None for a file without events).

    Raises:
        ValueError: ``chunk_events`` is not positive.
        RecordingError: a malformed line (wrong field count, a non-integer, a polarity other
            than 0/1/-1, a coordinate outside uint16, a decreasing timestamp, an over-long
            line). The message reads ``<path>: byte <offset>: line <N>: ...``.
    """
    if chunk_events < 1:
        raise ValueError(f"{chunk_events=} must be >= 1")
    path = Path(path)
    f = open(path, "rb")  # noqa: SIM115 - the stream owns it and closes it
    header: dict = {"columns": None, "t_unit": None}
    gen = _chunks(f, path, chunk_events, header)
    try:
        first = next(gen, None)
    except BaseException:
        gen.close()
        raise
    chunks = itertools.chain([] if first is None else [first], gen)

    def close() -> None:
        gen.close()
        f.close()

    return EventStream(path, "text", None, None, header, chunks, on_close=close)


def write_text(path: str | Path, events: np.ndarray) -> None:
    """Write ``events`` (EVENTS_DTYPE, sorted) as ``t,x,y,p`` lines (t in integer us) under
    a ``t,x,y,p`` header, via a temporary sibling file renamed into place.

    Raises:
        FileExistsError: ``path`` exists (never overwritten).
        ValueError: events that fail ``validate_events``.
    """
    path = Path(path)
    validate_events(events, name=str(path))
    if path.exists():
        raise FileExistsError(f"{path}: already exists; event files are never overwritten")
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(b"t,x,y,p\n")
            for i in range(0, events.size, CHUNK_EVENTS):
                ev = events[i : i + CHUNK_EVENTS]
                cols = np.column_stack([ev[c].astype(np.int64) for c in ("t", "x", "y", "p")])
                np.savetxt(f, cols, fmt="%d", delimiter=",")
        rename_new(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


# --------------------------------------------------------------------------- helpers
def _lines(f: BinaryIO, path: Path) -> Iterator[tuple[int, int, bytes]]:
    """(line number from 1, byte offset, line without its end of line), in bounded memory."""
    offset, number, carry = 0, 0, b""
    while True:
        block = f.read(_BLOCK_BYTES)
        data = carry + block
        lines = data.split(b"\n")
        carry = lines.pop() if block else b""
        if not block and lines[-1] == b"":
            lines.pop()  # the file ends with an end of line (or is empty)
        for line in lines:
            number += 1
            if len(line) > MAX_LINE_BYTES:
                raise format_error(path, offset, f"line {number}: longer than {MAX_LINE_BYTES} B")
            yield number, offset, line
            offset += len(line) + 1
        if len(carry) > MAX_LINE_BYTES:
            raise format_error(path, offset, f"line {number + 1}: longer than {MAX_LINE_BYTES} B")
        if not block:
            return


def _chunks(f: BinaryIO, path: Path, chunk_events: int, header: dict) -> Iterator[np.ndarray]:
    rows: list[tuple[int, int, int, int]] = []
    t_prev = _I64.min
    off_value: int | None = None
    seen_event = False
    try:
        for number, offset, raw in _lines(f, path):
            s = raw.strip()
            if not s or s.startswith(b"#"):
                continue

            def bad(what: str, number=number, offset=offset):
                return format_error(path, offset, f"line {number}: {what}")

            fields = [v.strip() for v in s.split(b",")] if b"," in s else s.split()
            if len(fields) != 4:
                raise bad(f"expected 4 fields t,x,y,p, got {len(fields)}")
            if not seen_event and header["columns"] is None and _is_header(fields):
                header["columns"] = _header_names(fields, bad)
                continue
            seen_event = True
            if header["t_unit"] is None:
                header["t_unit"] = "s" if b"." in fields[0] else "us"
            t = _seconds_to_us(fields[0], bad) if header["t_unit"] == "s" else _int(fields[0], bad)
            x, y, p = (_int(v, bad) for v in fields[1:])
            if not _I64.min <= t <= _I64.max:
                raise bad(f"timestamp {t} us outside int64")
            if t < t_prev:
                raise bad(f"timestamp {t} us < previous {t_prev} us (time must not decrease)")
            for name, v in (("x", x), ("y", y)):
                if not 0 <= v <= _U16:
                    raise bad(f"{name}={v} outside 0..{_U16}")
            if p not in (0, 1, -1):
                raise bad(f"polarity {p} is not 0/1 (or -1/1)")
            if p != 1:
                if off_value is None:
                    off_value = p
                elif p != off_value:
                    raise bad(f"polarity {p} but OFF was {off_value} earlier in the file")
                p = 0
            t_prev = t
            rows.append((t, x, y, p))
            if len(rows) == chunk_events:
                yield np.array(rows, EVENTS_DTYPE)
                rows = []
        if rows:
            yield np.array(rows, EVENTS_DTYPE)
    finally:
        f.close()


def _is_header(fields: list[bytes]) -> bool:
    return not fields[0][:1].isdigit() and fields[0][:1] not in (b"-", b"+", b".")


def _header_names(fields: list[bytes], bad) -> list[str]:
    try:
        names = [v.decode("ascii") for v in fields]
    except UnicodeDecodeError:
        raise bad("header line is not ASCII text") from None
    for name, allowed in zip(names, COLUMN_NAMES, strict=True):
        if name.lower() not in allowed:
            raise bad(f"header {names} must name the columns t,x,y,p in this order")
    return names


def _int(v: bytes, bad) -> int:
    digits = v[1:] if v[:1] in (b"-", b"+") else v
    if not digits.isdigit():
        raise bad(f"{v[:40]!r} is not an integer")
    return int(v)


def _seconds_to_us(v: bytes, bad) -> int:
    whole, dot, frac = v.partition(b".")
    if not dot or not (whole or frac) or not (whole or b"0").isdigit():
        raise bad(f"timestamp {v[:40]!r} is not a decimal number of seconds")
    if frac and not frac.isdigit():
        raise bad(f"timestamp {v[:40]!r} is not a decimal number of seconds")
    us = int(whole or b"0") * 1_000_000 + int((frac + b"000000")[:6])
    return us + (len(frac) > 6 and frac[6:7] >= b"5")
