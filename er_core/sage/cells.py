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
@numba.njit(cache=True, inline="always")
def _coarse_of(a, e, c_az0, c_el1, c_inv_daz, c_inv_del, c_naz, c_nel, wrap_c):  # pragma: no cover
    dc = a - c_az0
    if wrap_c:
        two_pi = np.float32(2 * np.pi)
        dc = dc - two_pi * np.floor(dc / two_pi)
    cf = dc * c_inv_daz
    rc = (c_el1 - e) * c_inv_del
    if cf >= 0 and cf < c_naz and rc >= 0 and rc < c_nel:
        return np.int64(rc) * c_naz + np.int64(cf)
    return np.int64(-1)


def cell_dtype(grid: SphereGrid | PolarGrid) -> type:
    """The dtype of a window's per-event cell indices: int32 where the grid allows (half
    the bytes that every later pass over the events streams), else int64."""
    return np.int32 if grid.size < 2**31 else np.int64


def grid_args(grid: SphereGrid, polar: PolarGrid, margin: float = 0.0) -> tuple:
    """The fine and coarse grids' constants as the compiled passes of the ``observed`` ring
    take them (one tuple), with the neighbour margin (a fraction of a fine cell)."""
    rc = np.floor((polar.el1 - grid.row_el_rad) / polar.d_el)
    return (
        np.float32(grid.az0), np.float32(grid.el0), np.float32(1.0 / grid.cell_rad),
        grid.n_rows, grid.span_in32, grid.row_scale32, grid.row_start, grid.row_cells,
        grid.row_inv_scale32, grid.row_el32,
        # per fine row: the coarse row of its centre, and coarse columns per fine column
        np.where((rc >= 0) & (rc < polar.n_el), rc, -1).astype(np.int64),
        (grid.row_inv_scale32 / np.float32(polar.d_az)).astype(np.float32),
        np.float32((grid.az0 - polar.az0) / polar.d_az),
        np.float32(polar.az0), np.float32(polar.el1), np.float32(1.0 / polar.d_az),
        np.float32(1.0 / polar.d_el), polar.n_az, polar.n_el,
        grid.az0 < -math.pi or grid.az0 + grid.span_az > math.pi,
        polar.az0 < -math.pi or polar.az0 + polar.span_az > math.pi,
        np.float32(margin),
    )  # fmt: skip


@numba.njit(cache=True, inline="always")
def _centre_coarse(rc, col, col_k, c_off, c_naz):  # pragma: no cover
    """Coarse cell of the centre of fine column ``col`` in a row whose centre is in coarse
    row ``rc`` (-1: none) with ``col_k`` coarse columns per fine column (no wrap)."""
    cf = c_off + (np.float32(col) + np.float32(0.5)) * col_k
    if rc < 0 or cf < 0 or cf >= c_naz:
        return np.int64(-1)
    return rc * c_naz + np.int64(cf)


# Design note: the compiled passes below take the grids' constants as one tuple (grid_args)
# but unpack it before their loops and call helpers with scalars only: an array handed to a
# function per event costs a reference count each time (~100 ns per event).


# Each pass below that maps bearings to coarse cells runs its loop through one call per
# value of the coarse grid's wrap flag (``g[20]``), passed as a constant: LLVM then
# compiles a loop without the general mapping's branches for the common field, which runs
# 2-3x faster than one loop testing the flag per event.


@numba.njit(cache=True, nogil=True)
def _observed_cells_jit(az, el, g, cells, coarse):  # pragma: no cover
    if g[20]:
        _observed_cells_loop(az, el, g, True, cells, coarse)
    else:
        _observed_cells_loop(az, el, g, False, cells, coarse)


