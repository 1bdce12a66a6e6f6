"""Per-event memory update kernels: a numba kernel and its numpy reference.

Design notes: writing 200k events into a 2M-cell memory is scattered read-modify-write.
numpy needs one gather and one scatter per field plus one pass per time bin for the fired
bits (about 4 ms per 200k events here); a compiled loop does it in one pass (about 0.5 ms).
numba is used when importable; the numpy version is the reference the tests compare against
and the fallback.

Cell state (uint64): low 32 bits = bins in which the cell fired, bit k = k bins before the
newest bin; high 32 bits = that newest bin + 2**30. A cell that never fired is all zeros, so
the memory arrays start as untouched zero pages: a 360-degree field of regard costs resident
memory only where the camera has looked.
"""

from __future__ import annotations

import numpy as np

OFFSET = 2**30
LOW = np.uint64(0xFFFFFFFF)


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


try:
    import numba
except ImportError:  # pragma: no cover - numba is a declared dependency
    numba = None


def world_directions_numpy(
    dirs_C: np.ndarray, t_us: np.ndarray, edges_us: np.ndarray, R_WC: np.ndarray
) -> np.ndarray:
    """Reference: rotate (n, 3) camera directions by the rotation of their sub-window.

    Args:
        dirs_C: (n, 3) float32 camera-frame directions.
        t_us: (n,) sorted event times; edges_us: (k + 1,) sub-window edges; R_WC: (k, 3, 3).

    Returns:
        (3, n) float32 world directions (component-major, for fast vector math after).
    """
    out = np.empty((3, dirs_C.shape[0]), np.float32)
    bounds = np.searchsorted(t_us, edges_us, side="left")
    R = R_WC.astype(np.float32)
    for k in np.flatnonzero(bounds[1:] > bounds[:-1]):
        s, e = bounds[k], bounds[k + 1]
        out[:, s:e] = R[k] @ dirs_C[s:e].T
    return out


if numba is not None:

    @numba.njit(cache=True, nogil=True)
    def _world_directions_jit(x, y, t, xn, yn, edges, R, out):  # pragma: no cover
        k = 0
        last = R.shape[0] - 1
        for i in range(x.shape[0]):
            while k < last and t[i] >= edges[k + 1]:
                k += 1
            dx = xn[x[i]]
            dy = yn[y[i]]
            out[0, i] = R[k, 0, 0] * dx + R[k, 0, 1] * dy + R[k, 0, 2]
            out[1, i] = R[k, 1, 0] * dx + R[k, 1, 1] * dy + R[k, 1, 2]
            out[2, i] = R[k, 2, 0] * dx + R[k, 2, 1] * dy + R[k, 2, 2]

    @numba.njit(cache=True, nogil=True)
    def _world_directions_table_jit(pix, t, table, edges, R, out):  # pragma: no cover
        k = 0
        last = R.shape[0] - 1
        for i in range(pix.shape[0]):
            while k < last and t[i] >= edges[k + 1]:
                k += 1
            p = pix[i]
            dx, dy, dz = table[p, 0], table[p, 1], table[p, 2]
            out[0, i] = R[k, 0, 0] * dx + R[k, 0, 1] * dy + R[k, 0, 2] * dz
            out[1, i] = R[k, 1, 0] * dx + R[k, 1, 1] * dy + R[k, 1, 2] * dz
            out[2, i] = R[k, 2, 0] * dx + R[k, 2, 1] * dy + R[k, 2, 2] * dz


def world_directions(camera, events: np.ndarray, edges_us: np.ndarray, R_WC: np.ndarray):
    """(3, n) float32 world directions of an event packet (compiled when numba is present)."""
    n = events.shape[0]
    R = np.ascontiguousarray(R_WC, dtype=np.float32)
    edges = np.asarray(edges_us, np.int64)
    if numba is None:  # pragma: no cover
        return world_directions_numpy(
            camera.directions_at(events["x"], events["y"]), events["t"], edges, R
        )
    out = np.empty((3, n), np.float32)
    sep = camera.separable
    if sep is not None:
        _world_directions_jit(events["x"], events["y"], events["t"], sep[0], sep[1], edges, R, out)
    else:
        pix = events["y"].astype(np.int64) * camera.width + events["x"]
        table = camera.ray_table.reshape(-1, 3)
        _world_directions_table_jit(pix, events["t"], table, edges, R, out)
    return out


