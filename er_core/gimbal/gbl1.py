"""GBL1, the native gimbal link: frames, messages and a streaming decoder.

The normative definition is the project's gimbal protocol page (``GIMBAL_PROTOCOL.md`` in
the shared docs, summarised in ``docs/gimbal.md``)::

    SOF 0xA5 | len u16 | seq u8 | crc8 u8 | cmd u16 | payload[len] | crc16 u16

little-endian and packed; ``crc8`` over the first 4 bytes, ``crc16`` over SOF .. end of
payload (:mod:`er_core.gimbal.crc`); ``len <= 256``; a frame is ``len + 9`` bytes.

Design notes. Messages are frozen dataclasses whose field order is their wire order (one
``struct`` format each), so encoding is ``struct.pack(FORMAT, *fields)`` and a decoded
payload of the wrong size is refused rather than guessed at. :class:`FrameDecoder` follows
the protocol's resync rule to the letter: a bad crc8, a bad crc16 or an invalid ``len``
drops exactly **one** byte and rescans for SOF, so a stray byte never costs the frame after
it. One addition: a stray SOF whose made-up header passes crc8 by chance (1 in 256) would
make the decoder wait for up to 265 bytes before the crc16 unmasks it, delaying the good
frames already buffered behind it; so while a frame is incomplete, a *complete* frame with
both CRCs good further on wins (``false_headers``). Two: a frame that lost one byte can
still pass its CRC when the next frame's SOF stands in for its last CRC byte (1 in 256);
the decoder therefore rescans from an accepted frame's last byte when it is 0xA5, so the
next frame is not lost with it (``overlaps``). It is pure Python (a frame costs a few
microseconds) and keeps its own counters.
"""

from __future__ import annotations

import dataclasses
import struct
from dataclasses import dataclass
from typing import ClassVar

from er_core.gimbal.crc import crc8_dji, crc16_mcrf4xx

SOF = 0xA5
MAX_PAYLOAD = 256
OVERHEAD = 9  # header 5 + cmd 2 + crc16 2
PROTO_VERSION = 1

# HEARTBEAT states
STATE_IDLE, STATE_ACTIVE, STATE_FAULT, STATE_RELAXED = 0, 1, 2, 3
# SET_TARGET modes
MODE_ANGLE, MODE_RATE, MODE_ANGLE_FF, MODE_RELAX = 0, 1, 2, 3
# INFO caps bits
CAP_YAW, CAP_PITCH, CAP_INFINITE_YAW, CAP_IMU, CAP_TRIGGER_OUT = (1 << i for i in range(5))
# FEEDBACK flags bits
FLAG_AT_YAW_LIMIT = 1 << 0
FLAG_AT_PITCH_LIMIT = 1 << 1
FLAG_ENCODER_ERROR = 1 << 2
FLAG_MOTOR_ERROR = 1 << 3
FLAG_IMU_OK = 1 << 4
FLAG_CALIBRATING = 1 << 5
FLAG_WATCHDOG_TRIPPED = 1 << 6
FLAG_TARGET_CLAMPED = 1 << 7
FAULT_FLAGS = {
    FLAG_ENCODER_ERROR: "encoder_error",
    FLAG_MOTOR_ERROR: "motor_error",
    FLAG_WATCHDOG_TRIPPED: "watchdog_tripped",
}
"""FEEDBACK flags that make the link unhealthy, with the reason the host reports."""
# SET_CONFIG keys and CONFIG_ACK status
CFG_FEEDBACK_HZ, CFG_MAX_RATE, CFG_MAX_ACCEL, CFG_WATCHDOG_MS = 1, 2, 3, 4
ACK_OK, ACK_UNKNOWN_KEY, ACK_OUT_OF_RANGE = 0, 1, 2


class Message:
    """Base of the GBL1 messages: ``CMD`` and the little-endian ``FORMAT`` of the payload."""

    CMD: ClassVar[int]
    FORMAT: ClassVar[str]

    def pack(self) -> bytes:
        return struct.pack(self.FORMAT, *dataclasses.astuple(self))  # type: ignore[call-overload]

    @classmethod
    def unpack(cls, payload: bytes) -> Message:
        return cls(*struct.unpack(cls.FORMAT, payload))


@dataclass(frozen=True)
class Info(Message):
    """Device -> host on boot and on request (the host sends an empty INFO)."""

    CMD: ClassVar[int] = 0x0001
    FORMAT: ClassVar[str] = "<BIHffffI"
    proto_ver: int
    fw_ver: int
    feedback_hz: int
    yaw_min: float  # [rad]
    yaw_max: float  # [rad]
    pitch_min: float  # [rad]
    pitch_max: float  # [rad]
    caps: int  # CAP_* bits


@dataclass(frozen=True)
class Heartbeat(Message):
    CMD: ClassVar[int] = 0x0002
    FORMAT: ClassVar[str] = "<QBHH"
    t_us: int  # sender's clock [us]
    state: int  # STATE_*
    rx_crc_errors: int
    rx_drops: int


