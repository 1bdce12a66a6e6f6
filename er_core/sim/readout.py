"""The window's packed events and the sensor's output stage: one sort, the pixels' dead time.

Every event source writes its events into one buffer as uint64 keys (:func:`pack`; in
compiled code :func:`pack_one`), time first, so that one sort orders the window; the dead
time then runs over the sorted keys and unpacks the kept ones into ``EVENTS_DTYPE`` columns.
"""

from __future__ import annotations

import numba
import numpy as np

# the key's layout (:func:`pack`), as uint64 so that numba keeps the arithmetic in uint64
T_SHIFT = np.uint64(25)  # time bits start here
BYPASS_BIT = np.uint64(1 << 24)  # flag: skip the dead-time filter
_SY = np.uint64(12)
_SX = np.uint64(1)
_MX = np.uint64(0x7FF)
_MY = np.uint64(0xFFF)
_ONE = np.uint64(1)


def pack(t_rel, x, y, p, bypass=0) -> np.ndarray:
    """Pack events into uint64 keys: ``t_rel << 25 | bypass << 24 | y << 12 | x << 1 | p``.

    One word per event makes the sort a single scatter and keeps the order canonical
    (time first). Needs ``x < 2048``, ``y < 4096`` and ``0 <= t_rel < 2**39`` [us]. The
    bypass bit (set for background activity only) skips the dead-time filter.
    """
    t = np.asarray(t_rel).astype(np.uint64)
    return (
        (t << T_SHIFT)
        | (np.asarray(y).astype(np.uint64) << _SY)
        | (np.asarray(x).astype(np.uint64) << _SX)
        | np.asarray(p).astype(np.uint64)
        | (np.asarray(bypass).astype(np.uint64) << np.uint64(24))
    )


def unpack(keys: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """(t_rel int64, x uint16, y uint16, p uint8) of packed keys (the bypass bit dropped)."""
    k = np.asarray(keys, np.uint64)
    return (
        (k >> T_SHIFT).astype(np.int64),
        ((k >> _SX) & np.uint64(0x7FF)).astype(np.uint16),
        ((k >> _SY) & np.uint64(0xFFF)).astype(np.uint16),
        (k & np.uint64(1)).astype(np.uint8),
    )


@numba.njit(cache=True, inline="always")
def pack_one(t_rel, x, y, p):
    """:func:`pack` of one event in compiled code: ``t_rel`` uint64 [us], integer ``x``, ``y``,
    ``p`` (no bypass bit)."""
    return (t_rel << T_SHIFT) | (np.uint64(y) << _SY) | (np.uint64(x) << _SX) | p


@numba.njit(cache=True, nogil=True)
def counting_sort(keys: np.ndarray, window_us: int, first: np.ndarray) -> np.ndarray:
    """Packed events stably sorted by time (counting sort on integer microseconds).

    ``first`` is an int32 scratch array of at least ``window_us + 1`` entries (reused
    across windows: a fresh 400 kB allocation per window costs page faults).
    """
    n = keys.shape[0]
    first[: window_us + 1] = 0
    for i in range(n):
        first[np.int64(keys[i] >> T_SHIFT) + 1] += 1
    for k in range(window_us):
        first[k + 1] += first[k]
    out = np.empty(n, np.uint64)
    for i in range(n):
        k = np.int64(keys[i] >> T_SHIFT)
        out[first[k]] = keys[i]
        first[k] += 1
    return out


@numba.njit(cache=True, nogil=True)
def refractory_pack_kernel(
    keys: np.ndarray,  # (n,) uint64 packed events, time-sorted
    t0_us: int,
    refractory_us: int,
    width: int,
    last_t: np.ndarray,  # (H * W,) int64 time of each pixel's last event [us], updated
    out_t: np.ndarray,
    out_x: np.ndarray,
    out_y: np.ndarray,
    out_p: np.ndarray,
) -> int:
    """Drop events inside a pixel's dead time, in time order; unpack the kept ones.

    Events with the bypass bit pass untouched and do not reset the pixel's dead time.
    """
    m = 0
    for j in range(keys.shape[0]):
        key = keys[j]
        t = np.int64(key >> T_SHIFT) + t0_us
        x = np.int64((key >> _SX) & _MX)
        y = np.int64((key >> _SY) & _MY)
        if not key & BYPASS_BIT:
            pix = y * width + x
            if t - last_t[pix] < refractory_us:
                continue
            last_t[pix] = t
        out_t[m] = t
        out_x[m] = x
        out_y[m] = y
        out_p[m] = key & _ONE
        m += 1
    return m


def refractory_reference(t_us, x, y, width, refractory_us, last_t):
    """Python reference of the dead-time filter on time-sorted events: keep mask."""
    keep = np.zeros(t_us.size, bool)
    last = {}
    for i in range(t_us.size):
        pix = int(y[i]) * width + int(x[i])
        prev = last.get(pix, int(last_t[pix]))
        if int(t_us[i]) - prev >= refractory_us:
            keep[i] = True
            last[pix] = int(t_us[i])
    return keep
