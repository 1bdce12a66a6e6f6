"""GBL1 codec: CRC check values, the protocol page's golden frame, every message's round
trip, the decoder's resync rule on hand-built faults, and the quaternion formulas of the
MAVLink link (pure functions, no pymavlink needed)."""

from __future__ import annotations

import math
import struct

import numpy as np
import pytest

from er_core.gimbal import gbl1
from er_core.gimbal.crc import CRC8_TABLE, CRC16_TABLE, crc8_dji, crc16_mcrf4xx
from er_core.gimbal.mavlink import quat_to_yaw_pitch, yaw_pitch_to_quat

GOLDEN = bytes.fromhex("a50d0000d30200404 20f00000000000100000000be15".replace(" ", ""))
"""HEARTBEAT, seq 0, t_us 1,000,000, state 1, no errors (the protocol page's example)."""


def test_crc_check_values_and_tables():
    assert crc8_dji(b"123456789") == 0x0B
    assert crc16_mcrf4xx(b"123456789") == 0x6F91
    assert CRC8_TABLE[:4] == (0x00, 0x5E, 0xBC, 0xE2)
    assert CRC16_TABLE[:4] == (0x0000, 0x1189, 0x2312, 0x329B)


def test_golden_heartbeat_frame():
    msg = gbl1.Heartbeat(1_000_000, gbl1.STATE_ACTIVE, 0, 0)
    assert msg.pack() == bytes.fromhex("40420f0000000000 01 0000 0000".replace(" ", ""))
    assert gbl1.Encoder().encode(msg) == GOLDEN
    assert GOLDEN[4] == 0xD3 and GOLDEN[-2:] == b"\xbe\x15"
    ((frame, decoded),) = gbl1.FrameDecoder().messages(GOLDEN)
    assert (frame.seq, frame.cmd, decoded) == (0, gbl1.Heartbeat.CMD, msg)


EXAMPLES = [
    gbl1.Info(1, 0x010203, 500, -3.0, 3.0, -0.25, 1.5, 0b11011),
    gbl1.Heartbeat(2**63 + 5, gbl1.STATE_RELAXED, 65535, 7),
    gbl1.SetTarget(65535, gbl1.MODE_ANGLE_FF, 0.5, -0.25, 1.0, -2.0),
    gbl1.Feedback(123_456_789_012, 0.125, 0.75, -0.5, 0.0, 42, 0xFFFF),
    gbl1.TimeReq(7, -(2**62)),
    gbl1.TimeResp(7, 2**62, 10, 2**64 - 1),
    gbl1.SyncPulse(2**32 - 1, 99, 1),
    gbl1.SetConfig(gbl1.CFG_WATCHDOG_MS, 250.0),
    gbl1.ConfigAck(gbl1.CFG_MAX_RATE, gbl1.ACK_OUT_OF_RANGE),
    gbl1.InfoRequest(),
]
SIZES = {
    "Info": 27,
    "Heartbeat": 13,
    "SetTarget": 19,
    "Feedback": 28,
    "TimeReq": 10,
    "TimeResp": 26,
    "SyncPulse": 13,
    "SetConfig": 6,
    "ConfigAck": 3,
    "InfoRequest": 0,
}


@pytest.mark.parametrize("msg", EXAMPLES, ids=lambda m: type(m).__name__)
def test_every_message_round_trips_with_the_documented_size(msg):
    payload = msg.pack()
    assert len(payload) == SIZES[type(msg).__name__]
    frame = gbl1.encode_frame(msg.CMD, payload, 200)
    assert len(frame) == len(payload) + 9
    ((f, decoded),) = gbl1.FrameDecoder().messages(frame)
    assert f.seq == 200 and decoded == msg


def test_nan_survives_the_wire():
    msg = gbl1.SetTarget(1, gbl1.MODE_RATE, math.nan, math.nan, 0.0, 0.0)
    ((_, back),) = gbl1.FrameDecoder().messages(gbl1.Encoder().encode(msg))
    assert math.isnan(back.yaw) and math.isnan(back.pitch) and back.yaw_rate == 0.0


def test_encoder_seq_wraps_and_gaps_count_as_drops():
    enc, dec = gbl1.Encoder(), gbl1.FrameDecoder()
    frames = [enc.encode(gbl1.Heartbeat(i, 0, 0, 0)) for i in range(300)]
    assert [f[3] for f in frames[254:258]] == [254, 255, 0, 1]
    kept = [f for i, f in enumerate(frames) if i not in (10, 11, 256)]
    out = dec.feed(b"".join(kept))
    assert len(out) == 297 and dec.stats.drops == 3 and dec.stats.crc_errors == 0


def test_oversized_payload_is_refused_when_encoding():
    with pytest.raises(ValueError, match="payload of 257 bytes exceeds 256"):
        gbl1.encode_frame(0x0101, bytes(257), 0)


def test_wrong_payload_size_is_counted_not_decoded():
    dec = gbl1.FrameDecoder()
    bad = gbl1.encode_frame(gbl1.Feedback.CMD, bytes(27), 0)
    unknown = gbl1.encode_frame(0x7777, b"xy", 1)
    assert dec.messages(bad + unknown) == [] and dec.stats.unknown == 2
    with pytest.raises(ValueError, match="Feedback payload of 27 bytes, expected 28"):
        gbl1.decode_message(gbl1.Feedback.CMD, bytes(27))


