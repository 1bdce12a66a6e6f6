"""iniVation AEDAT 4.0 files (DV): polarity events read packet by packet.

Layout::

    #!AER-DAT4.0\\r\\n                      14-byte ASCII magic line
    <size i32 LE> <IOHeader>              FlatBuffers table: 0 compression (i32 enum NONE,
                                          LZ4, LZ4_HIGH, ZSTD, ZSTD_HIGH), 1 data table
                                          position (i64, -1 if none), 2 info node (XML
                                          string: one <node name="<id>"> per stream with
                                          typeIdentifier EVTS/FRME/IMUS/TRIG/POSE and an
                                          info node holding sizeX/sizeY)
    <stream id i32> <size i32> <packet>   repeated; the packet is a size-prefixed
                                          FlatBuffers table (u32 size, then the buffer),
                                          compressed as a whole; an EVTS packet's field 0 is
                                          a vector of 16-byte Event structs
                                          {t i64 [us], x i16, y i16, on u8, 3 pad bytes}
    <size i32> <FileDataTable>            at the data table position (an index; not read)

Design notes. The FlatBuffers are decoded by hand (root offset, vtable, vector length),
with every offset checked against the buffer, so a corrupted file is a ``RecordingError``
naming the byte offset and never an ``IndexError`` or a wild read; no flatbuffers package is
needed. Packets are read one at a time and cut or gathered into chunks of at most
``chunk_events``, so memory is bounded by one packet plus one chunk. Only the first EVTS
stream is read (a file with two cameras yields the first); frames, IMU, triggers and poses
are skipped by their size without being decoded, which also means a POSE stream does not
make the file unreadable (it does in the ``aedat`` and ``faery`` packages). Time must not
go backwards, within a packet or across packets: AEDAT4 timestamps are 64-bit absolute
microseconds, so a decrease is corruption, not a wrap. LZ4 and ZSTD packets need the
``lz4`` and ``zstandard`` packages, imported only when a compressed file is opened; a
packet is decompressed to at most :data:`MAX_DECOMPRESSED_BYTES`, so that a small packet
built to inflate without end (a decompression bomb) fails at that bound.
"""

from __future__ import annotations

import os
import struct
import xml.etree.ElementTree as ET
from collections.abc import Callable, Iterator
from pathlib import Path
from typing import BinaryIO

import numpy as np

from er_core.events import EVENTS_DTYPE
from er_core.io.stream import CHUNK_EVENTS, BadBytes, EventStream, format_error

MAGIC = b"#!AER-DAT4.0\r\n"
COMPRESSIONS = ("NONE", "LZ4", "LZ4_HIGH", "ZSTD", "ZSTD_HIGH")
"""The IOHeader compression enum, by value."""
EVENT_BYTES = 16
COORD_MAX = (1 << 15) - 1
_EVENT = np.dtype(
    [("t", "<i8"), ("x", "<i2"), ("y", "<i2"), ("on", "u1"), ("_pad", "V3")]
)  # the FlatBuffers Event struct, 16 bytes
_MAX_HEADER_BYTES = 1 << 24
_MAX_PACKET_BYTES = 1 << 30
MAX_DECOMPRESSED_BYTES = 1 << 28
"""Largest packet after decompression [bytes] (16 M events; DV writes far smaller ones): a
larger one is refused, not inflated (a compressed packet of a few kB can claim gigabytes)."""
_HINTS = {
    "lz4": "reading LZ4-compressed AEDAT4 needs the lz4 package: pip install lz4",
    "zstd": "reading ZSTD-compressed AEDAT4 needs the zstandard package: pip install zstandard",
}


def sniff(path: str | Path) -> bool:
    """Whether ``path`` starts with the AEDAT 4.0 magic line."""
    try:
        with open(path, "rb") as f:
            return f.read(len(MAGIC)) == MAGIC
    except OSError:
        return False