def label_seeds_cv2(seed_idx: np.ndarray, cw: int, ch: int) -> tuple[np.ndarray, int]:
    """Reference: dilate the seed cells by one cell (3x3) and label 8-connected components.

    Args:
        seed_idx: (s,) flat raster indices of the seed cells; cw, ch: raster size.

    Returns:
        labels: (ch * cw,) int32, 0 = background, 1..n = components; n.
    """
    import cv2

    seeds = np.zeros(ch * cw, np.uint8)
    seeds[seed_idx] = 1
    seeds = cv2.dilate(seeds.reshape(ch, cw), np.ones((3, 3), np.uint8))
    n, labels = cv2.connectedComponents(seeds, connectivity=8, ltype=cv2.CV_32S)
    return labels.ravel(), n - 1


def density_seeds_numpy(lin: np.ndarray, cw: int, ch: int, box: int, thr: float) -> np.ndarray:
    """Reference: raster cells holding events whose ``box`` x ``box`` neighbourhood sum
    reaches ``thr``; (s,) sorted flat indices."""
    import cv2

    img = np.bincount(lin, minlength=cw * ch).astype(np.float32).reshape(ch, cw)
    s = cv2.boxFilter(img, -1, (box, box), normalize=False, borderType=cv2.BORDER_CONSTANT)
    return np.flatnonzero(((s >= thr - 1e-3) & (img > 0)).ravel())


def cluster_cells_numpy(
    lin: np.ndarray, cw: int, ch: int, box: int, thr: float
) -> tuple[np.ndarray, int, np.ndarray, np.ndarray]:
    """Reference proposal clustering of events on a ``ch`` x ``cw`` raster.

    Seeds are occupied cells whose ``box`` x ``box`` neighbourhood holds ``>= thr`` events;
    seeds dilated by one cell and 8-connected form components.

    Returns:
        ev_label: (n,) int64 component of each event's cell (0 = none); n_comp;
        seed_idx: (s,) sorted seed cells; seed_label: (s,) their components.
    """
    seed_idx = density_seeds_numpy(lin, cw, ch, box, thr)
    if seed_idx.size == 0:
        return np.zeros(lin.size, np.int64), 0, seed_idx, seed_idx
    labels, n = label_seeds_cv2(seed_idx, cw, ch)
    return labels[lin].astype(np.int64), n, seed_idx, labels[seed_idx].astype(np.int64)


class Scratch:
    """Raster-sized work buffers kept between windows: the compiled clustering restores
    them to their initial state, so no window pays for allocating or clearing a raster."""

    def __init__(self) -> None:
        self.size = 0
        self.count = np.zeros(0, np.int32)
        self.slot = np.zeros(0, np.int32)
        self.label = np.zeros(0, np.int32)

    def ensure(self, size: int) -> Scratch:
        if size > self.size:
            self.size = max(size, 2 * self.size)
            self.count = np.zeros(self.size, np.int32)
            self.slot = np.full(self.size, -1, np.int32)
            self.label = np.zeros(self.size, np.int32)
        return self


