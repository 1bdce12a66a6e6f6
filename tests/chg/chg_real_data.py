"""Readers for the third-party real recordings in ``../shared/data/real`` (test-only).

Nothing is copied into the repository: the files are read in place and tests skip when the
folder is absent. Formats (see the folder's README): MATLAB v5 beacon streams
(``event_t`` in seconds), and ROS 2 sqlite bags of ``event_camera_msgs/EventPacket`` with
an EVT3 payload (CDR alignment counted from the end of the 4-byte encapsulation header).
"""

from __future__ import annotations

import sqlite3
import struct
from pathlib import Path

import numpy as np

REAL_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data" / "real"


def load_beacon_us(name: str) -> tuple[np.ndarray, np.ndarray]:
    """(t_us int64 sorted, p uint8 1 = ON) of a beacon .mat file (e.g. '504hz_30m')."""
    from scipy.io import loadmat

    mat = loadmat(REAL_DIR / "beacon_led_anu" / f"{name}.mat")
    t_us = np.rint(np.asarray(mat["event_t"], dtype=np.float64).ravel() * 1e6).astype(np.int64)
    order = np.argsort(t_us, kind="stable")
    p = (np.asarray(mat["event"]).ravel() > 0).astype(np.uint8)
    return t_us[order], p[order]


def _cdr_events(blob: bytes) -> bytes:
    body = memoryview(blob)[4:]  # alignment is relative to the end of the encapsulation header
    pos = 8  # stamp: int32 sec, uint32 nanosec

    def align(p: int, n: int) -> int:
        return (p + n - 1) // n * n

    (n,) = struct.unpack_from("<I", body, pos)
    pos += 4 + n  # frame_id (length includes the NUL)
    pos = align(pos, 4) + 8  # height, width
    pos = align(pos, 8) + 16  # seq, time_base
    (n,) = struct.unpack_from("<I", body, pos)
    pos += 4 + n  # encoding
    pos += 1  # is_bigendian
    pos = align(pos, 4)
    (n,) = struct.unpack_from("<I", body, pos)
    pos += 4
    return bytes(body[pos : pos + n])


def decode_evt3(words: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Vectorised EVT3 CD decoding: (t_us int64, x int64, y int64, p uint8 1 = ON), time
    order of the stream (the polarity is bit 11 of ADDR_X and of VECT_BASE_X)."""
    kind = words >> 12
    val = (words & 0x0FFF).astype(np.int64)
    idx = np.arange(words.size)

    def last(mask: np.ndarray, values: np.ndarray) -> np.ndarray:
        pos = np.where(mask, idx, -1)
        pos = np.maximum.accumulate(pos)
        out = np.where(pos >= 0, values[np.maximum(pos, 0)], 0)
        return out

    t_high = last(kind == 0x8, val)
    # unroll the 24-bit TIME_HIGH wrap (only TIME_HIGH wraps; TIME_LOW may step back)
    th_words = val[kind == 0x8]
    wraps = np.concatenate([[0], np.cumsum(np.diff(th_words) < -2048)])
    wrap_at = np.zeros(words.size, dtype=np.int64)
    wrap_at[kind == 0x8] = wraps
    wrap = last(kind == 0x8, wrap_at)
    t_low = last(kind == 0x6, val)
    t = (wrap << 24) + (t_high << 12) + t_low
    y = last(kind == 0x0, val & 0x7FF)
    # single events (ADDR_X)
    single = kind == 0x2
    xs, ys, ts = [val[single] & 0x7FF], [y[single]], [t[single]]
    ps = [(val[single] >> 11) & 1]
    # vectors: base from the last VECT_BASE_X plus 12 / 8 per earlier vector since it
    is_base = kind == 0x3
    step = np.where(kind == 0x4, 12, np.where(kind == 0x5, 8, 0))
    cum = np.cumsum(step) - step  # steps strictly before each word
    base_val = last(is_base, val & 0x7FF)
    base_pol = last(is_base, (val >> 11) & 1)
    base_cum = last(is_base, np.cumsum(step))
    base_now = base_val + (cum - base_cum)
    for code, nbits in ((0x4, 12), (0x5, 8)):
        sel = np.flatnonzero(kind == code)
        bits = (val[sel, None] >> np.arange(nbits)) & 1
        r, c = np.nonzero(bits)
        xs.append(base_now[sel][r] + c)
        ys.append(y[sel][r])
        ts.append(t[sel][r])
        ps.append(base_pol[sel][r])
    x_all, y_all, t_all, p_all = (np.concatenate(a) for a in (xs, ys, ts, ps))
    order = np.argsort(t_all, kind="stable")
    return t_all[order], x_all[order], y_all[order], p_all[order].astype(np.uint8)


def load_bag_events(relative: str) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t_us, x, y, p) of every CD event of a ROS 2 EVT3 bag under REAL_DIR."""
    con = sqlite3.connect(f"file:{REAL_DIR / relative}?mode=ro", uri=True)
    try:
        blobs = [row[0] for row in con.execute("SELECT data FROM messages ORDER BY timestamp")]
    finally:
        con.close()
    payload = b"".join(_cdr_events(b) for b in blobs)
    words = np.frombuffer(payload[: len(payload) // 2 * 2], dtype="<u2").astype(np.int64)
    return decode_evt3(words)


FLICKER_BAG = "ros_event_camera/event_camera_py/test_events_1/test_events_1.db3"
NEGATIVE_BAG = (
    "ros_event_camera/event_camera_codecs/test_data_evt3_trigger/test_data_evt3_trigger_0.db3"
)
