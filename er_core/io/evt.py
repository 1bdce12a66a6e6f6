"""Prophesee RAW files: EVT 2.0, EVT 2.1 and EVT 3.0 readers, EVT 2.0 and EVT 3.0 writers.

Design notes. A RAW file is a ``% key value`` text header followed by little-endian words
(``research/events_sim_formats.md`` 3.4). :func:`open_evt` reads the data in blocks of
``block_bytes`` and feeds them to an :class:`EvtDecoder`, which runs a compiled, stateful
kernel per block; the decoder state (time high, loop count, low, y, vector base x and
polarity, last event time) lives in a small int64 array carried from block to block, and a
word split across a block boundary is carried as bytes into the next block. The same
decoder reads the EVT payloads of ROS 2 event messages (:mod:`er_core.io.rosbag`), one
message after the other. The kernel stops when the chunk could not hold the next word's
events, so no chunk exceeds ``chunk_events``. The plain-numpy functions ``_ref_*`` decode a
whole buffer with forward fills instead of a loop: an independent implementation the tests
compare bit for bit against the kernels, errors included.

Decoding rules (those of OpenEB's standalone decoder):

* Words before the first TIME_HIGH are **dropped** (they have no time base); the first
  TIME_HIGH starts the time at ``high << 12`` (EVT 3.0) or ``high << 6`` (EVT 2.x), raw
  sensor time with no offset removed.
* EVT 3.0 time is 24 bits: a TIME_HIGH at least 2048 steps below the previous one is a wrap
  (loop += 1, ``t = loops << 24 | high << 12 | low``); a smaller decrease is an error. The
  last TIME_LOW wins (a real sensor steps TIME_LOW back with no event in between).
* EVT 2.x TIME_HIGH (28 bits) wraps the same way (a decrease of at least 2^27 steps).
* An event earlier than the one before it, an undefined word type, a coordinate outside
  the header geometry or a truncated final word raise
  :class:`~er_core.io.recording.RecordingError` naming the file and byte offset.
* EXT_TRIGGER, IMU, OTHERS and CONTINUED words are skipped (one word each).

EVT 2.1 reads the IMX636 ``endianness=legacy`` layout (bytes 0-3 the header half, 4-7 the
validity mask) when the header says so or gives no ``% format`` line, and the plain
little-endian 64-bit layout (GenX320) for ``% format EVT21`` without ``endianness=legacy``.

The writers emit a TIME_HIGH for every time-high step from 0 up to the last event (so a
reader starting from the first TIME_HIGH recovers absolute time, across any gap), a
TIME_LOW after each TIME_HIGH or change, ADDR_Y on change, and for EVT 3.0 VECT_BASE_X +
VECT_12/VECT_8 for runs of events of one time, row and polarity with increasing x, ADDR_X
otherwise. They keep the input order exactly, so ``read(write(ev)) == ev``.
"""

from __future__ import annotations

import contextlib
import os
from collections.abc import Iterator
from pathlib import Path
from typing import IO, Any

import numba
import numpy as np

from er_core.events import EVENTS_DTYPE, validate_events
from er_core.io.stream import CHUNK_EVENTS, BadBytes, EventStream, format_error, rename_new

BLOCK_BYTES = 16 << 20
"""Bytes read from the file per decoder call."""

MAX_HEADER_BYTES = 1 << 20
"""A text header longer than this is not a RAW header."""

FORMATS = ("evt3", "evt2", "evt21")

# Geometry of old headers that name only the plugin [px] (research note 3.3 item 4).
_PLUGIN_GEOMETRY = (("gen3", (640, 480)), ("gen41", (1280, 720)), ("imx636", (1280, 720)))
_NO_LIMIT = 1 << 16  # geometry bound when the header gives none (11-bit fields fit)

# Error codes returned by the kernels; the smallest code wins at the same word.
_ERR_UNKNOWN, _ERR_HIGH_BACK, _ERR_TIME_BACK, _ERR_GEOMETRY = 1, 2, 3, 4
_VALID3 = np.zeros(16, bool)
_VALID3[[0x0, 0x2, 0x3, 0x4, 0x5, 0x6, 0x7, 0x8, 0xA, 0xD, 0xE, 0xF]] = True
_VALID2 = np.zeros(16, bool)
_VALID2[[0x0, 0x1, 0x8, 0xA, 0xD, 0xE, 0xF]] = True
_VALID21 = np.zeros(16, bool)
_VALID21[[0x0, 0x1, 0x8, 0xA, 0xE, 0xF]] = True