if numba is not None:

    @numba.njit(cache=True, nogil=True)
    def _find_root(parent, a):  # pragma: no cover
        while parent[a] != a:
            parent[a] = parent[parent[a]]
            a = parent[a]
        return a

    @numba.njit(cache=True, nogil=True)
    def _paint(label, cell, cw, ch, value):  # pragma: no cover
        """Set the 3x3 neighbourhood of a raster cell (a seed dilated by one cell)."""
        r, c = divmod(cell, cw)
        for dr in range(-1, 2):
            rr = r + dr
            if 0 <= rr < ch:
                for dc in range(-1, 2):
                    cc = c + dc
                    if 0 <= cc < cw:
                        label[rr * cw + cc] = value

    @numba.njit(cache=True, nogil=True)
    def tally(keys, count):  # pragma: no cover
        """Add each key's occurrences to the all-zero scratch ``count``; returns the distinct
        keys in first-seen order (the caller sets their counts back to zero)."""
        uniq = np.empty(keys.shape[0], np.int64)
        n_u = 0
        for i in range(keys.shape[0]):
            k = keys[i]
            if count[k] == 0:
                uniq[n_u] = k
                n_u += 1
            count[k] += 1
        return uniq[:n_u]

    @numba.njit(cache=True, nogil=True)
    def _cluster_cells_jit(lin, cw, ch, box, thr, count, slot, label):  # pragma: no cover
        n = lin.shape[0]
        uniq = tally(lin, count)
        n_u = uniq.shape[0]
        lo = -(box // 2)
        hi = box - 1 - box // 2
        seeds = np.empty(n_u, np.int64)
        n_s = 0
        for j in range(n_u):
            r, c = divmod(uniq[j], cw)
            s = 0
            for dr in range(lo, hi + 1):
                rr = r + dr
                if 0 <= rr < ch:
                    for dc in range(lo, hi + 1):
                        cc = c + dc
                        if 0 <= cc < cw:
                            s += count[rr * cw + cc]
            if s >= thr - 1e-3:
                seeds[n_s] = uniq[j]
                n_s += 1
        for j in range(n_u):
            count[uniq[j]] = 0
        seeds = np.sort(seeds[:n_s])
        for i in range(n_s):
            slot[seeds[i]] = i
        parent = np.arange(n_s)
        for i in range(n_s):
            r, c = divmod(seeds[i], cw)
            # seeds within Chebyshev distance 3 touch once dilated by one cell
            for dr in range(-3, 4):
                rr = r + dr
                if rr < 0 or rr >= ch:
                    continue
                for dc in range(-3, 4):
                    cc = c + dc
                    if 0 <= cc < cw:
                        j = slot[rr * cw + cc]
                        if j >= 0:
                            a = _find_root(parent, i)
                            b = _find_root(parent, j)
                            if a != b:
                                parent[max(a, b)] = min(a, b)
        comp = np.full(n_s, -1, np.int64)
        seed_label = np.empty(n_s, np.int64)
        n_comp = 0
        for i in range(n_s):
            a = _find_root(parent, i)
            if comp[a] < 0:
                n_comp += 1
                comp[a] = n_comp
            seed_label[i] = comp[a]
            _paint(label, seeds[i], cw, ch, comp[a])
        ev_label = np.empty(n, np.int64)
        for i in range(n):
            ev_label[i] = label[lin[i]]
        for i in range(n_s):  # restore the scratch buffers
            slot[seeds[i]] = -1
            _paint(label, seeds[i], cw, ch, 0)
        return ev_label, n_comp, seeds, seed_label

    def cluster_cells(lin, cw, ch, box, thr, scratch: Scratch | None = None):
        """Compiled :func:`cluster_cells_numpy` (same components; numbering may differ):
        work follows the events and seeds, not the raster."""
        sc = (scratch or Scratch()).ensure(int(cw) * int(ch))
        return _cluster_cells_jit(
            np.asarray(lin, np.int64),
            int(cw),
            int(ch),
            int(box),
            float(thr),
            sc.count,
            sc.slot,
            sc.label,
        )

else:  # pragma: no cover

    def cluster_cells(lin, cw, ch, box, thr, scratch=None):
        return cluster_cells_numpy(lin, cw, ch, box, thr)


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


if numba is not None:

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

else:  # pragma: no cover
    explain_events = explain_events_numpy


def absorb_events_numpy(state, count, cells, bounds, protect, hot, b_first, b_last, gain):
    """Reference: :func:`update_cells_numpy` over the events that are in the field, not hot
    and whose cell is not protected at the event's bin."""
    ev_bin = np.repeat(np.arange(b_first, b_first + bounds.size - 1), np.diff(bounds))
    c = np.where(cells >= 0, cells, 0)
    ok = (cells >= 0) & ~hot & (protect[c].astype(np.int64) - OFFSET < ev_bin)
    sub = np.concatenate([[0], np.cumsum(ok)])[bounds]
    update_cells_numpy(state, count, cells[ok], sub, b_first, b_last, gain)


if numba is not None:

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

else:  # pragma: no cover
    absorb_events = absorb_events_numpy


if numba is not None:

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


def bearing_cells(grid, polar, az: np.ndarray, el: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Fine (:class:`SphereGrid`) and coarse (:class:`PolarGrid`) cell of every bearing in
    one compiled pass; equal to ``grid.index(az, el), polar.index(az, el)`` (tested)."""
    import math

    az = np.ascontiguousarray(az, np.float32)
    el = np.ascontiguousarray(el, np.float32)
    if numba is None:  # pragma: no cover
        return grid.index(az, el), polar.index(az, el)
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


def readout_add_numpy(coarse, explained, in_cand, hot, w, events, background, transient):
    """Reference: add weight ``w`` per valid event to the readout sums (all events, those
    explained as background, those in candidates), in place."""
    ok = (coarse >= 0) & ~hot
    for arr, sel in ((events, ok), (background, ok & explained), (transient, ok & in_cand)):
        np.add.at(arr, coarse[sel], np.float32(w))


if numba is not None:

    @numba.njit(cache=True, nogil=True)
    def _readout_add_jit(
        coarse, explained, in_cand, hot, w, events, background, transient
    ):  # pragma: no cover
        for i in range(coarse.shape[0]):
            q = coarse[i]
            if q < 0 or hot[i]:
                continue
            events[q] += w
            if explained[i]:
                background[q] += w
            if in_cand[i]:
                transient[q] += w

    def readout_add(coarse, explained, in_cand, hot, w, events, background, transient) -> None:
        """Compiled :func:`readout_add_numpy` (one pass)."""
        _readout_add_jit(coarse, explained, in_cand, hot, np.float32(w), events, background,
                         transient)  # fmt: skip

else:  # pragma: no cover
    readout_add = readout_add_numpy


if numba is not None:

    @numba.njit(cache=True, nogil=True)
    def _project_jit(dirs, idx, R, fx, skew, cx, fy, cy, out):  # pragma: no cover
        nan = np.float32(np.nan)
        for j in range(idx.shape[0]):
            i = idx[j]
            x, y, z = dirs[0, i], dirs[1, i], dirs[2, i]
            xc = R[0, 0] * x + R[1, 0] * y + R[2, 0] * z
            yc = R[0, 1] * x + R[1, 1] * y + R[2, 1] * z
            zc = R[0, 2] * x + R[1, 2] * y + R[2, 2] * z
            if zc > 0:
                inv = np.float32(1.0) / zc
                out[0, j] = fx * xc * inv + skew * yc * inv + cx
                out[1, j] = fy * yc * inv + cy
            else:
                out[0, j] = nan
                out[1, j] = nan


def project_selected(dirs_W: np.ndarray, idx: np.ndarray, R_WC: np.ndarray, K: np.ndarray):
    """``project_pinhole(dirs_W[:, idx], R_WC, K)`` in one compiled pass (no gather copy)."""
    from er_core.sage.proposal import project_pinhole

    if numba is None:  # pragma: no cover
        return project_pinhole(dirs_W[:, idx], R_WC, K)
    out = np.empty((2, idx.size), np.float32)
    f = np.float32
    _project_jit(dirs_W, idx.astype(np.int64), R_WC.astype(np.float32), f(K[0, 0]),
                 f(K[0, 1]), f(K[0, 2]), f(K[1, 1]), f(K[1, 2]), out)  # fmt: skip
    return out


def canvas_cells_numpy(uv: np.ndarray, width: int, height: int, cell_px: int, max_canvas_px: int):
    """Reference: integer pixels of reference-image coordinates and their raster cells.

    Args:
        uv: (2, n) float32 coordinates (NaN where a direction is behind the camera).
        width, height: sensor size; cell_px: raster cell; max_canvas_px: canvas cap.

    Returns:
        ``None`` when no event lands on the canvas, else ``(ui, vi, inside, lin_in,
        (x_lo, y_lo, cw, ch))``: (n,) int64 rounded pixels (-10^9 where not finite),
        (n,) bool on the canvas, (m,) int64 raster cell of each event on it, and the
        canvas origin [px] and size [cells]. The canvas is the sensor extended to the
        events' extent, capped at ``max_canvas_px`` around the sensor centre.
    """
    ok = np.isfinite(uv).all(axis=0)
    ui = np.floor(np.where(ok, uv[0], -1e9) + 0.5).astype(np.int64)
    vi = np.floor(np.where(ok, uv[1], -1e9) + 0.5).astype(np.int64)
    if not ok.any():
        return None
    c, half = cell_px, max_canvas_px // 2
    x_lo = max(int(ui[ok].min()), width // 2 - half)
    x_hi = min(int(ui[ok].max()) + 1, width // 2 + half)
    y_lo = max(int(vi[ok].min()), height // 2 - half)
    y_hi = min(int(vi[ok].max()) + 1, height // 2 + half)
    if x_hi <= x_lo or y_hi <= y_lo:
        return None
    cw, ch = -(-(x_hi - x_lo) // c), -(-(y_hi - y_lo) // c)
    inside = ok & (ui >= x_lo) & (ui < x_hi) & (vi >= y_lo) & (vi < y_hi)
    lin = ((vi - y_lo) // c) * cw + (ui - x_lo) // c
    return ui, vi, inside, lin[inside], (x_lo, y_lo, cw, ch)


_NOT_FINITE = -1_000_000_000  # floor(float32(-1e9) + 0.5), the reference's fill
_BIG = 2.0**62  # beyond this a float32 pixel does not fit int64: treated as not finite

if numba is not None:

    @numba.njit(cache=True, nogil=True, inline="always")
    def _keep_pixel(fu, fv, j, ui, vi, n_ok, x_min, x_max, y_min, y_max):  # pragma: no cover
        """Store the floored float32 pixel (fu, fv) of event j, or the not-finite fill;
        returns the extent (n_ok, x_min, x_max, y_min, y_max) grown by it."""
        big = np.float32(_BIG)
        if not (abs(fu) < big and abs(fv) < big):  # NaN and inf fail too
            ui[j] = _NOT_FINITE
            vi[j] = _NOT_FINITE
            return n_ok, x_min, x_max, y_min, y_max
        a, b = np.int64(fu), np.int64(fv)
        ui[j], vi[j] = a, b
        if n_ok == 0:
            return 1, a, a, b, b
        return n_ok + 1, min(x_min, a), max(x_max, a), min(y_min, b), max(y_max, b)

    @numba.njit(cache=True, nogil=True)
    def _round_pixels_jit(uv, ui, vi):  # pragma: no cover
        half = np.float32(0.5)
        n, x0, x1, y0, y1 = 0, np.int64(0), np.int64(0), np.int64(0), np.int64(0)
        for i in range(uv.shape[1]):
            fu, fv = np.floor(uv[0, i] + half), np.floor(uv[1, i] + half)
            n, x0, x1, y0, y1 = _keep_pixel(fu, fv, i, ui, vi, n, x0, x1, y0, y1)
        return n, x0, x1, y0, y1

    @numba.njit(cache=True, nogil=True)
    def _canvas_lin_jit(ui, vi, x_lo, x_hi, y_lo, y_hi, c, cw, inside):  # pragma: no cover
        lin = np.empty(ui.shape[0], np.int64)
        # offsets on the canvas are >= 0: a shift when the cell is a power of two (an
        # integer division per coordinate would be most of this loop's time)
        shift = -1
        for k in range(31):
            if c == 1 << k:
                shift = k
        m = 0
        for i in range(ui.shape[0]):
            a, b = ui[i], vi[i]
            ok = a >= x_lo and a < x_hi and b >= y_lo and b < y_hi
            inside[i] = ok
            if ok:
                if shift >= 0:
                    lin[m] = ((b - y_lo) >> shift) * cw + ((a - x_lo) >> shift)
                else:
                    lin[m] = ((b - y_lo) // c) * cw + (a - x_lo) // c
                m += 1
        return lin[:m]

    @numba.njit(cache=True, nogil=True)
    def _project_round_jit(dirs, idx, R, fx, skew, cx, fy, cy, ui, vi):  # pragma: no cover
        """:func:`_project_jit` then :func:`_round_pixels_jit` in one pass (same values)."""
        half = np.float32(0.5)
        nan = np.float32(np.nan)
        n, x0, x1, y0, y1 = 0, np.int64(0), np.int64(0), np.int64(0), np.int64(0)
        for j in range(idx.shape[0]):
            i = idx[j]
            x, y, z = dirs[0, i], dirs[1, i], dirs[2, i]
            xc = R[0, 0] * x + R[1, 0] * y + R[2, 0] * z
            yc = R[0, 1] * x + R[1, 1] * y + R[2, 1] * z
            zc = R[0, 2] * x + R[1, 2] * y + R[2, 2] * z
            if zc > 0:
                inv = np.float32(1.0) / zc
                fu = np.floor(fx * xc * inv + skew * yc * inv + cx + half)
                fv = np.floor(fy * yc * inv + cy + half)
            else:  # behind the camera
                fu = fv = nan
            n, x0, x1, y0, y1 = _keep_pixel(fu, fv, j, ui, vi, n, x0, x1, y0, y1)
        return n, x0, x1, y0, y1

    def _finish_canvas(ui, vi, extent, width, height, cell_px, max_canvas_px):
        n_ok, x_min, x_max, y_min, y_max = (int(v) for v in extent)
        if n_ok == 0:
            return None
        c, half = int(cell_px), int(max_canvas_px) // 2
        x_lo, x_hi = max(int(x_min), width // 2 - half), min(int(x_max) + 1, width // 2 + half)
        y_lo, y_hi = max(int(y_min), height // 2 - half), min(int(y_max) + 1, height // 2 + half)
        if x_hi <= x_lo or y_hi <= y_lo:
            return None
        cw, ch = -(-(x_hi - x_lo) // c), -(-(y_hi - y_lo) // c)
        inside = np.empty(ui.size, np.bool_)
        lin_in = _canvas_lin_jit(ui, vi, x_lo, x_hi, y_lo, y_hi, c, cw, inside)
        return ui, vi, inside, lin_in, (x_lo, y_lo, cw, ch)

    def canvas_cells(uv, width, height, cell_px, max_canvas_px):
        """Compiled :func:`canvas_cells_numpy` (two passes over the events, equal output;
        pixels beyond +-2^62 count as not finite)."""
        uv = np.ascontiguousarray(uv, np.float32)
        n = uv.shape[1]
        ui, vi = np.empty(n, np.int64), np.empty(n, np.int64)
        extent = _round_pixels_jit(uv, ui, vi)
        return _finish_canvas(ui, vi, extent, width, height, cell_px, max_canvas_px)

    def canvas_cells_projected(dirs_W, idx, R_WC, K, width, height, cell_px, max_canvas_px):
        """``canvas_cells(project_selected(dirs_W, idx, R_WC, K), ...)`` without writing
        the float coordinates (the projection and the rounding share one pass)."""
        n = idx.size
        ui, vi = np.empty(n, np.int64), np.empty(n, np.int64)
        f = np.float32
        extent = _project_round_jit(
            dirs_W, idx.astype(np.int64), R_WC.astype(np.float32), f(K[0, 0]), f(K[0, 1]),
            f(K[0, 2]), f(K[1, 1]), f(K[1, 2]), ui, vi,
        )  # fmt: skip
        return _finish_canvas(ui, vi, extent, width, height, cell_px, max_canvas_px)

else:  # pragma: no cover
    canvas_cells = canvas_cells_numpy

    def canvas_cells_projected(dirs_W, idx, R_WC, K, width, height, cell_px, max_canvas_px):
        return canvas_cells_numpy(
            project_selected(dirs_W, idx, R_WC, K), width, height, cell_px, max_canvas_px
        )