def open_aedat(path: str | Path, *, chunk_events: int = CHUNK_EVENTS) -> EventStream:
    """Open an AEDAT4 file as a stream of ``EVENTS_DTYPE`` chunks of at most ``chunk_events``.

    ``width``/``height`` come from the first EVTS stream's ``sizeX``/``sizeY``; ``header``
    holds ``compression``, ``stream_id``, ``data_table_position`` and ``streams`` (stream
    id -> type identifier).

    Raises:
        ValueError: ``chunk_events`` is not positive.
        ImportError: a compressed file and no ``lz4`` / ``zstandard`` (the message says which).
        RecordingError: not an AEDAT4 file, a corrupted IOHeader, info XML or packet, no
            EVTS stream, a truncated packet, coordinates outside the geometry, or time going
            backwards. The message names the file and the byte offset.
    """
    if chunk_events < 1:
        raise ValueError(f"{chunk_events=} must be >= 1")
    path = Path(path)
    f = open(path, "rb")  # noqa: SIM115 - the stream owns it and closes it
    try:
        size = os.fstat(f.fileno()).st_size
        header, first = _read_header(f, path, size)
        decompress = _decompressor(header["compression"])
    except BaseException:
        f.close()
        raise
    end = header["data_table_position"]
    end = size if end < first or end > size else end
    chunks = _chunks(f, path, first, end, header, decompress, chunk_events)

    def close() -> None:
        chunks.close()
        f.close()

    w, h = header["width"], header["height"]
    return EventStream(path, "aedat4", w, h, header, chunks, on_close=close)


# --------------------------------------------------------------------------- FlatBuffers
class _Table:
    """A FlatBuffers table in ``buf`` at ``pos``; field reads are bounds-checked and raise
    ``BadBytes(relative offset, what)`` for the caller to turn into a RecordingError."""

    def __init__(self, buf: bytes, pos: int):
        self.buf = buf
        self.pos = pos
        vt = pos - _i32(buf, pos)
        self.vt_size = _u16(buf, vt)
        if self.vt_size < 4 or self.vt_size % 2:
            raise BadBytes(vt, f"vtable size {self.vt_size} is not even and >= 4")
        _need(buf, vt, self.vt_size)
        self.vt = vt

    def field(self, i: int) -> int | None:
        """Absolute position of field ``i``, None if absent."""
        at = 4 + 2 * i
        if at >= self.vt_size:
            return None
        off = _u16(self.buf, self.vt + at)
        return None if off == 0 else self.pos + off

    def offset(self, i: int) -> int | None:
        """Position that the uoffset in field ``i`` points to."""
        p = self.field(i)
        return None if p is None else p + _u32(self.buf, p)

    def vector(self, i: int, item_bytes: int) -> tuple[int, int]:
        """(start, length) of the vector in field ``i`` (0, 0 if absent)."""
        p = self.offset(i)
        if p is None:
            return 0, 0
        n = _u32(self.buf, p)
        _need(self.buf, p + 4, n * item_bytes)
        return p + 4, n


def _need(buf: bytes, pos: int, n: int) -> None:
    if pos < 0 or pos + n > len(buf):
        raise BadBytes(max(pos, 0), f"offset {pos}+{n} outside the {len(buf)}-byte FlatBuffer")


def _i32(buf: bytes, pos: int) -> int:
    _need(buf, pos, 4)
    return struct.unpack_from("<i", buf, pos)[0]


def _u32(buf: bytes, pos: int) -> int:
    _need(buf, pos, 4)
    return struct.unpack_from("<I", buf, pos)[0]


def _u16(buf: bytes, pos: int) -> int:
    _need(buf, pos, 2)
    return struct.unpack_from("<H", buf, pos)[0]


def _root(buf: bytes) -> _Table:
    return _Table(buf, _u32(buf, 0))


# --------------------------------------------------------------------------- header
def _read_header(f: BinaryIO, path: Path, size: int) -> tuple[dict, int]:
    """The IOHeader and the info XML; return (header dict, offset of the first packet)."""
    magic = f.read(len(MAGIC))
    if magic != MAGIC:
        raise format_error(path, 0, f"not an AEDAT4 file: magic {magic[:16]!r} is not {MAGIC!r}")
    start = len(MAGIC) + 4
    n = _read_i32(f, path, len(MAGIC), "IOHeader size")
    if not 8 <= n <= min(_MAX_HEADER_BYTES, size - start):
        raise format_error(path, len(MAGIC), f"IOHeader size {n} outside 8..{size - start}")
    buf = f.read(n)
    try:
        t = _root(buf)
        p = t.field(0)
        code = 0 if p is None else _i32(buf, p)
        p = t.field(1)
        if p is not None:
            _need(buf, p, 8)
        table_pos = -1 if p is None else struct.unpack_from("<q", buf, p)[0]
        s, k = t.vector(2, 1)
        if k == 0:
            raise BadBytes(t.pos, "IOHeader has no info node (stream descriptions)")
        xml = bytes(buf[s : s + k])
    except BadBytes as e:
        raise format_error(path, start + e.offset, f"IOHeader: {e.what}") from None
    if not 0 <= code < len(COMPRESSIONS):
        raise format_error(path, start, f"IOHeader: compression {code} is not one of 0..4")
    streams, stream_id, (w, h) = _parse_info(xml, path, start + s)
    header = {
        "compression": COMPRESSIONS[code],
        "data_table_position": int(table_pos),
        "streams": streams,
        "stream_id": stream_id,
        "width": w,
        "height": h,
    }
    return header, start + n