@numba.njit(cache=True, nogil=True)
def _observed_cells_loop(az, el, g, wrap_c, cells, coarse):  # pragma: no cover
    f_az0, f_el0, f_inv_cell, f_rows, f_span_in, f_scale, f_off = g[:7]
    f_inv_scale, f_row_el, f_row_coarse, f_col_k, c_off = g[8], g[9], g[10], g[11], g[12]
    c_az0, c_el1, c_inv_daz, c_inv_del, c_naz, c_nel = g[13], g[14], g[15], g[16], g[17], g[18]
    wrap_f = g[19]
    two_pi = np.float32(2 * np.pi)
    half = np.float32(0.5)
    for i in range(az.shape[0]):
        a = az[i]
        e = el[i]
        d = a - f_az0
        if wrap_f:
            d = d - two_pi * np.floor(d / two_pi)
        rf = (e - f_el0) * f_inv_cell
        if not (rf >= 0 and rf < f_rows and d >= 0 and d < f_span_in):
            cells[i] = -1
            coarse[i] = _coarse_of(a, e, c_az0, c_el1, c_inv_daz, c_inv_del, c_naz, c_nel,
                                   wrap_c)  # fmt: skip
            continue
        r = np.int64(rf)
        col = np.int64(d * f_scale[r])
        cells[i] = f_off[r] + col
        if wrap_c:  # a coarse field across the back: the general mapping of the centre
            coarse[i] = _coarse_of(f_az0 + (np.float32(col) + half) * f_inv_scale[r],
                                   f_row_el[r], c_az0, c_el1, c_inv_daz, c_inv_del, c_naz,
                                   c_nel, wrap_c)  # fmt: skip
        else:
            coarse[i] = _centre_coarse(f_row_coarse[r], col, f_col_k[r], c_off, c_naz)


def observed_cells(
    grid: SphereGrid, polar: PolarGrid, az: np.ndarray, el: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """The cells of the memory's ``observed`` ring: the fine cell of every bearing and the
    coarse cell of that fine cell's centre, so that every event of a fine cell books the
    same coarse cell (bearings outside the fine grid keep their own), in one compiled
    pass."""
    az = np.ascontiguousarray(az, np.float32)
    el = np.ascontiguousarray(el, np.float32)
    cells, coarse = np.empty(az.size, cell_dtype(grid)), np.empty(az.size, cell_dtype(polar))
    _observed_cells_jit(az, el, grid_args(grid, polar), cells, coarse)
    return cells, coarse


def neighbour_cells(
    grid: SphereGrid, polar: PolarGrid, az: np.ndarray, el: np.ndarray, margin: float
) -> tuple[np.ndarray, np.ndarray]:
    """For each bearing within ``margin`` (a fraction of a fine cell) of its fine cell's
    nearer edge: the fine cell across that edge and the coarse cell of its centre; -1
    elsewhere (numpy; the explanation's compiled pass finds the same cells itself, only for
    the events their own cell does not explain). An event's anchored bearing is uncertain by
    about a pixel (pixel quantisation, the fast path's rotation bound), so a static point
    near a cell edge fires either cell from one pass to the next."""
    az = np.asarray(az, np.float32)
    el = np.asarray(el, np.float32)
    own = grid.index(az, el)
    alt = np.full(az.size, -1, np.int64)
    ok = own >= 0
    rf = (el - np.float32(grid.el0)) * np.float32(1.0 / grid.cell_rad)
    r = np.clip(rf.astype(np.int64), 0, grid.n_rows - 1)
    d = _rel_az32(az, grid)
    cf = d * grid.row_scale32[r]
    col = cf.astype(np.int64)
    fr, fc = rf - r.astype(np.float32), cf - col.astype(np.float32)
    d_row = np.minimum(fr, np.float32(1) - fr)
    d_col = np.minimum(fc, np.float32(1) - fc)
    near = ok & ((d_row < np.float32(margin)) | (d_col < np.float32(margin)))
    by_row = d_row <= d_col
    r2 = np.where(by_row, np.where(fr < 0.5, r - 1, r + 1), r)
    in_rows = (r2 >= 0) & (r2 < grid.n_rows)
    r2c = np.clip(r2, 0, grid.n_rows - 1)
    c_row = np.minimum((d * grid.row_scale32[r2c]).astype(np.int64), grid.row_cells[r2c] - 1)
    c_col = np.where(fc < 0.5, col - 1, col + 1)
    wraps = grid.az0 < -math.pi or grid.az0 + grid.span_az > math.pi
    in_cols = (c_col >= 0) & (c_col < grid.row_cells[r])
    c_col = np.mod(c_col, grid.row_cells[r]) if wraps else c_col
    c2 = np.where(by_row, c_row, c_col)
    good = near & np.where(by_row, in_rows, in_cols | wraps)
    alt[good] = grid.row_start[r2c[good]] + c2[good]
    alt_coarse = np.full(az.size, -1, np.int64)
    if good.any():
        c_az, c_el = grid.center(alt[good])
        alt_coarse[good] = observed_cells(grid, polar, c_az, c_el)[1]
    return alt, alt_coarse


def _rel_az32(az: np.ndarray, grid: SphereGrid) -> np.ndarray:
    """float32 azimuth from the fine grid's start, as the compiled passes compute it."""
    d = az - np.float32(grid.az0)
    if grid.az0 < -math.pi or grid.az0 + grid.span_az > math.pi:
        two_pi = np.float32(2 * np.pi)
        d = d - two_pi * np.floor(d / two_pi)
    return d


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
    grid: SphereGrid, polar: PolarGrid, az: np.ndarray, el: np.ndarray, of_cell: bool = False
) -> tuple[np.ndarray, np.ndarray]:
    """Fine (:class:`SphereGrid`) and coarse (:class:`PolarGrid`) cell of every bearing in
    one compiled pass; equal to ``grid.index(az, el), polar.index(az, el)`` (tested). With
    ``of_cell``, the coarse cell is that of the fine cell's centre (:func:`observed_cells`)."""
    if of_cell:
        return observed_cells(grid, polar, az, el)
    az = np.ascontiguousarray(az, np.float32)
    el = np.ascontiguousarray(el, np.float32)
    cells = np.empty(az.size, cell_dtype(grid))
    coarse = np.empty(az.size, cell_dtype(polar))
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