def test_stray_sof_costs_no_frame():
    enc = gbl1.Encoder()
    a, b = (enc.encode(gbl1.Heartbeat(i, 1, 0, 0)) for i in range(2))
    dec = gbl1.FrameDecoder()
    out = dec.feed(a + b"\xa5" + b + b"\xa5\xa5")
    assert [f.seq for f in out] == [0, 1]
    assert dec.stats.crc8_errors == 1 and dec.stats.drops == 0
    assert dec.stats.resync_bytes == 1  # the trailing pair waits for more bytes


def test_invalid_len_is_rejected_before_waiting_for_bytes():
    """A header with a good crc8 but len 300: one byte dropped at once, the next frame
    (already in the buffer) decodes without waiting for 309 bytes."""
    head = struct.pack("<BHB", gbl1.SOF, 300, 0)
    liar = head + bytes([crc8_dji(head)])
    good = gbl1.Encoder().encode(gbl1.Heartbeat(1, 1, 0, 0))
    dec = gbl1.FrameDecoder()
    assert len(dec.feed(liar + good)) == 1 and dec.stats.len_errors == 1


def test_truncated_frame_then_a_good_one():
    enc = gbl1.Encoder()
    a, b = (enc.encode(gbl1.Feedback(i, 0.1, 0.2, 0, 0, 0, 0)) for i in range(2))
    dec = gbl1.FrameDecoder()
    out = dec.feed(a[:20] + b)  # a's header promises 28 payload bytes: b's bytes complete it
    assert [f.seq for f in out] == [1] and dec.stats.crc16_errors == 1


def test_byte_by_byte_feed_equals_one_feed():
    enc = gbl1.Encoder()
    data = b"".join(enc.encode(m) for m in EXAMPLES)
    dec = gbl1.FrameDecoder()
    out = [f for i in range(len(data)) for f in dec.feed(data[i : i + 1])]
    assert out == gbl1.FrameDecoder().feed(data) and len(out) == len(EXAMPLES)


def test_quaternion_round_trip_is_exact_to_the_zenith():
    """Through float32 quaternions (what the wire carries) the error stays at the float32
    level of a half-angle product, a few microradians, up to and including pitch 90 deg."""
    worst = 0.0
    for yaw in np.radians(np.arange(-179.0, 180.0, 7.0)):
        for pitch in np.radians([-80.0, -30.0, 0.0, 1.5, 45.0, 89.9, 90.0]):
            q = np.float32(yaw_pitch_to_quat(yaw, pitch)).astype(float)
            y2, p2 = quat_to_yaw_pitch(*q)
            err = max(abs(p2 - pitch), abs(math.remainder(y2 - yaw, 2 * math.pi)))
            worst = max(worst, err)
    assert worst < 1e-5
    # zenith: the generic ZYX decode loses yaw; the 2-DoF one keeps it
    y, p = quat_to_yaw_pitch(*yaw_pitch_to_quat(math.radians(30), math.radians(90)))
    assert abs(math.degrees(y) - 30) < 1e-9 and abs(math.degrees(p) - 90) < 1e-9


def test_quaternion_signs_follow_frd():
    """Yaw + right is a positive rotation about z (down); pitch + up about y (right)."""
    _, x, y, z = yaw_pitch_to_quat(0.4, 0.0)
    assert z > 0 and x == 0 and y == 0
    _, x, y, z = yaw_pitch_to_quat(0.0, 0.4)
    assert y > 0 and x == 0 and z == 0


def test_header_crc8_false_positive_does_not_hold_the_frame_behind_it():
    """Regression (found by the fuzz properties): a stray SOF whose made-up header passes
    crc8 (1 in 256) claimed 100 payload bytes and held the good frame behind it until they
    came; a complete frame with both CRCs good now wins at once."""
    head = struct.pack("<BHB", gbl1.SOF, 100, 0)
    good = gbl1.Encoder().encode(gbl1.Heartbeat(1, 1, 0, 0))
    dec = gbl1.FrameDecoder()
    assert [f.cmd for f in dec.feed(head + bytes([crc8_dji(head)]) + good)] == [0x0002]
    assert dec.stats.false_headers == 1 and dec.pending == 0


def test_frame_missing_its_last_byte_does_not_take_the_next_one_with_it():
    """Regression (found by the fuzz properties): a frame that lost its last byte passed its
    CRC when its CRC's high byte was 0xA5, the next frame's SOF standing in for it, and the
    next frame was lost. The decoder now rescans from a frame's last byte when it is 0xA5."""
    enc = gbl1.Encoder()
    first = next(
        f
        for i in range(5000)
        if (f := gbl1.encode_frame(0x0102, struct.pack("<I", i), 0))[-1] == gbl1.SOF
    )
    enc.seq = 1
    second = enc.encode(gbl1.Heartbeat(7, 1, 0, 0))
    dec = gbl1.FrameDecoder()
    out = dec.feed(first[:-1] + second)
    assert [f.seq for f in out] == [0, 1] and dec.stats.overlaps == 1
    # and a frame whose CRC really ends in 0xA5 costs its successor nothing, counts nothing
    dec = gbl1.FrameDecoder()
    assert [f.seq for f in dec.feed(first + second)] == [0, 1]
    assert dec.stats.crc_errors == dec.stats.resync_bytes == dec.stats.overlaps == 0
