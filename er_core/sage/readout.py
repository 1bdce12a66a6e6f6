"""Polar readout: the memory's per-window event sums on the coarse grid, decayed in time.

The kernel adds one window's events (hot pixels left out) to three sums in one pass:
all events, those the memory explained as background, those in candidates;
:func:`readout_add_numpy` is its reference.
"""

from __future__ import annotations

import numba
import numpy as np

READOUT_CHANNELS = ("events", "persistence", "transient", "since_observed_s", "observed")
"""Polar readout channels: decayed event rate [events/s/cell], fraction of those events that
the memory explained as background (0..1), decayed candidate (transient) support
[events/s/cell], time since the cell was last in view [s] (capped), and whether it has ever
been in view (0/1)."""


def readout_add_numpy(coarse, explained, in_cand, hot, w, events, background, transient):
    """Reference: add weight ``w`` per valid event to the readout sums (all events, those
    explained as background, those in candidates), in place."""
    ok = (coarse >= 0) & ~hot
    for arr, sel in ((events, ok), (background, ok & explained), (transient, ok & in_cand)):
        np.add.at(arr, coarse[sel], np.float32(w))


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
