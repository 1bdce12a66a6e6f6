"""ROS 2 bags of ``event_camera_msgs/msg/EventPacket``: read message by message, no ROS.

Layout::

    <bag>/metadata.yaml                   rosbag2_bagfile_information: storage_identifier
    <bag>/<bag>_0.db3 ...                 sqlite3, relative_file_paths (read in this order)
    topics(id, name, type, serialization_format, ...)      one EventPacket topic, cdr
    messages(id, topic_id, timestamp, data)                data: one CDR message

    EventPacket, CDR (4-byte encapsulation 00 01 little endian or 00 00 big endian, then
    fields aligned to their size counted from after those 4 bytes):
    header.stamp  i32 sec, u32 nanosec    frame_id  string (u32 length with NUL, bytes)
    height u32, width u32 [px]            seq u64, time_base u64
    encoding  string (evt3 | evt2 | ...)  is_bigendian u8
    events  sequence<u8> (u32 length, bytes): the sensor's words, little endian

Design notes. The payloads of one topic are a single EVT word stream cut into messages:
time high, loop count, row and vector base x run on from one message to the next, as they
do in ``event_camera_codecs`` (one decoder per topic, reused for every message). So the
messages, in ``timestamp, id`` order, are fed one at a time to one
:class:`~er_core.io.evt.EvtDecoder` (the EVT 3.0 / 2.0 decoder of RAW files, with its
strictness: time must not go backwards, coordinates must lie inside the message's
``width`` x ``height``) and read through one sqlite3 cursor, so memory is bounded by one
message plus one chunk. A message must hold whole words (the driver never splits one).
``time_base`` is not added: for EVT data ``event_camera_codecs`` ignores it too (event
times are the sensor's clock, unwrapped from its 24-bit EVT 3.0 counter), and it is kept in
``stream.header``. Encodings other than ``evt3`` and ``evt2`` (``mono``, ``trigger``,
``libcaer``, ...) are refused by name, as are mcap storage and compressed bags. Errors name
the file, the message id and the byte offset inside that message's CDR data.
"""

from __future__ import annotations

import sqlite3
import struct
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path

import numpy as np
import yaml

from er_core.io.evt import EvtDecoder
from er_core.io.stream import CHUNK_EVENTS, BadBytes, EventStream, format_error

SQLITE_MAGIC = b"SQLite format 3\x00"
EVENT_TYPE = "event_camera_msgs/msg/EventPacket"
ENCODINGS = {"evt3": 2, "evt2": 4}
"""Payload encodings read, with their word size [bytes]."""
_CDR = {b"\x00\x01": "<", b"\x00\x00": ">"}  # encapsulation -> struct byte order
# sqlite3 fails to decode its own error message when that quotes corrupted schema text
_SQL_ERRORS = (sqlite3.Error, UnicodeDecodeError)


def sniff(path: str | Path) -> bool:
    """Whether ``path`` is a sqlite3 file or a rosbag2 directory (``metadata.yaml``)."""
    path = Path(path)
    try:
        if path.is_dir():
            return (path / "metadata.yaml").is_file()
        with open(path, "rb") as f:
            return f.read(len(SQLITE_MAGIC)) == SQLITE_MAGIC
    except OSError:
        return False


# --------------------------------------------------------------------------- CDR
@dataclass(frozen=True)
class EventPacket:
    """One ``event_camera_msgs/msg/EventPacket`` (the fields this reader uses)."""

    stamp_ns: int  # header.stamp [ns]
    frame_id: str
    width: int  # [px]
    height: int  # [px]
    seq: int
    time_base: int  # [ns] (not used for EVT encodings)
    encoding: str
    is_bigendian: bool
    events: bytes  # the payload words
    events_offset: int  # where ``events`` starts in the CDR data [bytes]


class _Cdr:
    """A cursor over one CDR message; reads are bounds-checked and raise ``BadBytes``."""

    def __init__(self, data: bytes):
        self.data, self.pos = data, 4
        kind = bytes(data[:2])
        if len(data) < 4 or kind not in _CDR:
            raise BadBytes(0, f"CDR encapsulation {bytes(data[:4]).hex()} is not 0001 or 0000")
        self.order = _CDR[kind]

    def _take(self, n: int, what: str) -> int:
        if self.pos + n > len(self.data):
            raise BadBytes(self.pos, f"{what}: {n} bytes past the {len(self.data)}-byte message")
        at, self.pos = self.pos, self.pos + n
        return at

    def number(self, code: str, what: str) -> int:
        size = struct.calcsize(code)
        self.pos += -(self.pos - 4) % size
        return struct.unpack_from(self.order + code, self.data, self._take(size, what))[0]

    def sequence(self, what: str) -> tuple[int, bytes]:
        n = self.number("I", what)
        at = self._take(n, what)
        return at, bytes(self.data[at : at + n])

    def string(self, what: str) -> str:
        at, raw = self.sequence(what)
        if not raw.endswith(b"\x00"):
            raise BadBytes(at, f"{what}: string not NUL-terminated")
        try:
            return raw[:-1].decode("utf-8")
        except UnicodeDecodeError:
            raise BadBytes(at, f"{what}: not UTF-8 ({raw[:20]!r})") from None