# ----------------------------------------------------------------------------- ring "observed"
# The ring of a cell's fired bits advances with its coarse cell's *observations* instead of
# time: slot s of a cell is the s-th bin in which its coarse cell was in view while the
# camera moved (``n_moving``), and a second ring does the same for still bins
# (``n_still``). The packed layout is the time ring's, with the slot in place of the bin.


def _ring_share(state, slot_now, n_bins):
    """(fired count in the newest ``n_bins`` slots up to ``slot_now``, observed slots)."""
    last, bits = unpack_state(state)
    lag = slot_now - last
    fired = aligned_bits(bits, lag) & np.uint32((1 << n_bins) - 1)
    return np.where(lag >= 0, np.bitwise_count(fired), 0), np.minimum(slot_now, n_bins)


def ring_ratio(state: np.ndarray, slot_now: np.ndarray, n_bins: int) -> np.ndarray:
    """Persistence (n,) float32 of packed observed rings: fired / observed slots among the
    newest ``n_bins`` up to ``slot_now`` (0 where nothing was observed)."""
    fired, n_obs = _ring_share(state, slot_now, n_bins)
    return (fired / np.maximum(n_obs, 1)).astype(np.float32)


def _observed_evidence_numpy(cells, coarse, state, still, n_moving, n_still, n_bins, min_obs,
                             still_thr):  # fmt: skip
    """(p, known, source) of valid cells: the ratio over the newest observed moving slots,
    whether it is trusted, and whether the cell fires in ``still_thr`` of its still slots."""
    valid = (cells >= 0) & (coarse >= 0)
    c = np.where(valid, cells, 0)
    q = np.where(valid, coarse, 0)
    n_f, n_obs = _ring_share(state[c], n_moving[q], n_bins)
    s_f, s_obs = _ring_share(still[c], n_still[q], n_bins)
    p = np.where(valid, n_f.astype(np.float32) / np.maximum(n_obs, 1), np.float32(0))
    known = (n_obs >= min_obs) & valid
    source = valid & (s_obs >= min_obs) & (s_f.astype(np.float32) >= np.float32(still_thr) * s_obs)
    return p.astype(np.float32), known, source