@dataclass(frozen=True)
class SetTarget(Message):
    CMD: ClassVar[int] = 0x0101
    FORMAT: ClassVar[str] = "<HBffff"
    cmd_seq: int
    mode: int  # MODE_*
    yaw: float  # [rad], NaN = unused
    pitch: float  # [rad]
    yaw_rate: float  # [rad/s]
    pitch_rate: float  # [rad/s]


@dataclass(frozen=True)
class Feedback(Message):
    CMD: ClassVar[int] = 0x0102
    FORMAT: ClassVar[str] = "<QffffHH"
    t_sample_us: int  # device clock when the encoders were sampled [us]
    yaw: float  # joint angle [rad]
    pitch: float  # [rad]
    yaw_rate: float  # [rad/s]
    pitch_rate: float  # [rad/s]
    last_cmd_seq: int
    flags: int  # FLAG_* bits


@dataclass(frozen=True)
class TimeReq(Message):
    CMD: ClassVar[int] = 0x0201
    FORMAT: ClassVar[str] = "<Hq"
    req_id: int
    t0_host_ns: int


@dataclass(frozen=True)
class TimeResp(Message):
    CMD: ClassVar[int] = 0x0202
    FORMAT: ClassVar[str] = "<HqQQ"
    req_id: int
    t0_host_ns: int  # echoed
    t1_rx_us: int  # device clock at request reception [us]
    t2_tx_us: int  # device clock at response transmission [us]


@dataclass(frozen=True)
class SyncPulse(Message):
    CMD: ClassVar[int] = 0x0203
    FORMAT: ClassVar[str] = "<IQB"
    pulse_index: int
    t_edge_us: int  # device clock of the trigger edge [us]
    polarity: int


@dataclass(frozen=True)
class SetConfig(Message):
    CMD: ClassVar[int] = 0x0301
    FORMAT: ClassVar[str] = "<Hf"
    key: int  # CFG_*
    value: float


@dataclass(frozen=True)
class ConfigAck(Message):
    CMD: ClassVar[int] = 0x0302
    FORMAT: ClassVar[str] = "<HB"
    key: int
    status: int  # ACK_*


@dataclass(frozen=True)
class InfoRequest(Message):
    """The host's INFO with an empty payload: "send me your INFO"."""

    CMD: ClassVar[int] = 0x0001
    FORMAT: ClassVar[str] = "<"


MESSAGES: dict[int, type[Message]] = {
    m.CMD: m
    for m in (
        Info,
        Heartbeat,
        SetTarget,
        Feedback,
        TimeReq,
        TimeResp,
        SyncPulse,
        SetConfig,
        ConfigAck,
    )
}
"""Message classes by ``cmd`` (an empty INFO decodes as :class:`InfoRequest`)."""


def encode_frame(cmd: int, payload: bytes, seq: int) -> bytes:
    """One frame carrying ``payload`` (at most 256 bytes) as command ``cmd``."""
    if len(payload) > MAX_PAYLOAD:
        raise ValueError(f"payload of {len(payload)} bytes exceeds {MAX_PAYLOAD}")
    if not 0 <= seq <= 255 or not 0 <= cmd <= 0xFFFF:
        raise ValueError(f"{seq=} must be in [0, 255] and {cmd=} in [0, 0xFFFF]")
    head = struct.pack("<BHB", SOF, len(payload), seq)
    body = head + bytes([crc8_dji(head)]) + struct.pack("<H", cmd) + payload
    return body + struct.pack("<H", crc16_mcrf4xx(body))


def decode_message(cmd: int, payload: bytes) -> Message:
    """The message of a frame's ``cmd`` and payload.

    Raises:
        KeyError: unknown ``cmd``.
        ValueError: payload size does not match the message.
    """
    cls = MESSAGES[cmd]
    if cmd == Info.CMD and not payload:
        return InfoRequest()
    if len(payload) != struct.calcsize(cls.FORMAT):
        raise ValueError(
            f"{cls.__name__} payload of {len(payload)} bytes, expected "
            f"{struct.calcsize(cls.FORMAT)}"
        )
    return cls.unpack(payload)


class Encoder:
    """Frames messages with this direction's wrapping ``seq`` counter."""

    def __init__(self) -> None:
        self.seq = 0

    def encode(self, msg: Message) -> bytes:
        frame = encode_frame(msg.CMD, msg.pack(), self.seq)
        self.seq = (self.seq + 1) & 0xFF
        return frame


@dataclass
class DecoderStats:
    """What the decoder met so far (counts)."""

    frames: int = 0  # frames with valid CRCs
    bytes: int = 0  # bytes fed
    crc8_errors: int = 0  # header CRC failures (each dropped one byte)
    crc16_errors: int = 0  # frame CRC failures (each dropped one byte)
    len_errors: int = 0  # header CRC good but len > 256 (each dropped one byte)
    false_headers: int = 0  # good-looking headers given up for a complete frame after them
    overlaps: int = 0  # frames that began on the previous frame's last byte (see feed)
    resync_bytes: int = 0  # bytes discarded while hunting for a frame
    drops: int = 0  # frames missing by the seq counter's gaps
    unknown: int = 0  # good frames with an unknown cmd or a payload of the wrong size

    @property
    def crc_errors(self) -> int:
        return self.crc8_errors + self.crc16_errors