# --------------------------------------------------------------------------- header
def read_header(f: IO[bytes] | str | Path) -> tuple[dict[str, Any], int]:
    """The ``% key value`` header of a RAW file and the byte offset where the data starts.

    Args:
        f: a binary file (read from its start) or a path.

    Returns:
        ``(header, data_offset)``. ``header`` holds every line's key and value as text, plus
        ``"evt_format"``: ``evt3``/``evt2``/``evt21``, ``"format_options"`` (the
        ``;key=value`` parts of ``% format``) and ``"width"``/``"height"`` [px] (None when
        neither ``% format``, ``% geometry`` nor a known ``plugin_name`` gives them).

    Raises:
        RecordingError: no header, or a header naming no EVT format ("byte" + offset).
    """
    if isinstance(f, (str, Path)):
        with open(f, "rb") as fh:
            return read_header(fh)
    name = getattr(f, "name", "<stream>")
    f.seek(0)
    lines: dict[str, str] = {}
    offset = 0
    while True:
        line = f.readline(MAX_HEADER_BYTES)
        if not line.startswith(b"% ") or offset + len(line) > MAX_HEADER_BYTES:
            break
        offset += len(line)
        text = line[2:].decode("latin-1").strip()
        if text == "end":
            break
        key, _, value = text.partition(" ")
        if key:
            lines[key] = value.strip()
    header: dict[str, Any] = dict(lines)
    fmt, options = _format_of(lines)
    if fmt is None:
        raise format_error(name, offset, "header names no EVT format (no '% evt' or '% format')")
    header["evt_format"], header["format_options"] = fmt, options
    header["width"], header["height"] = _geometry_of(lines, options)
    return header, offset


def _format_of(lines: dict[str, str]) -> tuple[str | None, dict[str, str]]:
    parts = lines.get("format", "").split(";")
    options = dict(p.partition("=")[::2] for p in parts[1:] if "=" in p)
    by_name = {"EVT3": "evt3", "EVT2": "evt2", "EVT21": "evt21"}
    by_version = {"3.0": "evt3", "2.0": "evt2", "2.1": "evt21"}
    fmt = by_name.get(parts[0].strip().upper()) or by_version.get(lines.get("evt", "").strip())
    return fmt, options


def _geometry_of(lines: dict[str, str], options: dict[str, str]) -> tuple[int | None, int | None]:
    with contextlib.suppress(KeyError, ValueError):
        return int(options["width"]), int(options["height"])
    with contextlib.suppress(KeyError, ValueError):
        w, h = lines["geometry"].lower().split("x")
        return int(w), int(h)
    plugin = lines.get("plugin_name", "").lower()
    for key, (w, h) in _PLUGIN_GEOMETRY:
        if key in plugin:
            return w, h
    return None, None


def sniff(path: str | Path) -> str | None:
    """``"evt3"``, ``"evt2"`` or ``"evt21"`` from a RAW file's header; None if not RAW."""
    try:
        with open(path, "rb") as f:
            if f.read(1) != b"%":
                return None
            return read_header(f)[0]["evt_format"]
    except (OSError, ValueError):
        return None


# --------------------------------------------------------------------------- kernels
# state: 0 started, 1 loops, 2 high, 3 low, 4 y, 5 base_x, 6 polarity, 7 last event t
_STATE_SIZE = 8


def _new_state() -> np.ndarray:
    state = np.zeros(_STATE_SIZE, np.int64)
    state[7] = -1
    return state