def explain_observed_numpy(
    cells, coarse, alt, alt_coarse, bounds, state, still, n_moving, n_still, protect,
    moving_bins, hot, b_first, n_bins, thr, min_obs, still_thr,
):  # fmt: skip
    """Reference of the explanation on the observed rings: like
    :func:`explain_events_numpy`, with the ratio over the cell's newest ``n_bins`` observed
    moving bins; where that is not trusted or below ``thr``, the neighbour across a near
    edge (:func:`neighbour_cells`) stands in when it is trusted and higher; and no event is
    explained where its cell (or the neighbour it read) fires in ``still_thr`` of its newest
    still bins (a source of its own: it fires while the camera does not move).

    Args:
        alt, alt_coarse: (n,) the neighbour cell and its coarse cell (-1: none).
        state, still: (cells,) packed moving / still rings; n_moving, n_still: (coarse,)
            int64 observed-bin counts before this window; the rest as
            :func:`explain_events_numpy`.
    """
    n = cells.size
    ev_bin = np.repeat(np.arange(b_first, b_first + bounds.size - 1), np.diff(bounds))
    args = (state, still, n_moving, n_still, n_bins, min_obs, still_thr)
    p, known, source = _observed_evidence_numpy(cells, coarse, *args)
    own = (cells >= 0) & (coarse >= 0)
    read = own & ~(known & (p >= np.float32(thr)))  # the neighbour is read
    alt, alt_coarse = np.where(read, alt, -1), np.where(read, alt_coarse, -1)
    p2, known2, source2 = _observed_evidence_numpy(alt, alt_coarse, *args)
    use2 = known2 & (p2 > np.where(known, p, np.float32(-1)))
    p, known, source = np.where(use2, p2, p), known | known2, source | source2
    protected = protect[np.where(cells >= 0, cells, 0)].astype(np.int64) - OFFSET >= ev_bin
    moving = moving_bins[ev_bin - b_first] if n else np.zeros(0, bool)
    explained = known & (p >= thr) & moving & ~protected & ~hot & ~source
    return p, known, explained


@numba.njit(cache=True, inline="always")
def _popcount(x):  # pragma: no cover
    """Set bits of a uint64 (SWAR: a dozen operations, no loop over the bits)."""
    x = x - ((x >> np.uint64(1)) & np.uint64(0x5555555555555555))
    x = (x & np.uint64(0x3333333333333333)) + ((x >> np.uint64(2)) & np.uint64(0x3333333333333333))
    x = (x + (x >> np.uint64(4))) & np.uint64(0x0F0F0F0F0F0F0F0F)
    return np.int64((x * np.uint64(0x0101010101010101)) >> np.uint64(56))


@numba.njit(cache=True, inline="always")
def _ring_count(s, slot_now, n_bins):  # pragma: no cover
    """Fired slots among the newest ``n_bins`` up to ``slot_now`` of a packed ring."""
    last = np.int64(s >> np.uint64(32)) - OFFSET
    lag = slot_now - last
    if lag >= n_bins or lag < 0:
        return 0
    return _popcount(((s & np.uint64(0xFFFFFFFF)) << np.uint64(lag)) & np.uint64((1 << n_bins) - 1))


@numba.njit(cache=True, inline="always")
def _is_source(s_state, slots, n_bins, min_obs, still_thr):  # pragma: no cover
    s_obs = min(slots, n_bins)
    return s_obs >= min_obs and np.float32(_ring_count(s_state, slots, n_bins)) >= (
        still_thr * s_obs
    )


