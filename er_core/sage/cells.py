"""Memory cells: the packed per-cell state, and the per-event passes that find the cells of
bearings, read the state (explain) and write it (absorb); each compiled, with its numpy
reference.

Design notes: writing 200k events into a 2M-cell memory is scattered read-modify-write.
numpy needs one gather and one scatter per field plus one pass per time bin for the fired
bits (about 4 ms per 200k events here); a compiled loop does it in one pass (about 0.5 ms).
The numpy version is the reference the tests compare against.

Cell state (uint64): low 32 bits = bins in which the cell fired, bit k = k bins before the
newest bin; high 32 bits = that newest bin + 2**30. A cell that never fired is all zeros, so
the memory arrays start as untouched zero pages: a 360-degree field of regard costs resident
memory only where the camera has looked.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from er_core.sage.grid import PolarGrid, SphereGrid

OFFSET = 2**30
LOW = np.uint64(0xFFFFFFFF)
NEVER = np.int32(-OFFSET)  # "never" as a bin: encodes as 0 in the packed state
_OFFSET64 = np.int64(OFFSET)


def pack_state(last_bin: np.ndarray, fired: np.ndarray) -> np.ndarray:
    """Packed states (uint64) of newest bins (int64) and fired bits (uint32)."""
    return ((np.asarray(last_bin, np.int64) + _OFFSET64).astype(np.uint64) << np.uint64(32)) | (
        np.asarray(fired).astype(np.uint64)
    )


def unpack_state(state: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """(last_bin int64, fired uint32) of packed cell states."""
    last_bin = (state >> np.uint64(32)).astype(np.int64) - _OFFSET64
    return last_bin, (state & LOW).astype(np.uint32)


def aligned_bits(bits: np.ndarray, lag: np.ndarray) -> np.ndarray:
    """Shift bin bitmasks by ``lag`` bins (bit k = k bins before the reference bin); bins that
    fall out of the 32-bin ring drop off."""
    lag = np.asarray(lag)
    out = np.left_shift(bits, np.clip(lag, 0, 31).astype(np.uint32))
    out[np.broadcast_to(lag >= 32, out.shape)] = 0
    return out


def persistence_ratio(
    state: np.ndarray,
    observed: np.ndarray,
    cells: np.ndarray,
    coarse: np.ndarray,
    b_now: int,
    n_bins: int,
    min_obs: int,
) -> tuple[np.ndarray, np.ndarray]:
    """Persistence ratio (n,) float32 of valid cells at bin ``b_now``, and whether it is
    trusted (n,) bool: ``|fired & observed| / |observed|`` over the newest ``n_bins`` bins,
    trusted from ``min_obs`` observed bins.

    Args:
        state: (cells,) packed fired bins; observed: (coarse,) packed observed-moving bins.
        cells, coarse: (n,) fine and coarse cell of each bearing (all valid).
    """
    last_bin, fired = unpack_state(state[cells])
    fired = aligned_bits(fired, b_now - last_bin)
    last_obs, obs = unpack_state(observed[coarse])
    obs = aligned_bits(obs, b_now - last_obs)
    obs &= np.uint32((1 << n_bins) - 1)
    n_obs = np.bitwise_count(obs)
    p = np.bitwise_count(fired & obs).astype(np.float32) / np.maximum(n_obs, 1)
    return p, n_obs >= min_obs


# ----------------------------------------------------------------------------- bearing -> cells
@numba.njit(cache=True, nogil=True)
def _bearing_cells_jit(az, el, f_az0, f_el0, f_inv_cell, f_rows, f_span_in, f_scale, f_off,
                       c_az0, c_el1, c_inv_daz, c_inv_del, c_naz, c_nel, wrap_f, wrap_c,
                       cells, coarse):  # pragma: no cover  # fmt: skip
    two_pi = np.float32(2 * np.pi)
    for i in range(az.shape[0]):
        a = az[i]
        e = el[i]
        d = a - f_az0
        if wrap_f:
            d = d - two_pi * np.floor(d / two_pi)
        rf = (e - f_el0) * f_inv_cell
        if rf >= 0 and rf < f_rows and d >= 0 and d < f_span_in:
            r = np.int64(rf)
            cells[i] = f_off[r] + np.int64(d * f_scale[r])
        else:
            cells[i] = -1
        dc = a - c_az0
        if wrap_c:
            dc = dc - two_pi * np.floor(dc / two_pi)
        cf = dc * c_inv_daz
        rc = (c_el1 - e) * c_inv_del
        if cf >= 0 and cf < c_naz and rc >= 0 and rc < c_nel:
            coarse[i] = np.int64(rc) * c_naz + np.int64(cf)
        else:
            coarse[i] = -1


def bearing_cells(
    grid: SphereGrid, polar: PolarGrid, az: np.ndarray, el: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Fine (:class:`SphereGrid`) and coarse (:class:`PolarGrid`) cell of every bearing in
    one compiled pass; equal to ``grid.index(az, el), polar.index(az, el)`` (tested)."""
    az = np.ascontiguousarray(az, np.float32)
    el = np.ascontiguousarray(el, np.float32)
    cells = np.empty(az.size, np.int64)
    coarse = np.empty(az.size, np.int64)
    wrap_f = grid.az0 < -math.pi or grid.az0 + grid.span_az > math.pi
    wrap_c = polar.az0 < -math.pi or polar.az0 + polar.span_az > math.pi
    _bearing_cells_jit(
        az, el, np.float32(grid.az0), np.float32(grid.el0), np.float32(1.0 / grid.cell_rad),
        grid.n_rows, grid.span_in32, grid.row_scale32, grid.row_start,
        np.float32(polar.az0), np.float32(polar.el1), np.float32(1.0 / polar.d_az),
        np.float32(1.0 / polar.d_el), polar.n_az, polar.n_el, wrap_f, wrap_c, cells, coarse,
    )  # fmt: skip
    return cells, coarse


