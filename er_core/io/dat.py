"""Prophesee DAT files (CD events): read in bounded chunks, write atomically.

Layout::

    % Data file containing CD events      text header lines, each "% key value\\n"
    % Version 2
    % Width 1280                          (or "% geometry 1280x720"; optional: old files
    % Height 720                           such as N-CARS have no geometry)
    % T0 960                              optional (faery): time origin [us] added to t
    <type u8> <size u8>                   0x0C EventCD or 0x00 Event2d; size 8
    <t u32 LE> <w u32 LE> ...             8-byte records: t [us]; x = w bits 0..13,
                                          y = bits 14..27, p = bits 28..31

Design notes. The timestamp is a 32-bit count of microseconds, so a DAT file spans at most
2^32 - 1 us (71.6 min). The format defines no wrap-around, and peers disagree on what a
decrease means (faery clamps it to the previous time, expelliarmus passes it through), so a
decreasing timestamp here is **an error**, never an implicit wrap: a silently re-based
timeline would be a wrong result. For the same reason the writer refuses timestamps beyond
2^32 - 1 us instead of truncating them. faery stores times relative to a ``% T0`` header
line (its first timestamp); the reader adds T0 back, the writer writes absolute times.
Records are read in blocks of ``chunk_events`` (8 bytes each) with plain reads; the file size
is checked against the record size before the first chunk, so a truncated file fails at
open, not after most of it has been consumed.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from er_core.events import EVENTS_DTYPE, validate_events
from er_core.io.stream import CHUNK_EVENTS, EventStream, format_error, rename_new

EVENT_TYPES = {0x00: "Event2d", 0x0C: "EventCD"}
"""DAT event types that carry CD events (0x0E EventExtTrigger and others are refused)."""
RECORD_BYTES = 8
T_MAX_US = (1 << 32) - 1
COORD_MAX = (1 << 14) - 1
_MAX_HEADER_BYTES = 1 << 16
_RECORD = np.dtype([("t", "<u4"), ("w", "<u4")])


def sniff(path: str | Path) -> bool:
    """Whether ``path`` looks like a DAT file: a ``% `` header that is not an EVT (.raw) one,
    followed by a CD event type and an 8-byte event size."""
    try:
        with open(path, "rb") as f:
            header, _, start = _read_header(f, path)
            if "evt" in header or "format" in header:
                return False
            return _type_and_size(f, path, start) is not None
    except (OSError, ValueError):
        return False


def open_dat(path: str | Path, *, chunk_events: int = CHUNK_EVENTS) -> EventStream:
    """Open a DAT file as a stream of ``EVENTS_DTYPE`` chunks of at most ``chunk_events``.

    Raises:
        ValueError: ``chunk_events`` is not positive.
        RecordingError: not a DAT file, a corrupted header, an event type other than CD,
            a truncated record, coordinates outside the header's geometry, a polarity
            other than 0/1, or a decreasing timestamp (DAT timestamps do not wrap, see the
            module notes). The message names the file and the byte offset.
    """
    if chunk_events < 1:
        raise ValueError(f"{chunk_events=} must be >= 1")
    path = Path(path)
    f = open(path, "rb")  # noqa: SIM115 - the stream owns it and closes it
    try:
        header, (width, height), start = _read_header(f, path)
        t0_us = _t0(header, path, start)
        _type_and_size(f, path, start, strict=True)
        first = start + 2
        n_bytes = os.fstat(f.fileno()).st_size - first
        if n_bytes % RECORD_BYTES:
            last = first + n_bytes - n_bytes % RECORD_BYTES
            raise format_error(
                path, last, f"truncated record: {n_bytes % RECORD_BYTES} of {RECORD_BYTES} bytes"
            )
    except BaseException:
        f.close()
        raise
    n = n_bytes // RECORD_BYTES
    chunks = _chunks(f, path, first, n, chunk_events, (width, height), t0_us)

    def close() -> None:
        chunks.close()
        f.close()

    return EventStream(path, "dat", width, height, header, chunks, on_close=close)


def write_dat(path: str | Path, events: np.ndarray, *, width: int, height: int) -> None:
    """Write ``events`` (EVENTS_DTYPE, sorted) as a DAT file of EventCD records.

    The file is written under a temporary sibling name and renamed into place.

    Raises:
        FileExistsError: ``path`` exists (never overwritten).
        ValueError: bad geometry (1..16384 px), events that fail ``validate_events``
            against it, or a timestamp outside 0..2^32-1 us (the message names it).
    """
    path = Path(path)
    for name, v in (("width", width), ("height", height)):
        if not isinstance(v, int | np.integer) or not 1 <= v <= COORD_MAX + 1:
            raise ValueError(f"{name}={v!r} must be an integer in 1..{COORD_MAX + 1} [px]")
    validate_events(events, int(width), int(height), name=str(path))
    if events.size and (events["t"][0] < 0 or events["t"][-1] > T_MAX_US):
        bad = events["t"][(events["t"] < 0) | (events["t"] > T_MAX_US)][0]
        raise ValueError(f"{path}: timestamp t={int(bad)} [us] outside the DAT range 0..{T_MAX_US}")
    if path.exists():
        raise FileExistsError(f"{path}: already exists; event files are never overwritten")
    header = (
        "% Data file containing CD events\n% Version 2\n"
        f"% Width {width}\n% Height {height}\n% geometry {width}x{height}\n"
    ).encode("ascii") + bytes([0x0C, RECORD_BYTES])
    tmp = path.with_name(f".{path.name}.tmp-{os.getpid()}")
    try:
        with open(tmp, "wb") as f:
            f.write(header)
            for i in range(0, events.size, CHUNK_EVENTS):
                f.write(pack_records(events[i : i + CHUNK_EVENTS]).tobytes())
        rename_new(tmp, path)
    finally:
        with contextlib.suppress(FileNotFoundError):
            tmp.unlink()


def pack_records(events: np.ndarray) -> np.ndarray:
    """(n,) EVENTS_DTYPE -> (n,) DAT records (``t`` u32, ``w`` u32 = x | y << 14 | p << 28)."""
    out = np.empty(events.size, _RECORD)
    out["t"] = events["t"]
    out["w"] = (
        events["x"].astype(np.uint32)
        | (events["y"].astype(np.uint32) << 14)
        | (events["p"].astype(np.uint32) << 28)
    )
    return out


def unpack_records(records: np.ndarray) -> np.ndarray:
    """(n,) DAT records -> (n,) EVENTS_DTYPE (no validation)."""
    out = np.empty(records.size, EVENTS_DTYPE)
    w = records["w"]
    out["t"] = records["t"]
    out["x"] = w & COORD_MAX
    out["y"] = (w >> 14) & COORD_MAX
    out["p"] = w >> 28
    return out


# --------------------------------------------------------------------------- helpers
def _read_header(f: BinaryIO, path: str | Path) -> tuple[dict, tuple[int | None, int | None], int]:
    """Parse the ``% `` lines; return (key -> value, (width, height), offset of the type byte)."""
    header: dict[str, str] = {}
    offset = 0
    while True:
        f.seek(offset)
        if f.read(1) != b"%":
            break
        f.seek(offset)
        line = f.readline(_MAX_HEADER_BYTES)
        if not line.endswith(b"\n"):
            raise format_error(path, offset, "header line without an end of line")
        try:
            text = line.decode("ascii").rstrip("\r\n")
        except UnicodeDecodeError:
            raise format_error(path, offset, "header line is not ASCII text") from None
        if not text.startswith("% ") and text != "%":
            raise format_error(path, offset, f"header line {text[:40]!r} does not start with '% '")
        key, _, value = text[2:].partition(" ")
        header.setdefault(key, value.strip())
        offset += len(line)
        if offset > _MAX_HEADER_BYTES:
            raise format_error(path, offset, f"header longer than {_MAX_HEADER_BYTES} bytes")
        if key == "end":
            break
    if not header:
        raise format_error(path, 0, "not a DAT file: no '% ' header")
    return header, _geometry(header, path, offset), offset


def _geometry(header: dict, path: str | Path, offset: int) -> tuple[int | None, int | None]:
    def size(key: str, text: str) -> int:
        if not text.isdigit() or not 1 <= int(text) <= COORD_MAX + 1:
            raise format_error(path, offset, f"header: {key} {text!r} is not a size in px")
        return int(text)

    wh = [size(k, header[k]) if k in header else None for k in ("Width", "Height")]
    if "geometry" in header:
        w, _, h = header["geometry"].partition("x")
        g = [size("geometry", w), size("geometry", h)]
        if wh != [None, None] and wh != g:
            raise format_error(path, offset, f"header: geometry {g} disagrees with Width/Height")
        wh = g
    if (wh[0] is None) != (wh[1] is None):
        raise format_error(path, offset, "header: Width and Height must come together")
    return wh[0], wh[1]


def _t0(header: dict, path: str | Path, offset: int) -> int:
    text = header.get("T0", "0")
    if not text.isdigit():
        raise format_error(path, offset, f"header: T0 {text!r} is not a time in us")
    return int(text)


def _type_and_size(f: BinaryIO, path: str | Path, start: int, strict: bool = False):
    f.seek(start)
    ts = f.read(2)
    if len(ts) == 2 and ts[0] in EVENT_TYPES and ts[1] == RECORD_BYTES:
        return ts[0], ts[1]
    if not strict:
        return None
    if len(ts) < 2:
        raise format_error(path, start, "truncated: no event type and size after the header")
    if ts[0] not in EVENT_TYPES:
        known = ", ".join(f"0x{k:02X} {v}" for k, v in EVENT_TYPES.items())
        raise format_error(path, start, f"event type 0x{ts[0]:02X} is not CD events ({known})")
    raise format_error(path, start + 1, f"event size {ts[1]} is not {RECORD_BYTES}")


def _chunks(
    f: BinaryIO,
    path: Path,
    first: int,
    n: int,
    chunk_events: int,
    geometry: tuple[int | None, int | None],
    t0_us: int,
) -> Iterator[np.ndarray]:
    width, height = geometry
    t_prev = 0
    try:
        for i0 in range(0, n, chunk_events):
            f.seek(first + i0 * RECORD_BYTES)
            k = min(chunk_events, n - i0)
            buf = f.read(k * RECORD_BYTES)
            if len(buf) != k * RECORD_BYTES:
                raise format_error(path, first + i0 * RECORD_BYTES + len(buf), "file shrank")
            ev = unpack_records(np.frombuffer(buf, _RECORD))
            _check(ev, path, first + i0 * RECORD_BYTES, t_prev, width, height)
            t_prev = int(ev["t"][-1])
            ev["t"] += t0_us
            yield ev
    finally:
        f.close()


def _check(ev, path, offset, t_prev, width, height) -> None:
    t = ev["t"]
    bad = []
    dec = np.flatnonzero(np.diff(t, prepend=t_prev) < 0)
    if dec.size:
        i = int(dec[0])
        before = t_prev if i == 0 else int(t[i - 1])
        bad.append((i, f"timestamp {int(t[i])} us < previous {before} us (DAT does not wrap)"))
    pol = np.flatnonzero(ev["p"] > 1)
    if pol.size:
        bad.append((int(pol[0]), f"polarity {int(ev['p'][pol[0]])} is not 0/1"))
    for c, limit in (("x", width), ("y", height)):
        out = np.flatnonzero(ev[c] >= limit) if limit is not None else ()
        if len(out):
            i = int(out[0])
            bad.append((i, f"{c}={int(ev[c][i])} outside the header geometry {width}x{height}"))
    if bad:
        i, what = min(bad)
        raise format_error(path, offset + i * RECORD_BYTES, what)