@numba.njit(cache=True, inline="always")
def _across_edge(d, rf, r, sc, sc_lo, sc_hi, nc, nc_lo, nc_hi, f_rows, margin, wrap_f):
    """(row, column) of the fine cell across the nearer edge of row ``r`` (row float
    ``rf``, azimuth ``d`` from the grid's start) within ``margin``, or (-1, -1); ``sc*``,
    ``nc*``: the column scale and count of rows r, r - 1 and r + 1."""  # pragma: no cover
    one = np.float32(1.0)
    half = np.float32(0.5)
    cf = d * sc
    col = np.int64(cf)
    fr = rf - np.float32(r)
    fc = cf - np.float32(col)
    d_row = min(fr, one - fr)
    d_col = min(fc, one - fc)
    if d_row >= margin and d_col >= margin:
        return np.int64(-1), np.int64(-1)
    if d_row <= d_col:  # across the nearer row boundary
        r2 = r - 1 if fr < half else r + 1
        if r2 < 0 or r2 >= f_rows:
            return np.int64(-1), np.int64(-1)
        s2, n2 = (sc_lo, nc_lo) if fr < half else (sc_hi, nc_hi)
        return r2, min(np.int64(d * s2), n2 - 1)
    c2 = col - 1 if fc < half else col + 1  # across the nearer column boundary
    if c2 < 0 or c2 >= nc:
        if not wrap_f:
            return np.int64(-1), np.int64(-1)
        c2 = c2 % nc
    return r, c2


@numba.njit(cache=True, inline="always")
def _share(s, slots, n_bins):  # pragma: no cover
    """(fired share, observed slots) of a packed observed ring."""
    n_obs = min(slots, n_bins)
    return np.float32(_ring_count(s, slots, n_bins)) / np.float32(max(n_obs, 1)), n_obs


@numba.njit(cache=True, nogil=True)
def _explain_observed_jit(cells, coarse, az, el, g, *args):  # pragma: no cover
    if g[20]:
        _explain_observed_loop(cells, coarse, az, el, g, True, *args)
    else:
        _explain_observed_loop(cells, coarse, az, el, g, False, *args)


MEMO_SLOTS = 8192  # the explanation's cache of cell evidence (a power of two)