def parse_event_packet(data: bytes) -> EventPacket:
    """A CDR-serialised ``EventPacket``.

    Raises:
        BadBytes: not CDR, or a field running past the end (``offset`` into ``data``).
    """
    c = _Cdr(data)
    sec, nanosec = c.number("i", "header.stamp.sec"), c.number("I", "header.stamp.nanosec")
    frame_id = c.string("header.frame_id")
    height, width = c.number("I", "height"), c.number("I", "width")
    seq, time_base = c.number("Q", "seq"), c.number("Q", "time_base")
    encoding = c.string("encoding")
    at = c.pos
    big = c.number("B", "is_bigendian")
    if big > 1:
        raise BadBytes(at, f"is_bigendian={big} is not a bool")
    events_offset, events = c.sequence("events")
    return EventPacket(
        sec * 10**9 + nanosec, frame_id, width, height, seq, time_base, encoding, bool(big),
        events, events_offset,
    )  # fmt: skip


# --------------------------------------------------------------------------- bag
def bag_files(path: str | Path) -> list[Path]:
    """The sqlite3 files of a bag: ``path`` itself, or for a bag directory those its
    ``metadata.yaml`` lists, in order.

    Raises:
        RecordingError: an unreadable ``metadata.yaml``, storage other than sqlite3, or a
            compressed bag.
    """
    path = Path(path)
    if not path.is_dir():
        return [path]
    meta = path / "metadata.yaml"
    try:
        info = yaml.safe_load(meta.read_text())["rosbag2_bagfile_information"]
        storage = info["storage_identifier"]
        rel = info.get("relative_file_paths") or [f["path"] for f in info["files"]]
        files = [path / str(r) for r in rel]
    except (OSError, UnicodeDecodeError, yaml.YAMLError, KeyError, TypeError) as exc:
        raise format_error(meta, None, f"not a rosbag2 metadata.yaml ({exc!r})") from None
    if storage != "sqlite3":
        raise format_error(meta, None, f"storage {storage!r}: only sqlite3 bags are read "
                           "(convert with `ros2 bag convert`)")  # fmt: skip
    if info.get("compression_format"):
        how = f"{info['compression_format']!r}, mode {info.get('compression_mode')!r}"
        raise format_error(meta, None, f"compressed bag ({how}): decompress it first")
    if not files:
        raise format_error(meta, None, "lists no storage files")
    return files


def _connect(db: Path) -> sqlite3.Connection:
    try:
        con = sqlite3.connect(db.absolute().as_uri() + "?mode=ro&immutable=1", uri=True)
    except _SQL_ERRORS as exc:
        raise format_error(db, None, f"cannot open as sqlite3 ({exc})") from None
    con.text_factory = lambda b: b.decode("utf-8", "replace")  # a topic name is no UTF-8
    return con


def _topic(con: sqlite3.Connection, db: Path, topic: str | None) -> tuple[int, str]:
    """(id, name) of the bag's EventPacket topic (the one named ``topic`` if given)."""
    try:
        rows = con.execute("SELECT id, name, type, serialization_format FROM topics").fetchall()
    except _SQL_ERRORS as exc:
        raise format_error(db, None, f"not a ROS 2 bag: no readable topics table ({exc})") from None
    found = [r for r in rows if r[2] == EVENT_TYPE and topic in (None, r[1])]
    if len(found) != 1:
        listed = ", ".join(f"{r[1]} ({r[2]})" for r in rows) or "none"
        what = f"topic {topic!r} of type" if topic is not None else "one topic of type"
        many = "; several: pass topic=" if len(found) > 1 else ""
        raise format_error(db, None, f"not {what} {EVENT_TYPE} (topics: {listed}){many}")
    tid, name, _, serialization = found[0]
    if serialization != "cdr":
        raise format_error(db, None, f"topic {name}: serialization {serialization!r}, not cdr")
    return tid, name


