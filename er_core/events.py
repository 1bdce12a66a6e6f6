"""Event packets: the one event dtype, validation, time slicing and windows.

An event packet is a 1-D numpy structured array of :data:`EVENTS_DTYPE`, sorted by ``t``
(non-decreasing; equal timestamps are allowed, as a sensor emits them). Slicing and window
iteration use binary search on ``t`` and return views, never copies.

Design notes: ``events["t"]`` of a packet is a strided view (17-byte records), and numpy
makes a contiguous copy of a strided array before ``searchsorted`` or a comparison
reduction: ~1 ms per million events, paid on every slice of a long recording. The binary
search and the validity scan are therefore small compiled loops that read the view in
place; the error messages still come from the numpy path, which runs only on failure.
"""

from __future__ import annotations

from collections.abc import Iterator, Sequence

import numba
import numpy as np

EVENTS_DTYPE = np.dtype([("t", "<i8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])
"""t [us] int64, x column [px] uint16, y row [px] uint16, p polarity uint8 (1 = ON, 0 = OFF)."""


@numba.njit(cache=True, nogil=True)
def _searchsorted_left(a, values, out):  # pragma: no cover - compiled
    n = a.shape[0]
    for j in range(values.shape[0]):
        lo, hi = 0, n
        v = values[j]
        while lo < hi:
            mid = (lo + hi) >> 1
            if a[mid] < v:
                lo = mid + 1
            else:
                hi = mid
        out[j] = lo


def searchsorted_left(a: np.ndarray, values) -> np.ndarray:
    """``np.searchsorted(a, values, side="left")`` as (k,) int64, for a sorted 1-D int64
    array that may be a strided view (``events["t"]``), without copying it."""
    v = np.atleast_1d(np.asarray(values, np.int64))
    out = np.empty(v.size, np.int64)
    if a.dtype != np.int64 or a.ndim != 1:
        out[:] = np.searchsorted(a, v, side="left")
        return out
    _searchsorted_left(a, v.ravel(), out)
    return out


@numba.njit(cache=True, nogil=True)
def _packet_ok(t, x, y, p, width, height):  # pragma: no cover - compiled
    bad = False
    for i in range(1, t.shape[0]):
        bad |= t[i] < t[i - 1]
    for i in range(t.shape[0]):
        bad |= (x[i] >= width) | (y[i] >= height) | (p[i] > 1)
    return not bad


def make_events(t_us, x, y, p) -> np.ndarray:
    """Pack column arrays into an :data:`EVENTS_DTYPE` packet (no sorting, no validation)."""
    t_us = np.asarray(t_us)
    out = np.empty(t_us.shape[0], dtype=EVENTS_DTYPE)
    out["t"] = t_us
    out["x"] = x
    out["y"] = y
    out["p"] = p
    return out


def empty_events() -> np.ndarray:
    """A packet with no events."""
    return np.empty(0, dtype=EVENTS_DTYPE)


def validate_events(
    events: np.ndarray,
    width: int | None = None,
    height: int | None = None,
    *,
    name: str = "events",
) -> np.ndarray:
    """Check an event packet and return it unchanged.

    Args:
        events: packet to check.
        width, height: sensor size [px]; when given, coordinates must lie inside it.
        name: what to call the packet in error messages (a file name, say).

    Raises:
        TypeError: not a numpy array.
        ValueError: wrong dtype, not 1-D, unsorted timestamps, coordinates outside the
            sensor, or a polarity other than 0/1. The message names the first bad index.
    """
    if not isinstance(events, np.ndarray):
        raise TypeError(f"{name}: expected a numpy structured array, got {type(events).__name__}")
    if events.dtype != EVENTS_DTYPE:
        raise ValueError(
            f"{name}: dtype {events.dtype} is not EVENTS_DTYPE {EVENTS_DTYPE} "
            "(fields t<i8, x<u2, y<u2, p u1 in this order)"
        )
    if events.ndim != 1:
        raise ValueError(f"{name}: expected a 1-D packet, got shape {events.shape}")
    if events.size == 0:
        return events
    # one compiled scan of the view; the numpy checks below only name the first bad event
    t = events["t"]
    big = np.iinfo(np.int64).max
    w = big if width is None else int(width)
    h = big if height is None else int(height)
    if _packet_ok(t, events["x"], events["y"], events["p"], w, h):
        return events
    if (t[1:] < t[:-1]).any():
        i = int(np.flatnonzero(t[1:] < t[:-1])[0]) + 1
        raise ValueError(
            f"{name}: timestamps not sorted: t[{i}]={int(t[i])} < t[{i - 1}]={int(t[i - 1])} [us]"
        )
    for field, limit, label in (("x", width, "width"), ("y", height, "height")):
        if limit is not None and int(events[field].max()) >= limit:
            i = int(np.flatnonzero(events[field] >= limit)[0])
            raise ValueError(
                f"{name}: {field}[{i}]={int(events[field][i])} outside the sensor ({label}={limit})"
            )
    if int(events["p"].max()) > 1:
        i = int(np.flatnonzero(events["p"] > 1)[0])
        raise ValueError(f"{name}: p[{i}]={int(events['p'][i])} is not a polarity (0 or 1)")
    return events


def slice_time(events: np.ndarray, t0_us: int, t1_us: int) -> np.ndarray:
    """Events with ``t0_us <= t < t1_us``, as a view (binary search on sorted ``t``)."""
    if t1_us < t0_us:
        raise ValueError(f"{t1_us=} must be >= {t0_us=}")
    i0, i1 = searchsorted_left(events["t"], [t0_us, t1_us])
    return events[i0:i1]


def window_bounds(events: np.ndarray, t0_us: int, window_us: int, n: int) -> np.ndarray:
    """Index bounds of ``n`` consecutive windows starting at ``t0_us``: (n + 1,) int64."""
    edges = t0_us + window_us * np.arange(n + 1, dtype=np.int64)
    return searchsorted_left(events["t"], edges)


def iter_windows(
    events: np.ndarray,
    window_us: int,
    *,
    t0_us: int | None = None,
    t1_us: int | None = None,
) -> Iterator[tuple[int, np.ndarray]]:
    """Yield ``(t_start_us, view)`` for consecutive half-open windows of ``window_us``.

    Windows start at ``t0_us`` (default: the first event) and cover up to ``t1_us`` (default:
    just past the last event); empty windows are yielded too, so time stays regular.
    """
    if window_us <= 0:
        raise ValueError(f"{window_us=} must be > 0")
    if events.size == 0 and (t0_us is None or t1_us is None):
        return
    start = int(events["t"][0]) if t0_us is None else int(t0_us)
    stop = int(events["t"][-1]) + 1 if t1_us is None else int(t1_us)
    n = max(0, -(-(stop - start) // window_us))
    bounds = window_bounds(events, start, window_us, n)
    for k in range(n):
        yield start + k * window_us, events[bounds[k] : bounds[k + 1]]


def merge_sorted(packets: Sequence[np.ndarray]) -> np.ndarray:
    """Merge time-sorted packets into one sorted packet (stable: ties keep packet order).

    Raises:
        ValueError: a packet has the wrong dtype or is not sorted.
    """
    for i, pk in enumerate(packets):
        validate_events(pk, name=f"packets[{i}]")
    nonempty = [pk for pk in packets if pk.size]
    if not nonempty:
        return empty_events()
    if len(nonempty) == 1:
        return nonempty[0].copy()
    out = np.concatenate(nonempty)
    order = np.argsort(out["t"], kind="stable")
    return out[order]