# The explanation's pass. A cell's evidence (share, trusted, source) depends only on the
# memory before the window, and a scanning window's events fall in few cells (a 1.6 M-event
# sweep: 12,000), so it is evaluated once per cell into a direct-mapped cache (keyed by
# cell) and read from there by the cell's other events and by its neighbours'. Without
# ``prior`` (p and known are then not written), an event's neighbour is found only where it
# can explain the event: the event is otherwise explainable and some cell around its own
# explains by itself (:func:`_neighbour_may_explain`, cached per cell).
@numba.njit(cache=True, nogil=True)
def _explain_observed_loop(cells, coarse, az, el, g, wrap_c, bounds, state, still, n_moving,
                           n_still, protect, moving_bins, hot, b_first, n_bins, thr, min_obs,
                           still_thr, prior, p, known, explained):  # pragma: no cover  # fmt: skip
    """:func:`explain_observed`'s pass (see the note above)."""
    f_az0, f_el0, f_inv_cell, f_rows, f_scale, f_off, f_ncol = g[:3] + g[3:4] + g[5:8]
    f_inv_scale, f_row_el, f_row_coarse, f_col_k, c_off = g[8:13]
    c_az0, c_el1, c_inv_daz, c_inv_del, c_naz, c_nel, wrap_f, margin = g[13:20] + g[21:22]
    two_pi = np.float32(2 * np.pi)
    slot_mask = MEMO_SLOTS - 1
    memo_cell = np.full(MEMO_SLOTS, -1, np.int64)
    memo_p = np.empty(MEMO_SLOTS, np.float32)
    # bit 0: trusted, bit 1: a source, bit 2: a neighbour may explain, bit 3: bit 2 is known
    memo_flags = np.empty(MEMO_SLOTS, np.uint8)
    for k in range(bounds.shape[0] - 1):
        b = b_first + k
        mov = moving_bins[k]
        for i in range(bounds[k], bounds[k + 1]):
            c = cells[i]
            q = coarse[i]
            if prior:
                p[i], known[i] = 0.0, False
            explained[i] = False
            if c < 0 or q < 0:
                continue
            pi, kn, src = np.float32(0.0), False, False
            ce, qe = c, q  # the cell read: the event's own, then the neighbour
            for step in range(2):
                slot = ce & slot_mask
                if memo_cell[slot] != ce:
                    pe, n_obs = _share(state[ce], n_moving[qe], n_bins)
                    fe = np.uint8(1) if n_obs >= min_obs else np.uint8(0)
                    if _is_source(still[ce], n_still[qe], n_bins, min_obs, still_thr):
                        fe |= np.uint8(2)
                    memo_cell[slot], memo_p[slot], memo_flags[slot] = ce, pe, fe
                pe, kne, srce = memo_p[slot], memo_flags[slot] & 1 != 0, memo_flags[slot] & 2 != 0
                if step == 1:  # the neighbour: its ratio where trusted and higher
                    if kne and (not kn or pe > pi):
                        pi = pe
                    kn, src = kn or kne, src or srce
                    break
                pi, kn, src = pe, kne, srce
                if (kn and pi >= thr) or margin <= 0:
                    break
                if not prior:  # the neighbour read only where it may explain the event
                    if src or hot[i] or not mov or np.int64(protect[c]) - OFFSET >= b:
                        break
                    fl = memo_flags[slot]
                    if fl & 8 == 0:
                        if _neighbour_may_explain(az[i], el[i], g, wrap_c, state, still,
                                                  n_moving, n_still, n_bins, thr, min_obs,
                                                  still_thr):  # fmt: skip
                            fl |= np.uint8(4)
                        fl |= np.uint8(8)
                        memo_flags[slot] = fl
                    if fl & 4 == 0:
                        break
                d = az[i] - f_az0  # the neighbour across a near edge
                if wrap_f:
                    d = d - two_pi * np.floor(d / two_pi)
                rf = (el[i] - f_el0) * f_inv_cell
                r = np.int64(rf)
                lo, hi = max(r - 1, 0), min(r + 1, f_rows - 1)
                r2, col2 = _across_edge(d, rf, r, f_scale[r], f_scale[lo], f_scale[hi],
                                        f_ncol[r], f_ncol[lo], f_ncol[hi], f_rows, margin,
                                        wrap_f)  # fmt: skip
                if col2 < 0:
                    break
                ce = f_off[r2] + col2
                if wrap_c:
                    a2 = f_az0 + (np.float32(col2) + np.float32(0.5)) * f_inv_scale[r2]
                    qe = _coarse_of(a2, f_row_el[r2], c_az0, c_el1, c_inv_daz, c_inv_del,
                                    c_naz, c_nel, wrap_c)  # fmt: skip
                else:
                    qe = _centre_coarse(f_row_coarse[r2], col2, f_col_k[r2], c_off, c_naz)
                if qe < 0:
                    break
            if prior:
                p[i], known[i] = pi, kn
            explained[i] = (kn and pi >= thr and mov and not hot[i] and not src
                            and np.int64(protect[c]) - OFFSET < b)  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _neighbour_may_explain(a, e, g, wrap_c, state, still, n_moving, n_still, n_bins, thr,
                           min_obs, still_thr):  # pragma: no cover  # fmt: skip
    """Whether a cell that :func:`_across_edge` may give for a bearing ``(a, e)`` (in the
    fine grid) explains by itself: trusted, ratio >= ``thr``, not a source. The cells
    tested are a superset: those beside the bearing's cell in its row, and in the rows
    above and below those its azimuth span overlaps, one more on each side for rounding."""
    f_az0, f_el0, f_inv_cell, f_rows, f_scale, f_off, f_ncol = g[:3] + g[3:4] + g[5:8]
    f_inv_scale, f_row_el, f_row_coarse, f_col_k, c_off = g[8:13]
    c_az0, c_el1, c_inv_daz, c_inv_del, c_naz, c_nel, wrap_f = g[13:20]
    d = a - f_az0
    if wrap_f:
        d = d - np.float32(2 * np.pi) * np.floor(d / np.float32(2 * np.pi))
    r = np.int64((e - f_el0) * f_inv_cell)
    col = np.int64(d * f_scale[r])
    for r2 in range(max(r - 1, 0), min(r + 2, f_rows)):
        n2 = f_ncol[r2]
        if r2 == r:
            lo, hi = col - 1, col + 1
        else:
            k = np.float64(f_scale[r2]) / np.float64(f_scale[r])
            lo = max(np.int64(np.floor(col * k)) - 1, 0)
            hi = min(np.int64(np.floor((col + 1) * k)) + 1, n2 - 1)
        for c2 in range(lo, hi + 1):
            if r2 == r and c2 == col:
                continue
            if c2 < 0 or c2 >= n2:
                if not wrap_f:
                    continue
                c2 = c2 % n2
            if wrap_c:
                a2 = f_az0 + (np.float32(c2) + np.float32(0.5)) * f_inv_scale[r2]
                q2 = _coarse_of(a2, f_row_el[r2], c_az0, c_el1, c_inv_daz, c_inv_del, c_naz,
                                c_nel, wrap_c)  # fmt: skip
            else:
                q2 = _centre_coarse(f_row_coarse[r2], c2, f_col_k[r2], c_off, c_naz)
            if q2 < 0:
                continue
            cell = f_off[r2] + c2
            p2, n_obs = _share(state[cell], n_moving[q2], n_bins)
            src2 = _is_source(still[cell], n_still[q2], n_bins, min_obs, still_thr)
            if n_obs >= min_obs and p2 >= thr and not src2:
                return True
    return False