# ----------------------------------------------------------------------------- explain
def explain_events_numpy(
    cells, coarse, bounds, state, obs, protect, moving_bins, hot, b_first, n_bins, thr, min_obs
):
    """Reference: per event, the prior persistence ratio of its cell, whether the ratio is
    trusted, and whether the memory explains the event as background.

    Args:
        cells, coarse: (n,) fine / coarse cell (-1 outside the field), time-sorted events.
        bounds: (nb + 1,) event bounds of bins ``b_first ..``; state/obs: packed rings;
        protect: (cells,) int32 protection (bin - NEVER, 0 = never); moving_bins: (nb,) bool;
        hot: (n,) bool hot-pixel events; n_bins, thr, min_obs: persistence parameters.

    Returns:
        p: (n,) float32, known: (n,) bool, explained: (n,) bool.
    """
    n = cells.size
    ev_bin = np.repeat(np.arange(b_first, b_first + bounds.size - 1), np.diff(bounds))
    b_now = np.int64(b_first - 1)
    c = np.where(cells >= 0, cells, 0)
    q = np.where(coarse >= 0, coarse, 0)
    st = state[c]
    lag = np.minimum(np.uint64(b_now + OFFSET) - np.minimum(st >> np.uint64(32), np.uint64(
        b_now + OFFSET)), np.uint64(63))  # fmt: skip
    fired = ((st & LOW) << lag) & LOW
    ob = obs[q]
    lag_o = np.minimum(np.uint64(b_now + OFFSET) - np.minimum(ob >> np.uint64(32), np.uint64(
        b_now + OFFSET)), np.uint64(63))  # fmt: skip
    seen = ((ob & LOW) << lag_o) & LOW & np.uint64((1 << n_bins) - 1)
    n_obs = np.bitwise_count(seen)
    valid = (cells >= 0) & (coarse >= 0)
    p = np.bitwise_count(fired & seen).astype(np.float32) / np.maximum(n_obs, 1)
    p = np.where(valid, p, np.float32(0))
    known = (n_obs >= min_obs) & valid
    protected = protect[c].astype(np.int64) - OFFSET >= ev_bin
    moving = moving_bins[ev_bin - b_first] if n else np.zeros(0, bool)
    explained = (cells >= 0) & known & (p >= thr) & moving & ~protected & ~hot
    return p, known, explained


@numba.njit(cache=True, nogil=True)
def _explain_jit(cells, coarse, bounds, state, obs, protect, moving_bins, hot, b_first,
                 n_bins, thr, min_obs, p, known, explained):  # pragma: no cover  # fmt: skip
    low = np.uint64(0xFFFFFFFF)
    ring = np.uint64((1 << n_bins) - 1)
    hi_now = np.uint64(b_first - 1 + OFFSET)
    for k in range(bounds.shape[0] - 1):
        b = b_first + k
        mov = moving_bins[k]
        for i in range(bounds[k], bounds[k + 1]):
            c = cells[i]
            q = coarse[i]
            p[i] = 0.0
            known[i] = False
            explained[i] = False
            if c < 0 or q < 0:
                continue
            s = state[c]
            hi = min(s >> np.uint64(32), hi_now)
            lag = min(hi_now - hi, np.uint64(63))
            f = ((s & low) << lag) & low
            o = obs[q]
            hi_o = min(o >> np.uint64(32), hi_now)
            lag_o = min(hi_now - hi_o, np.uint64(63))
            seen = ((o & low) << lag_o) & low & ring
            n_obs = 0
            n_both = 0
            x = seen
            while x:
                x &= x - np.uint64(1)
                n_obs += 1
            x = seen & f
            while x:
                x &= x - np.uint64(1)
                n_both += 1
            pi = np.float32(n_both) / np.float32(max(n_obs, 1))
            p[i] = pi
            kn = n_obs >= min_obs
            known[i] = kn
            protected = np.int64(protect[c]) - OFFSET >= b
            explained[i] = kn and pi >= thr and mov and not protected and not hot[i]