@numba.njit(cache=True, nogil=True)
def _evt3_kernel(words, i, state, out_t, out_x, out_y, out_p, n, width, height):
    """Decode EVT 3.0 words from ``i`` into the outputs from ``n``.

    Returns ``(i, n, err, err_i)``: the next word, the fill, an error code (0 = none) and the
    word it names. Stops early when the outputs could not hold a VECT_12.
    """
    started, loops, high, low = state[0], state[1], state[2], state[3]
    y, base_x, pol, last_t = state[4], state[5], state[6], state[7]
    cap = out_t.shape[0]
    err = 0
    nw = words.shape[0]
    while i < nw and n + 12 <= cap:
        w = np.int64(words[i])
        kind = w >> 12
        if kind == 0x8:  # TIME_HIGH
            new = w & 0xFFF
            if started:
                if high >= new + 2048:
                    loops += 1
                elif new < high:
                    err = 2
                    break
            high = new
            started = 1
        elif kind == 0x1 or kind == 0x9 or kind == 0xB or kind == 0xC:
            err = 1
            break
        elif not started:
            pass
        elif kind == 0x6:  # TIME_LOW
            low = w & 0xFFF
        elif kind == 0x0:  # ADDR_Y
            y = w & 0x7FF
        elif kind == 0x2:  # ADDR_X: one event
            t = (loops << 24) | (high << 12) | low
            x = w & 0x7FF
            if t < last_t:
                err = 3
                break
            if x >= width or y >= height:
                err = 4
                break
            out_t[n] = t
            out_x[n] = x
            out_y[n] = y
            out_p[n] = (w >> 11) & 1
            n += 1
            last_t = t
        elif kind == 0x3:  # VECT_BASE_X
            base_x = w & 0x7FF
            pol = (w >> 11) & 1
        elif kind == 0x4 or kind == 0x5:  # VECT_12 / VECT_8
            bits = 12 if kind == 0x4 else 8
            mask = w & ((1 << bits) - 1)
            if mask != 0:
                t = (loops << 24) | (high << 12) | low
                top = bits - 1
                while (mask >> top) & 1 == 0:
                    top -= 1
                if t < last_t:
                    err = 3
                    break
                if base_x + top >= width or y >= height:
                    err = 4
                    break
                for b in range(bits):
                    if (mask >> b) & 1:
                        out_t[n] = t
                        out_x[n] = base_x + b
                        out_y[n] = y
                        out_p[n] = pol
                        n += 1
                last_t = t
            base_x += bits
        i += 1
    state[0], state[1], state[2], state[3] = started, loops, high, low
    state[4], state[5], state[6], state[7] = y, base_x, pol, last_t
    return i, n, err, i


@numba.njit(cache=True, nogil=True, inline="always")
def _evt2_time_high(w, started, high, loops):  # pragma: no cover
    """An EVT 2.0/2.1 TIME_HIGH word: (time high, loops, error 2 if it stepped back without
    a wrap, else 0). A fall by 2^27 steps or more is the 28-bit counter's wrap."""
    new = w & 0xFFFFFFF
    if started:
        if high >= new + (1 << 27):
            loops += 1
        elif new < high:
            return high, loops, 2
    return new, loops, 0


@numba.njit(cache=True, nogil=True)
def _evt2_kernel(words, i, state, out_t, out_x, out_y, out_p, n, width, height):
    """EVT 2.0 (32-bit words); same contract as :func:`_evt3_kernel`."""
    started, loops, high, last_t = state[0], state[1], state[2], state[7]
    cap = out_t.shape[0]
    err = 0
    nw = words.shape[0]
    while i < nw and n < cap:
        w = np.int64(words[i])
        kind = w >> 28
        if kind == 0x0 or kind == 0x1:
            if started:
                t = (loops << 34) | (high << 6) | ((w >> 22) & 0x3F)
                x = (w >> 11) & 0x7FF
                y = w & 0x7FF
                if t < last_t:
                    err = 3
                    break
                if x >= width or y >= height:
                    err = 4
                    break
                out_t[n] = t
                out_x[n] = x
                out_y[n] = y
                out_p[n] = kind
                n += 1
                last_t = t
        elif kind == 0x8:
            high, loops, err = _evt2_time_high(w, started, high, loops)
            if err:
                break
            started = 1
        elif not (kind == 0xA or kind == 0xD or kind == 0xE or kind == 0xF):
            err = 1
            break
        i += 1
    state[0], state[1], state[2], state[7] = started, loops, high, last_t
    return i, n, err, i