def _parse_info(xml: bytes, path: Path, offset: int) -> tuple[dict[int, str], int, tuple]:
    """(stream id -> type identifier, the first EVTS stream id, its (sizeX, sizeY))."""
    try:
        root = ET.fromstring(xml.rstrip(b"\0").decode("utf-8"))
    except (ET.ParseError, UnicodeDecodeError) as exc:
        raise format_error(path, offset, f"info node is not XML ({exc})") from None
    streams: dict[int, str] = {}
    sizes: dict[int, tuple[int | None, int | None]] = {}
    for node in root.iter("node"):
        name = node.get("name", "")
        kind = _attr(node, "typeIdentifier")
        if kind is None or not name.lstrip("-").isdigit():
            continue
        streams[int(name)] = kind
        info = next((c for c in node.findall("node") if c.get("name") == "info"), node)
        sizes[int(name)] = (_size(info, "sizeX", path, offset), _size(info, "sizeY", path, offset))
    ids = [i for i, k in streams.items() if k == "EVTS"]
    if not ids:
        found = ", ".join(f"{i}: {k}" for i, k in streams.items()) or "none"
        raise format_error(path, offset, f"no polarity (EVTS) stream in the info node ({found})")
    w, h = sizes[ids[0]]
    if (w is None) != (h is None):
        raise format_error(path, offset, f"stream {ids[0]}: sizeX and sizeY must come together")
    return streams, ids[0], (w, h)


def _attr(node: ET.Element, key: str) -> str | None:
    a = next((a for a in node.findall("attr") if a.get("key") == key), None)
    return None if a is None else (a.text or "").strip()


def _size(node: ET.Element, key: str, path: Path, offset: int) -> int | None:
    text = _attr(node, key)
    if text is None:
        return None
    if not text.isdigit() or not 1 <= int(text) <= COORD_MAX + 1:
        raise format_error(path, offset, f"info: {key} {text!r} is not a size in px")
    return int(text)


def _decompressor(name: str) -> Callable[[bytes, int], bytes] | None:
    """``decompress(packet, limit)``: the packet's bytes, at most ``limit + 1`` of them (so
    that a packet inflating past ``limit`` is found without inflating it whole)."""
    if name == "NONE":
        return None
    if name.startswith("LZ4"):
        try:
            import lz4.frame
        except ImportError as exc:
            raise ImportError(_HINTS["lz4"]) from exc

        def lz4_frame(raw: bytes, limit: int) -> bytes:
            d = lz4.frame.LZ4FrameDecompressor()
            out = d.decompress(raw, max_length=limit + 1)
            if len(out) <= limit and not d.eof:
                raise ValueError("truncated LZ4 frame")
            return out

        return lz4_frame
    try:
        import zstandard
    except ImportError as exc:
        raise ImportError(_HINTS["zstd"]) from exc

    def zstd_frames(raw: bytes, limit: int) -> bytes:
        # a streaming reader: DV writes frames without a content size, which
        # ``decompress`` refuses
        reader = zstandard.ZstdDecompressor().stream_reader(raw)
        parts, n = [], 0
        while n <= limit and (part := reader.read(limit + 1 - n)):
            parts.append(part)
            n += len(part)
        return b"".join(parts)

    return zstd_frames


def _read_i32(f: BinaryIO, path: Path, offset: int, what: str) -> int:
    b = f.read(4)
    if len(b) != 4:
        raise format_error(path, offset, f"truncated: {what} has {len(b)} of 4 bytes")
    return struct.unpack("<i", b)[0]