def explain_observed(
    cells, coarse, az, el, g, bounds, state, still, n_moving, n_still, protect, moving_bins,
    hot, b_first, n_bins, thr, min_obs, still_thr, *, prior=True,
):  # fmt: skip
    """Compiled :func:`explain_observed_numpy` (one pass over the events); the neighbour
    of an event is found from its bearing ``az, el`` and the grids' :func:`grid_args`
    ``g``, only where its own cell does not explain it. Without ``prior``, only
    ``explained`` is computed (p and known are None), at a fraction of the cost: the
    events of a subset (a candidate's) have the same prior run alone."""
    n = cells.size
    p = np.empty(n if prior else 0, np.float32)
    known = np.empty(n if prior else 0, np.bool_)
    explained = np.empty(n, np.bool_)
    _explain_observed_jit(cells, coarse, np.ascontiguousarray(az, np.float32),
                          np.ascontiguousarray(el, np.float32), g, bounds.astype(np.int64),
                          state, still, n_moving, n_still, protect, moving_bins, hot,
                          int(b_first), int(n_bins), np.float32(thr), int(min_obs),
                          np.float32(still_thr), bool(prior), p, known,
                          explained)  # fmt: skip
    return (p, known, explained) if prior else (None, None, explained)


def window_slots(n_seen: np.ndarray, win_bits: np.ndarray, k: np.ndarray) -> np.ndarray:
    """Slot of bin ``k`` of a booked chunk: the count of observed bins up to and including
    it (``n_seen`` after the chunk, minus those of the chunk's later bins in ``win_bits``)."""
    later = np.right_shift(win_bits, (np.asarray(k, np.uint64) + np.uint64(1)))
    later[np.asarray(k) >= 63] = 0
    return n_seen - np.bitwise_count(later).astype(np.int64)