@dataclass(frozen=True)
class Frame:
    seq: int
    cmd: int
    payload: bytes


class FrameDecoder:
    """Streaming GBL1 decoder: feed any chunks, get every valid frame in order.

    ``feed`` never raises on garbage; counts go to :attr:`stats`.
    """

    def __init__(self) -> None:
        self.buf = bytearray()
        self.stats = DecoderStats()
        self.next_seq: int | None = None
        self.tail_at = -1

    def reset(self) -> None:
        """Forget buffered bytes and the seq counter (after a reconnect)."""
        self.buf.clear()
        self.next_seq = None
        self.tail_at = -1

    def feed(self, data: bytes) -> list[Frame]:
        self.stats.bytes += len(data)
        self.buf += data
        out: list[Frame] = []
        buf, st, pos = self.buf, self.stats, 0
        tail = self.tail_at  # last byte of the previous frame, when it was an SOF
        while True:
            i = buf.find(SOF, pos)
            if i < 0:
                st.resync_bytes += len(buf) - pos
                pos = len(buf)
                break
            st.resync_bytes += i - pos
            pos = i
            if len(buf) - pos < 5:
                break
            length = buf[pos + 1] | buf[pos + 2] << 8
            bad_crc8 = crc8_dji(memoryview(buf)[pos : pos + 4]) != buf[pos + 4]
            if bad_crc8 or length > MAX_PAYLOAD:
                if pos != tail:  # a CRC byte that happens to be 0xA5 is not an error
                    st.crc8_errors += bad_crc8
                    st.len_errors += not bad_crc8
                    st.resync_bytes += 1
                pos += 1
                continue
            end = pos + length + OVERHEAD
            if len(buf) < end:
                nxt = self._complete_frame_after(pos + 1)
                if nxt is None:
                    break
                # a header whose crc8 passed by chance (1 in 256) would hold the complete,
                # fully checked frame behind it hostage until ``len`` more bytes came
                st.false_headers += 1
                st.resync_bytes += nxt - pos - (pos == tail)
                pos = nxt
                continue
            if crc16_mcrf4xx(memoryview(buf)[pos : end - 2]) != buf[end - 2] | buf[end - 1] << 8:
                if pos != tail:
                    st.crc16_errors += 1
                    st.resync_bytes += 1
                pos += 1
                continue
            out.append(self._accept(buf, pos, length))
            st.overlaps += pos == tail
            # a frame that lost a byte borrows the next frame's SOF as its last CRC byte
            # (when that CRC byte was 0xA5); so a frame may start on the last byte
            pos = end - 1 if buf[end - 1] == SOF else end
            tail = end - 1
        del buf[:pos]
        self.tail_at = tail - pos
        return out

    @property
    def pending(self) -> int:
        """Bytes buffered that no frame or resync count has claimed yet (a last CRC byte
        kept for a rescan is already claimed)."""
        return len(self.buf) - (self.tail_at == 0 and len(self.buf) > 0)

    def _complete_frame_after(self, start: int) -> int | None:
        """Where the first complete frame with both CRCs good starts at or after ``start``
        in the buffer (None: there is none)."""
        buf = self.buf
        i = buf.find(SOF, start)
        while 0 <= i <= len(buf) - OVERHEAD:
            length = buf[i + 1] | buf[i + 2] << 8
            end = i + length + OVERHEAD
            if (
                length <= MAX_PAYLOAD
                and end <= len(buf)
                and crc8_dji(memoryview(buf)[i : i + 4]) == buf[i + 4]
                and crc16_mcrf4xx(memoryview(buf)[i : end - 2]) == buf[end - 2] | buf[end - 1] << 8
            ):
                return i
            i = buf.find(SOF, i + 1)
        return None

    def _accept(self, buf: bytearray, pos: int, length: int) -> Frame:
        seq = buf[pos + 3]
        if self.next_seq is not None:
            self.stats.drops += (seq - self.next_seq) & 0xFF
        self.next_seq = (seq + 1) & 0xFF
        self.stats.frames += 1
        cmd = buf[pos + 5] | buf[pos + 6] << 8
        return Frame(seq, cmd, bytes(buf[pos + 7 : pos + 7 + length]))

    def messages(self, data: bytes) -> list[tuple[Frame, Message]]:
        """:meth:`feed`, then decode each frame; unknown or mis-sized ones are counted in
        ``stats.unknown`` and skipped."""
        out = []
        for frame in self.feed(data):
            try:
                out.append((frame, decode_message(frame.cmd, frame.payload)))
            except (KeyError, ValueError):
                self.stats.unknown += 1
        return out
