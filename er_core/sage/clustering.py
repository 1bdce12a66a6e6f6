"""Proposal clustering on the density raster: seeds are occupied cells whose box holds
enough events; seeds dilated by one cell and 8-connected form the components.

The compiled pass's work follows the events and seeds, not the raster (union-find over the
seeds, on :class:`Scratch` buffers it hands back restored); :func:`cluster_cells_numpy`
(box filter, dilation and connected components in OpenCV) is its reference.
"""

from __future__ import annotations

import cv2
import numba
import numpy as np

from er_core.sage.counting import tally


def label_seeds_cv2(seed_idx: np.ndarray, cw: int, ch: int) -> tuple[np.ndarray, int]:
    """Reference: dilate the seed cells by one cell (3x3) and label 8-connected components.

    Args:
        seed_idx: (s,) flat raster indices of the seed cells; cw, ch: raster size.

    Returns:
        labels: (ch * cw,) int32, 0 = background, 1..n = components; n.
    """
    seeds = np.zeros(ch * cw, np.uint8)
    seeds[seed_idx] = 1
    seeds = cv2.dilate(seeds.reshape(ch, cw), np.ones((3, 3), np.uint8))
    n, labels = cv2.connectedComponents(seeds, connectivity=8, ltype=cv2.CV_32S)
    return labels.ravel(), n - 1


def density_seeds_numpy(lin: np.ndarray, cw: int, ch: int, box: int, thr: float) -> np.ndarray:
    """Reference: raster cells holding events whose ``box`` x ``box`` neighbourhood sum
    reaches ``thr``; (s,) sorted flat indices."""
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
