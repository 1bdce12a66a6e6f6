"""Polar readout: the memory's event rates on the coarse grid, decayed in time, and the
dense channels read from them and from the coverage.

The kernel adds one window's events (hot pixels left out) to three sums in one pass:
all events, those the memory explained as background, those in candidates;
:func:`readout_add_numpy` is its reference.
"""

from __future__ import annotations

import math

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


class PolarReadout:
    """Decayed event sums per coarse cell: all events, background-explained, in candidates.

    The sums are kept scaled by exp(+t/tau) from :attr:`ref_us` (as the memory's cell counts
    are), so a window costs only its own events, not a pass over the field of regard.

    Args:
        size: coarse cells; tau_s: decay time [s].
    """

    def __init__(self, size: int, tau_s: float) -> None:
        self.size, self.tau_s = size, tau_s
        self.reset()

    def reset(self) -> None:
        self.events = np.zeros(self.size, np.float32)  # (coarse,) scaled sums
        self.background = np.zeros(self.size, np.float32)
        self.transient = np.zeros(self.size, np.float32)
        self.t_us: int | None = None  # newest window booked
        self.ref_us: int | None = None  # reference time of the sums' scaling

    def add(self, t_us: int, coarse, explained, in_cand, hot) -> None:
        """Add a window's events (ending at ``t_us``; hot pixels left out) to the sums."""
        tau = self.tau_s
        if self.ref_us is None:
            self.ref_us = t_us
        g = (t_us - self.ref_us) * 1e-6 / tau
        if g > 40.0:  # renormalise before float32 overflows
            for arr in (self.events, self.background, self.transient):
                arr *= np.float32(math.exp(-g))
            self.ref_us, g = t_us, 0.0
        w = np.float32(math.exp(g) / tau)  # decayed event sums become rates [events/s]
        readout_add(coarse, explained, in_cand, hot, w, self.events, self.background,
                    self.transient)  # fmt: skip
        self.t_us = t_us

    def channel(
        self, name: str, last_observed_us: np.ndarray, now_us: int, since_cap_s: float
    ) -> np.ndarray:
        """(coarse,) float32 channel ``name`` (:data:`READOUT_CHANNELS`) at ``now_us``, given
        the coverage's (coarse,) int64 last-in-view times."""
        scale = np.float32(0.0)
        if self.ref_us is not None and self.t_us is not None:
            scale = np.float32(math.exp(-(self.t_us - self.ref_us) * 1e-6 / self.tau_s))
        if name == "events":
            return self.events * scale
        if name == "persistence":
            return np.where(
                self.events > 0, self.background / np.maximum(self.events, 1e-9), 0
            ).astype(np.float32)
        if name == "transient":
            return self.transient * scale
        seen = last_observed_us > np.iinfo(np.int64).min
        if name == "observed":
            return seen.astype(np.float32)
        if name == "since_observed_s":
            dt = (now_us - np.where(seen, last_observed_us, now_us)) * 1e-6
            return np.where(seen, np.minimum(dt, since_cap_s), since_cap_s).astype(np.float32)
        raise ValueError(f"unknown readout channel {name!r} (valid: {', '.join(READOUT_CHANNELS)})")