def absorb_observed_numpy(state, still, last_bin, count, cells, coarse, bounds, hot, n_moving,
                          n_still, win_moving, win_still, moving_bins, still_bins, b0,
                          gain):  # fmt: skip
    """Reference: write a booked chunk's events (in the field, not hot; protected or not:
    protection gates the explanation only) into the moving ring of their cell in moving
    bins and into its still ring in still bins, set the cell's newest fired bin, and add
    ``gain`` to its count. A still bin counts as fired from a cell's second event in it: a
    lone event is background activity or an unlearnt hot pixel's spike (a 100 Hz hot
    pixel fires once per 10 ms bin), while a source that fires while the camera is still
    (propellers) puts several events into its cells per bin.

    Args:
        last_bin: (cells,) int32 newest fired bin minus NEVER (0 = never).
        coarse: (n,) coarse cell of each event's fine cell; bounds: (nb + 1,) bins
            ``b0 ..`` of the chunk (nb <= 63); win_moving, win_still: (coarse,) uint64 bit
            k = observed in the chunk's bin k; moving_bins, still_bins: (nb,) bool.
    """
    ev_k = np.repeat(np.arange(bounds.size - 1), np.diff(bounds))
    ok = (cells >= 0) & (coarse >= 0) & ~hot
    again = np.zeros(cells.size, bool)  # the cell already fired in this bin
    seen = last_bin.copy()
    for i in np.flatnonzero(ok):
        b = np.int32(b0 + ev_k[i] - NEVER)
        again[i] = seen[cells[i]] == b
        seen[cells[i]] = b
    for ring, n_seen, win, sel in (
        (state, n_moving, win_moving, moving_bins[ev_k]),
        (still, n_still, win_still, still_bins[ev_k] & again),
    ):
        m = ok & sel
        c, q, k = cells[m], coarse[m], ev_k[m]
        slots = window_slots(n_seen[q], win[q], k)
        for cc, s in zip(c, slots, strict=True):  # in time order: slots never decrease per cell
            last, bits = unpack_state(ring[cc : cc + 1])
            bits = aligned_bits(bits, s - last) | np.uint32(1)
            ring[cc] = pack_state(np.full(1, s), bits)[0]
    last_bin[cells[ok]] = (b0 + ev_k[ok] - NEVER).astype(np.int32)
    np.add.at(count, cells[ok], np.float32(gain))


@numba.njit(cache=True, inline="always")
def _ring_written(old, s):  # pragma: no cover
    """A packed ring with slot ``s`` set (aged to it first)."""
    hi = np.uint64(s + OFFSET)
    lag = hi - min(old >> np.uint64(32), hi)
    f = old & np.uint64(0xFFFFFFFF)
    if lag > np.uint64(31):
        f = np.uint64(0)
    elif lag > np.uint64(0):
        f = (f << lag) & np.uint64(0xFFFFFFFF)
    return (hi << np.uint64(32)) | f | np.uint64(1)


@numba.njit(cache=True, nogil=True)
def _absorb_observed_jit(state, still, last_bin, count, cells, coarse, bounds, hot, n_moving,
                         n_still, win_moving, win_still, moving_bins, still_bins, b0,
                         gain):  # pragma: no cover  # fmt: skip
    for k in range(bounds.shape[0] - 1):
        mov = moving_bins[k]
        sti = still_bins[k]
        lb = np.int32(b0 + k - NEVER)
        for i in range(bounds[k], bounds[k + 1]):
            c = cells[i]
            q = coarse[i]
            if c < 0 or q < 0 or hot[i]:
                continue
            count[c] += gain
            again = last_bin[c] == lb
            last_bin[c] = lb
            if mov:
                later = win_moving[q] >> np.uint64(k + 1) if k < 63 else np.uint64(0)
                state[c] = _ring_written(state[c], n_moving[q] - _popcount(later))
            elif sti and again:
                later = win_still[q] >> np.uint64(k + 1) if k < 63 else np.uint64(0)
                still[c] = _ring_written(still[c], n_still[q] - _popcount(later))


def absorb_observed(state, still, last_bin, count, cells, coarse, bounds, hot, n_moving,
                    n_still, win_moving, win_still, moving_bins, still_bins, b0,
                    gain):  # fmt: skip
    """Compiled :func:`absorb_observed_numpy` (one pass)."""
    _absorb_observed_jit(state, still, last_bin, count, cells, coarse,
                         bounds.astype(np.int64), hot, n_moving, n_still, win_moving,
                         win_still, moving_bins, still_bins, int(b0),
                         np.float32(gain))  # fmt: skip
