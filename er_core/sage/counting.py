"""Counting distinct keys on an all-zero scratch buffer (the proposal's density raster and
the hot-pixel map's count image): work follows the keys, not the buffer, and the buffer is
handed back all zero, so no window pays for allocating or clearing it."""

from __future__ import annotations

import numba
import numpy as np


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