def _messages(con: sqlite3.Connection, db: Path, tid: int) -> Iterator[tuple[str, EventPacket]]:
    """(where, packet) of every message of topic ``tid`` in ``timestamp, id`` order, where
    names the file and the message for errors."""
    query = "SELECT id, data FROM messages WHERE topic_id = ? ORDER BY timestamp, id"
    mid = None
    try:
        cursor = con.execute(query, (tid,))
        while (row := cursor.fetchone()) is not None:
            mid, data = row
            where = f"{db}: message {mid}"
            if not isinstance(data, bytes):
                raise format_error(where, None, f"data is {type(data).__name__}, not a BLOB")
            try:
                yield where, parse_event_packet(data)
            except BadBytes as e:
                raise format_error(where, e.offset, f"EventPacket: {e.what}") from None
    except _SQL_ERRORS as exc:
        after = "" if mid is None else f" after message {mid}"
        raise format_error(db, None, f"sqlite3 read failed{after} ({exc})") from None


@dataclass(frozen=True)
class _Stream:
    """What the first message fixes for the whole topic."""

    encoding: str
    width: int  # [px]
    height: int  # [px]

    def __str__(self) -> str:
        return f"{self.encoding} {self.width}x{self.height} px"


def _check(where: str, pkt: EventPacket, first: _Stream) -> None:
    if pkt.encoding not in ENCODINGS:
        known = ", ".join(ENCODINGS)
        raise format_error(where, None, f"encoding {pkt.encoding!r} is not read (only {known})")
    if pkt.is_bigendian:
        raise format_error(where, None, "is_bigendian: big-endian event words are not read")
    if not (pkt.width and pkt.height):
        raise format_error(where, None, f"geometry {pkt.width}x{pkt.height} px")
    now = _Stream(pkt.encoding, pkt.width, pkt.height)
    if now != first:
        raise format_error(where, None, f"{now} differs from the first message ({first})")
    if len(pkt.events) % ENCODINGS[pkt.encoding]:
        what = f"{len(pkt.events)} bytes of events is not whole {pkt.encoding} words"
        raise format_error(where, pkt.events_offset, what)


def _chunks(
    files: list[Path], topic: str, first: _Stream, chunk_events: int
) -> Iterator[np.ndarray]:
    decoder = EvtDecoder(first.encoding, first.width, first.height, chunk_events=chunk_events)
    for db in files:
        con = _connect(db)
        try:
            tid, _ = _topic(con, db, topic)
            for where, pkt in _messages(con, db, tid):
                _check(where, pkt, first)
                before = decoder.fed
                try:
                    yield from decoder.feed(pkt.events)
                except BadBytes as e:
                    offset = pkt.events_offset + e.offset - before
                    raise format_error(where, offset, e.what) from None
        finally:
            con.close()
    last = decoder.finish()  # messages hold whole words: nothing is left over
    if last.size:
        yield last


def open_rosbag(
    path: str | Path, *, chunk_events: int = CHUNK_EVENTS, topic: str | None = None
) -> EventStream:
    """Stream the events of a ROS 2 bag (a ``.db3`` file or a bag directory) in chunks.

    Args:
        path: the ``.db3`` file, or the directory holding ``metadata.yaml``.
        chunk_events: most events per chunk (at least 32).
        topic: the EventPacket topic to read (None: the bag's only one).

    Returns:
        An :class:`EventStream` of ``EVENTS_DTYPE`` chunks in time order, sensor time [us];
        ``width``/``height`` from the first message (None for a topic with no message);
        ``header`` holds ``topic``, ``encoding``, ``frame_id``, ``time_base`` [ns] and
        ``stamp_ns`` of the first message, and ``files``.

    Raises:
        RecordingError: not a bag, no (single) EventPacket topic, an encoding other than
            evt3/evt2, messages that change encoding or geometry, or bad EVT words. The
            message names the file and, where there is one, the message id and the byte
            offset inside that message.
        ValueError: ``chunk_events`` < 32.
    """
    if chunk_events < 32:
        raise ValueError(f"{chunk_events=} must be at least 32")
    path = Path(path)
    files = bag_files(path)
    con = _connect(files[0])
    try:
        tid, name = _topic(con, files[0], topic)
        messages = _messages(con, files[0], tid)
        head = next(messages, None)
        messages.close()
    finally:
        con.close()
    header: dict = {"topic": name, "files": [f.name for f in files]}
    if head is None:
        return EventStream(path, "rosbag", None, None, header, iter(()))
    where, pkt = head
    first = _Stream(pkt.encoding, pkt.width, pkt.height)
    _check(where, pkt, first)
    header.update(encoding=pkt.encoding, frame_id=pkt.frame_id, time_base=pkt.time_base,
                  stamp_ns=pkt.stamp_ns)  # fmt: skip
    chunks = _chunks(files, name, first, chunk_events)
    return EventStream(path, "rosbag", pkt.width, pkt.height, header, chunks, chunks.close)