@numba.njit(cache=True, nogil=True)
def _evt21_kernel(words, i, state, out_t, out_x, out_y, out_p, n, width, height):
    """EVT 2.1 (``words`` is (n, 2) uint32: header half, mask half); contract as above."""
    started, loops, high, last_t = state[0], state[1], state[2], state[7]
    cap = out_t.shape[0]
    err = 0
    nw = words.shape[0]
    while i < nw and n + 32 <= cap:
        w = np.int64(words[i, 0])
        mask = np.int64(words[i, 1])
        kind = w >> 28
        if kind == 0x0 or kind == 0x1:
            if started and mask != 0:
                t = (loops << 34) | (high << 6) | ((w >> 22) & 0x3F)
                xb = (w >> 11) & 0x7FF
                y = w & 0x7FF
                top = 31
                while (mask >> top) & 1 == 0:
                    top -= 1
                if t < last_t:
                    err = 3
                    break
                if xb + top >= width or y >= height:
                    err = 4
                    break
                for b in range(32):
                    if (mask >> b) & 1:
                        out_t[n] = t
                        out_x[n] = xb + b
                        out_y[n] = y
                        out_p[n] = kind
                        n += 1
                last_t = t
        elif kind == 0x8:
            high, loops, err = _evt2_time_high(w, started, high, loops)
            if err:
                break
            started = 1
        elif not (kind == 0xA or kind == 0xE or kind == 0xF):
            err = 1
            break
        i += 1
    state[0], state[1], state[2], state[7] = started, loops, high, last_t
    return i, n, err, i


_SPEC = {  # format -> (kernel, word bytes, most events per word)
    "evt3": (_evt3_kernel, 2, 12),
    "evt2": (_evt2_kernel, 4, 1),
    "evt21": (_evt21_kernel, 8, 32),
}


def _as_words(buf: bytes | bytearray | memoryview, fmt: str, legacy: bool) -> np.ndarray:
    size = _SPEC[fmt][1]
    count = len(buf) // size
    if fmt == "evt3":
        return np.frombuffer(buf, "<u2", count)
    if fmt == "evt2":
        return np.frombuffer(buf, "<u4", count)
    halves = np.frombuffer(buf, "<u4", 2 * count).reshape(count, 2)
    return halves if legacy else halves[:, ::-1]


def _error_text(fmt: str, err: int, word: int) -> str:
    if err == _ERR_UNKNOWN:
        kind = word >> (12 if fmt == "evt3" else 28)
        return f"undefined {fmt.upper()} word type 0x{kind:X} (word 0x{word:X})"
    if err == _ERR_HIGH_BACK:
        return "TIME_HIGH steps backwards (not a wrap)"
    if err == _ERR_TIME_BACK:
        return "event time goes backwards"
    return "event coordinate outside the header geometry"


def _legacy(header: dict[str, Any]) -> bool:
    options = header.get("format_options", {})
    return "format" not in header or options.get("endianness", "").lower() == "legacy"


# --------------------------------------------------------------------------- decoder
class EvtDecoder:
    """One EVT 2.0 / 2.1 / 3.0 word stream, fed in pieces of any size.

    The decoder state (time high, loop count, time low, row, vector base x and polarity,
    last event time) and a word split between two pieces carry over from one :meth:`feed`
    to the next, so a stream cut into file blocks or into ROS messages decodes exactly as
    if it were whole.

    Args:
        fmt: ``"evt3"``, ``"evt2"`` or ``"evt21"``.
        width, height: sensor geometry [px]; events outside it are an error (None: no
            bound beyond the word's bits).
        legacy: EVT 2.1 only: the IMX636 half-word order (see the module notes).
        chunk_events: most events per yielded chunk (at least 32).
        grow: yield nothing from :meth:`feed`; one buffer, doubled whenever it is full,
            returned whole by :meth:`finish`.
    """

    def __init__(
        self,
        fmt: str,
        width: int | None,
        height: int | None,
        *,
        legacy: bool = True,
        chunk_events: int = CHUNK_EVENTS,
        grow: bool = False,
    ):
        if fmt not in _SPEC:
            raise ValueError(f"{fmt=} is not one of {', '.join(_SPEC)}")
        self.fmt, self.legacy, self.grow = fmt, legacy, grow
        self.kernel, self.word_bytes, self.per_word = _SPEC[fmt]
        self.width = width or _NO_LIMIT
        self.height = height or _NO_LIMIT
        self.chunk_events = chunk_events
        self.state = _new_state()
        self.out, self.n = np.empty(chunk_events, EVENTS_DTYPE), 0
        self.carry = b""  # the bytes of a word not complete yet
        self.fed = 0  # bytes fed so far

    def feed(self, data: bytes) -> Iterator[np.ndarray]:
        """Decode ``data``; yield every chunk that fills up.

        Raises:
            BadBytes: an undefined word, time going backwards, an event outside the
                geometry (the offset counts from the first byte ever fed).
        """
        size = self.word_bytes
        buf = self.carry + data if self.carry else data
        pos = self.fed - len(self.carry)  # stream offset of buf[0]
        self.fed += len(data)
        words = _as_words(buf, self.fmt, self.legacy)
        i = 0
        while i < words.shape[0]:
            out = self.out
            i, self.n, err, err_i = self.kernel(
                words, i, self.state, out["t"], out["x"], out["y"], out["p"], self.n,
                self.width, self.height,
            )  # fmt: skip
            if err:
                word = int.from_bytes(buf[err_i * size : err_i * size + min(size, 4)], "little")
                raise BadBytes(pos + err_i * size, _error_text(self.fmt, err, word))
            if self.n + self.per_word > out.size and self.grow:
                self.out = np.empty(2 * out.size, EVENTS_DTYPE)
                self.out[: self.n] = out[: self.n]
            elif self.n + self.per_word > out.size:
                yield out[: self.n]
                self.out, self.n = np.empty(self.chunk_events, EVENTS_DTYPE), 0
        self.carry = bytes(buf[words.shape[0] * size :])

    def finish(self) -> np.ndarray:
        """The events not yielded yet (with ``grow``: all of them, without a copy).

        Raises:
            BadBytes: the stream ends inside a word.
        """
        if self.carry:
            what = f"truncated final word ({len(self.carry)} of {self.word_bytes} bytes)"
            raise BadBytes(self.fed - len(self.carry), what)
        if self.grow:
            self.out.resize(self.n, refcheck=False)  # owns its data, no view alive: no copy
            return self.out
        return self.out[: self.n].copy()