# --------------------------------------------------------------------------- packets
def _chunks(
    f: BinaryIO,
    path: Path,
    first: int,
    end: int,
    header: dict,
    decompress: Callable[[bytes, int], bytes] | None,
    chunk_events: int,
) -> Iterator[np.ndarray]:
    pending: list[np.ndarray] = []
    n_pending = 0
    t_prev = None
    offset = first
    try:
        for offset, ev in _packets(f, path, first, end, header, decompress):
            if ev.size == 0:
                continue
            t = ev["t"]
            start = t_prev if t_prev is not None else t[0]
            dec = np.flatnonzero(np.diff(t, prepend=start) < 0)
            if dec.size:
                i = int(dec[0])
                before = start if i == 0 else int(t[i - 1])
                what = f"timestamp {int(t[i])} us < previous {before} us (packet event {i})"
                raise format_error(path, offset, what)
            t_prev = int(t[-1])
            pending.append(ev)
            n_pending += ev.size
            while n_pending >= chunk_events:
                out = np.concatenate(pending)
                yield out[:chunk_events]
                rest = out[chunk_events:]
                pending, n_pending = ([rest] if rest.size else []), rest.size
        if n_pending:
            yield np.concatenate(pending)
    finally:
        f.close()


def _packets(f, path, offset, end, header, decompress) -> Iterator[tuple[int, np.ndarray]]:
    """(offset of the packet, its events as EVENTS_DTYPE) for every EVTS packet of the
    chosen stream; other packets are skipped unread."""
    w, h, sid = header["width"], header["height"], header["stream_id"]
    while offset < end:
        f.seek(offset)
        head = f.read(8)
        if len(head) != 8:
            raise format_error(path, offset, f"truncated packet header: {len(head)} of 8 bytes")
        stream, n = struct.unpack("<ii", head)
        if not 8 <= n <= min(_MAX_PACKET_BYTES, end - offset - 8):
            raise format_error(path, offset + 4, f"packet size {n} outside 8..{end - offset - 8}")
        if stream != sid:
            offset += 8 + n
            continue
        raw = f.read(n)
        if len(raw) != n:
            raise format_error(path, offset + 8, "file shrank")
        if decompress is not None:
            try:
                raw = decompress(raw, MAX_DECOMPRESSED_BYTES)
            except Exception as exc:  # lz4/zstandard raise their own error types
                raise format_error(
                    path, offset + 8, f"packet does not decompress ({exc})"
                ) from None
            if len(raw) > MAX_DECOMPRESSED_BYTES:
                what = "packet decompresses to more than MAX_DECOMPRESSED_BYTES = "
                raise format_error(path, offset + 8, f"{what}{MAX_DECOMPRESSED_BYTES} bytes")
        try:
            prefix = _u32(raw, 0)  # packets are size-prefixed FlatBuffers
            if prefix != len(raw) - 4:
                raise BadBytes(0, f"size prefix {prefix} is not the packet size {len(raw)} - 4")
            s, k = _root(raw[4:]).vector(0, EVENT_BYTES)
            s += 4
        except BadBytes as e:
            raise format_error(path, offset + 8, f"event packet: {e.what}") from None
        rec = np.frombuffer(raw, _EVENT, count=k, offset=s) if k else np.zeros(0, _EVENT)
        yield offset, _to_events(rec, path, offset, w, h)
        offset += 8 + n


def _to_events(rec: np.ndarray, path: Path, offset: int, w, h) -> np.ndarray:
    """(n,) Event structs -> (n,) EVENTS_DTYPE, checking coordinates and polarity."""
    bad = []
    for c, limit in (("x", w), ("y", h)):
        v = rec[c]
        out = np.flatnonzero((v < 0) | (v >= limit)) if limit is not None else np.flatnonzero(v < 0)
        if out.size:
            i = int(out[0])
            bad.append((i, f"{c}={int(v[i])} outside the stream geometry {w}x{h}"))
    pol = np.flatnonzero(rec["on"] > 1)
    if pol.size:
        bad.append((int(pol[0]), f"polarity {int(rec['on'][pol[0]])} is not 0/1"))
    if bad:
        i, what = min(bad)
        raise format_error(path, offset, f"packet event {i}: {what}")
    ev = np.empty(rec.size, EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = rec["t"], rec["x"], rec["y"], rec["on"]
    return ev