def explain_events(
    cells, coarse, bounds, state, obs, protect, moving_bins, hot, b_first, n_bins, thr,
    min_obs,
):  # fmt: skip
    """Compiled :func:`explain_events_numpy` (one pass over the events)."""
    n = cells.size
    p = np.empty(n, np.float32)
    known = np.empty(n, np.bool_)
    explained = np.empty(n, np.bool_)
    _explain_jit(cells, coarse, bounds.astype(np.int64), state, obs, protect,
                 moving_bins, hot, int(b_first), int(n_bins), np.float32(thr),
                 int(min_obs), p, known, explained)  # fmt: skip
    return p, known, explained


# ----------------------------------------------------------------------------- absorb
def update_cells_numpy(
    state: np.ndarray,
    count: np.ndarray,
    cells: np.ndarray,
    bounds: np.ndarray,
    b_first: int,
    b_last: int,
    gain: float,
) -> None:
    """Reference: age each touched cell's fired bits to ``b_last``, set the bit of each
    event's bin, add ``gain`` to its count.

    Args:
        state: (cells,) uint64 packed state, updated in place.
        count: (cells,) float32 scaled counts, updated in place.
        cells: (n,) int64 cell of each event (all valid), time-sorted.
        bounds: (nb + 1,) event index bounds of bins ``b_first .. b_last``.
    """
    if cells.size == 0:
        return
    # duplicates of a cell write equal values, so no reduction to unique cells is needed
    old = state[cells]
    hi = np.uint64(b_last + OFFSET)
    lag = np.minimum(hi - (old >> np.uint64(32)), np.uint64(63))
    state[cells] = (hi << np.uint64(32)) | (((old & LOW) << lag) & LOW)
    for k in np.flatnonzero(bounds[1:] > bounds[:-1]):
        lag_k = b_last - (b_first + int(k))
        if lag_k < 32:
            state[cells[bounds[k] : bounds[k + 1]]] |= np.uint64(1 << lag_k)
    np.add.at(count, cells, np.float32(gain))


def absorb_events_numpy(state, count, cells, bounds, protect, hot, b_first, b_last, gain):
    """Reference: :func:`update_cells_numpy` over the events that are in the field, not hot
    and whose cell is not protected at the event's bin."""
    ev_bin = np.repeat(np.arange(b_first, b_first + bounds.size - 1), np.diff(bounds))
    c = np.where(cells >= 0, cells, 0)
    ok = (cells >= 0) & ~hot & (protect[c].astype(np.int64) - OFFSET < ev_bin)
    sub = np.concatenate([[0], np.cumsum(ok)])[bounds]
    update_cells_numpy(state, count, cells[ok], sub, b_first, b_last, gain)


@numba.njit(cache=True, nogil=True)
def _absorb_jit(
    state, count, cells, bounds, protect, hot, b_first, b_last, gain
):  # pragma: no cover
    hi = np.uint64(b_last + OFFSET)
    low = np.uint64(0xFFFFFFFF)
    for k in range(bounds.shape[0] - 1):
        b = b_first + k
        lag_k = b_last - b
        bit = np.uint64(1) << np.uint64(lag_k) if lag_k < 32 else np.uint64(0)
        for i in range(bounds[k], bounds[k + 1]):
            c = cells[i]
            if c < 0 or hot[i] or np.int64(protect[c]) - OFFSET >= b:
                continue
            s = state[c]
            lag = hi - (s >> np.uint64(32))
            f = s & low
            if lag > np.uint64(63):
                f = np.uint64(0)
            elif lag > np.uint64(0):
                f = (f << lag) & low
            state[c] = (hi << np.uint64(32)) | f | bit
            count[c] += gain


def absorb_events(state, count, cells, bounds, protect, hot, b_first, b_last, gain):
    """Compiled :func:`absorb_events_numpy` (one pass, no masks)."""
    _absorb_jit(state, count, cells, bounds.astype(np.int64), protect, hot, int(b_first),
                int(b_last), np.float32(gain))  # fmt: skip