# --------------------------------------------------------------------------- reader
def open_evt(
    path: str | Path, *, chunk_events: int = CHUNK_EVENTS, block_bytes: int = BLOCK_BYTES
) -> EventStream:
    """Stream the CD events of a Prophesee RAW file (EVT 2.0, 2.1 or 3.0) in chunks.

    Args:
        path: the ``.raw`` file.
        chunk_events: most events per chunk (at least 32).
        block_bytes: bytes read from the file at a time.

    Returns:
        An :class:`EventStream` of ``EVENTS_DTYPE`` chunks in time order, raw sensor time
        [us]; ``width``/``height`` from the header (None if it gives none).

    Raises:
        RecordingError: not a RAW file, or bad data (the message names the byte offset).
        ValueError: ``chunk_events`` < 32 or ``block_bytes`` < 8.
    """
    if chunk_events < 32:
        raise ValueError(f"{chunk_events=} must be at least 32")
    if block_bytes < 8:
        raise ValueError(f"{block_bytes=} must be at least 8")
    return _open(Path(path), chunk_events, block_bytes, grow=False)


def _open(path: Path, chunk_events: int, block_bytes: int, *, grow: bool) -> EventStream:
    f = open(path, "rb")  # noqa: SIM115 - closed by the stream
    try:
        header, offset = read_header(f)
    except BaseException:
        f.close()
        raise
    f.seek(offset)
    fmt = header["evt_format"]
    chunks = _chunks(f, path, fmt, header, offset, chunk_events, block_bytes, grow)

    def close() -> None:
        chunks.close()
        f.close()

    return EventStream(path, fmt, header["width"], header["height"], header, chunks, close)


def _chunks(
    f: IO[bytes],
    path: Path,
    fmt: str,
    header: dict[str, Any],
    offset: int,
    chunk_events: int,
    block_bytes: int,
    grow: bool,
) -> Iterator[np.ndarray]:
    """Decoded chunks; with ``grow`` one chunk, the buffer doubled whenever it is full."""
    decoder = EvtDecoder(
        fmt, header["width"], header["height"], legacy=_legacy(header),
        chunk_events=chunk_events, grow=grow,
    )  # fmt: skip
    try:
        while block := f.read(block_bytes):
            yield from decoder.feed(block)
        last = decoder.finish()
    except BadBytes as e:
        raise format_error(path, offset + e.offset, e.what) from None
    if grow or last.size:
        yield last


def read_evt(path: str | Path) -> np.ndarray:
    """Every CD event of a RAW file (``EVENTS_DTYPE``); see :func:`open_evt`.

    Decodes into one buffer sized from the file (one event per word to start, doubled when
    full) instead of concatenating chunks, which would copy every event once more.
    """
    path = Path(path)
    with open(path, "rb") as f:
        header, offset = read_header(f)
    size = _SPEC[header["evt_format"]][1]
    guess = max(64, (path.stat().st_size - offset) // size + 32)
    with _open(path, guess, BLOCK_BYTES, grow=True) as stream:
        (events,) = stream.chunks  # read_all would copy it once more in np.concatenate
    return events


# --------------------------------------------------------------------------- numpy reference
def read_evt_reference(path: str | Path) -> np.ndarray:
    """Plain-numpy decoding of a whole RAW file: the reference for the compiled kernels."""
    path = Path(path)
    with open(path, "rb") as f:
        header, offset = read_header(f)
        f.seek(offset)
        buf = f.read()
    fmt = header["evt_format"]
    size = _SPEC[fmt][1]
    width = header["width"] or _NO_LIMIT
    height = header["height"] or _NO_LIMIT
    words = _as_words(buf, fmt, _legacy(header))
    ref = {"evt3": _ref_evt3, "evt2": _ref_evt2, "evt21": _ref_evt21}[fmt]
    events, err, err_i = ref(words, width, height)
    if err:
        word = int.from_bytes(buf[err_i * size : err_i * size + min(size, 4)], "little")
        raise format_error(path, offset + err_i * size, _error_text(fmt, err, word))
    if len(buf) % size:
        used = len(buf) - len(buf) % size
        raise format_error(
            path, offset + used, f"truncated final word ({len(buf) % size} of {size} bytes)"
        )
    return events


def _ffill(mask: np.ndarray) -> np.ndarray:
    """Index of the last True at or before each position, -1 before the first."""
    return np.maximum.accumulate(np.where(mask, np.arange(mask.size), -1))


def _first_error(errors: list[tuple[int, int]]) -> tuple[int, int]:
    """(code, word) of the earliest error, the smallest code at one word."""
    if not errors:
        return 0, 0
    word, code = min((w, c) for c, w in errors)
    return code, word


def _time_high(high: np.ndarray, wrap_steps: int) -> tuple[np.ndarray, np.ndarray]:
    """Loop counts per TIME_HIGH word and the mask of non-wrap decreases."""
    prev = np.r_[high[:1], high[:-1]]
    wrap = prev >= high + wrap_steps
    back = (high < prev) & ~wrap
    return np.cumsum(wrap), back


def _check_events(t, x, y, word, width, height, errors) -> None:
    back = np.flatnonzero(t[1:] < t[:-1])
    if back.size:
        errors.append((_ERR_TIME_BACK, int(word[back[0] + 1])))
    outside = np.flatnonzero((x >= width) | (y >= height))
    if outside.size:
        errors.append((_ERR_GEOMETRY, int(word[outside[0]])))


def _pack(t, x, y, p, errors) -> tuple[np.ndarray, int, int]:
    code, word = _first_error(errors)
    if code:
        return np.zeros(0, EVENTS_DTYPE), code, word
    events = np.empty(t.size, EVENTS_DTYPE)
    events["t"], events["x"], events["y"], events["p"] = t, x, y, p
    return events, 0, 0


def _ref_evt3(words: np.ndarray, width: int, height: int) -> tuple[np.ndarray, int, int]:
    kind = (words >> 12).astype(np.int64)
    val = (words & 0xFFF).astype(np.int64)
    errors: list[tuple[int, int]] = []
    bad = np.flatnonzero(~_VALID3[kind])
    if bad.size:
        errors.append((_ERR_UNKNOWN, int(bad[0])))
    th = np.flatnonzero(kind == 0x8)
    if th.size == 0:
        return _pack(*(np.zeros(0, np.int64),) * 4, errors)
    started = np.arange(words.size) >= th[0]
    loops, back = _time_high(val[th], 2048)
    if back.any():
        errors.append((_ERR_HIGH_BACK, int(th[np.argmax(back)])))
    high_t = (loops << 24) | (val[th] << 12)
    high_at = high_t[np.maximum(np.cumsum(kind == 0x8) - 1, 0)]

    def state(mask: np.ndarray, value: np.ndarray) -> np.ndarray:
        last = _ffill(mask & started)
        return np.where(last >= 0, value[np.maximum(last, 0)], 0)

    time = high_at | state(kind == 0x6, val)
    row = state(kind == 0x0, val & 0x7FF)
    is_base = kind == 0x3
    incr = np.where(started & (kind == 0x4), 12, np.where(started & (kind == 0x5), 8, 0))
    done = np.cumsum(incr) - incr  # increments before each word
    last_base = _ffill(is_base & started)
    lb = np.maximum(last_base, 0)
    base = np.where(last_base >= 0, (val[lb] & 0x7FF) - done[lb], 0) + done
    pol = np.where(last_base >= 0, (val[lb] >> 11) & 1, 0)

    vec = np.flatnonzero(started & ((kind == 0x4) | (kind == 0x5)))
    masks = np.where(kind[vec] == 0x4, val[vec], val[vec] & 0xFF)
    r, b = np.nonzero((masks[:, None] >> np.arange(12)) & 1)
    single = np.flatnonzero(started & (kind == 0x2))
    word = np.concatenate([vec[r], single])
    bit = np.concatenate([b, np.zeros(single.size, np.int64)])
    order = np.lexsort((bit, word))
    word, bit = word[order], bit[order]
    is_single = kind[word] == 0x2
    x = np.where(is_single, val[word] & 0x7FF, base[word] + bit)
    p = np.where(is_single, (val[word] >> 11) & 1, pol[word])
    t, y = time[word], row[word]
    _check_events(t, x, y, word, width, height, errors)
    return _pack(t, x, y, p, errors)


def _ref_evt2x(
    head: np.ndarray, mask: np.ndarray | None, width: int, height: int, valid: np.ndarray
) -> tuple[np.ndarray, int, int]:
    head = head.astype(np.int64)
    kind = head >> 28
    errors: list[tuple[int, int]] = []
    bad = np.flatnonzero(~valid[kind])
    if bad.size:
        errors.append((_ERR_UNKNOWN, int(bad[0])))
    th = np.flatnonzero(kind == 0x8)
    if th.size == 0:
        return _pack(*(np.zeros(0, np.int64),) * 4, errors)
    high = head[th] & 0xFFFFFFF
    loops, back = _time_high(high, 1 << 27)
    if back.any():
        errors.append((_ERR_HIGH_BACK, int(th[np.argmax(back)])))
    high_at = ((loops << 34) | (high << 6))[np.maximum(np.cumsum(kind == 0x8) - 1, 0)]
    cd = np.flatnonzero((np.arange(head.size) > th[0]) & (kind <= 1))
    if mask is None:
        word, bit = cd, np.zeros(cd.size, np.int64)
    else:
        r, bit = np.nonzero((mask[cd].astype(np.int64)[:, None] >> np.arange(32)) & 1)
        word = cd[r]
    t = high_at[word] | ((head[word] >> 22) & 0x3F)
    x = ((head[word] >> 11) & 0x7FF) + bit
    y = head[word] & 0x7FF
    _check_events(t, x, y, word, width, height, errors)
    return _pack(t, x, y, kind[word], errors)


def _ref_evt2(words: np.ndarray, width: int, height: int) -> tuple[np.ndarray, int, int]:
    return _ref_evt2x(words, None, width, height, _VALID2)


def _ref_evt21(words: np.ndarray, width: int, height: int) -> tuple[np.ndarray, int, int]:
    return _ref_evt2x(words[:, 0], words[:, 1], width, height, _VALID21)


# --------------------------------------------------------------------------- writers
MAX_WRITE_T_US = {"evt3": 1 << 36, "evt2": 1 << 34}
"""Writers refuse events at or after this time [us] (keep-alive words / the EVT 2.0 wrap)."""


@numba.njit(cache=True, nogil=True)
def _encode_evt3(t, x, y, p, out) -> int:  # pragma: no cover - compiled
    k = 0
    n = t.shape[0]
    step = -1
    low = -1
    row = -1
    i = 0
    while i < n:
        ti = t[i]
        if ti >> 12 > step:
            while step < ti >> 12:  # a TIME_HIGH for every step, as the sensor does
                step += 1
                out[k] = 0x8000 | (step & 0xFFF)
                k += 1
            low = -1
        if ti & 0xFFF != low:
            low = ti & 0xFFF
            out[k] = 0x6000 | low
            k += 1
        if y[i] != row:
            row = y[i]
            out[k] = row
            k += 1
        pol = np.int64(p[i])
        j = i + 1  # a run: same t, row, polarity, x increasing
        while j < n and t[j] == ti and y[j] == row and p[j] == pol and x[j] > x[j - 1]:
            j += 1
        base = -(1 << 20)
        m = i
        while m < j:
            xm = np.int64(x[m])
            if not (base <= xm < base + 12):
                q = m + 1
                while q < j and x[q] < xm + 12:
                    q += 1
                if q - m == 1:
                    out[k] = 0x2000 | (pol << 11) | xm
                    k += 1
                    m += 1
                    continue
                base = xm
                out[k] = 0x3000 | (pol << 11) | base
                k += 1
            mask = 0
            while m < j and x[m] < base + 12:
                mask |= 1 << (np.int64(x[m]) - base)
                m += 1
            if mask < 256:
                out[k] = 0x5000 | mask
                base += 8
            else:
                out[k] = 0x4000 | mask
                base += 12
            k += 1
        i = j
    return k


@numba.njit(cache=True, nogil=True)
def _encode_evt2(t, x, y, p, out) -> int:  # pragma: no cover - compiled
    k = 0
    high = -1
    for i in range(t.shape[0]):
        h = t[i] >> 6
        if h != high:
            high = h
            out[k] = 0x80000000 | h
            k += 1
        out[k] = (np.int64(p[i]) << 28) | ((t[i] & 0x3F) << 22) | (np.int64(x[i]) << 11) | y[i]
        k += 1
    return k


def _raw_header(fmt: str, width: int, height: int) -> bytes:
    name, version = {"evt3": ("EVT3", "3.0"), "evt2": ("EVT2", "2.0")}[fmt]
    lines = (
        f"% evt {version}",
        f"% format {name};height={height};width={width}",
        f"% geometry {width}x{height}",
        "% end",
    )
    return ("\n".join(lines) + "\n").encode()


def _write(path: str | Path, events: np.ndarray, width: int, height: int, fmt: str) -> None:
    path = Path(path)
    for name, value in (("width", width), ("height", height)):
        if not isinstance(value, (int, np.integer)) or not 0 < value <= 2048:
            raise ValueError(f"{name}={value!r} must be an int in 1..2048")
    validate_events(events, width, height, name=str(path))
    t = np.ascontiguousarray(events["t"])
    if t.size and (t[0] < 0 or t[-1] >= MAX_WRITE_T_US[fmt]):
        raise ValueError(f"{path}: event times must lie in [0, {MAX_WRITE_T_US[fmt]}) us")
    x, y, p = (np.ascontiguousarray(events[k]) for k in "xyp")
    if path.exists():
        raise FileExistsError(f"{path}: exists, refusing to overwrite")
    if fmt == "evt3":
        steps = int(t[-1] >> 12) + 1 if t.size else 0
        words = np.empty(4 * t.size + steps, np.uint16)
        words = words[: _encode_evt3(t, x, y, p, words)]
    else:
        words = np.empty(2 * t.size, np.uint32)
        words = words[: _encode_evt2(t, x, y, p, words)]
    tmp = path.with_name(f".{path.name}.{os.getpid()}.tmp")
    try:
        with open(tmp, "wb") as f:
            f.write(_raw_header(fmt, int(width), int(height)))
            f.write(words.astype(words.dtype.newbyteorder("<"), copy=False).tobytes())
        rename_new(tmp, path)  # fails if the target appeared meanwhile: never overwrite
    finally:
        tmp.unlink(missing_ok=True)


def write_evt3(path: str | Path, events: np.ndarray, *, width: int, height: int) -> None:
    """Write events as an EVT 3.0 RAW file (header with ``% format EVT3;...``, ``% end``).

    Args:
        path: target; written to a temporary sibling and linked into place.
        events: ``EVENTS_DTYPE``, sorted by time, t in [0, 2^36) us.
        width, height: sensor geometry [px], at most 2048; every event must lie inside.

    Raises:
        FileExistsError: ``path`` exists.
        ValueError: events invalid or outside the geometry or time range.
    """
    _write(path, events, width, height, "evt3")


def write_evt2(path: str | Path, events: np.ndarray, *, width: int, height: int) -> None:
    """Write events as an EVT 2.0 RAW file; as :func:`write_evt3`, t in [0, 2^34) us."""
    _write(path, events, width, height, "evt2")
