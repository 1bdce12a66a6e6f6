"""Image-plane hot-pixel map: pixels that fire regardless of where the camera points.

A hot pixel is an isolated spike in the per-window count image: it fires far more than its
eight neighbours. The map learns only from windows in which the image moved by several
pixels, because then anything fixed in the world (a hovering drone included) has moved off
the pixel, while a hot pixel has not. The map is applied in every window, dwells included.
"""

from __future__ import annotations

import numba
import numpy as np

from er_core.sage.config import HotPixelConfig
from er_core.sage.counting import tally


@numba.njit(cache=True, nogil=True)
def _spike_pixels_jit(pix, width, height, min_events, ratio, counts):  # pragma: no cover
    """Pixels of one window that fire >= ``min_events`` times and ``ratio`` times more than
    their in-image neighbours' mean (+ 0.5); ``counts`` is an all-zero (H*W,) int32 scratch,
    returned to zero."""
    uniq = tally(pix, counts)
    n_u = uniq.shape[0]
    out = np.empty(n_u, np.int64)
    m = 0
    for j in range(n_u):
        k = uniq[j]
        if counts[k] < min_events:
            continue
        cy, cx = k // width, k % width
        nb = 0.0
        n_nb = 0
        for dy in range(-1, 2):
            for dx in range(-1, 2):
                ny, nx = cy + dy, cx + dx
                if (dx != 0 or dy != 0) and 0 <= ny < height and 0 <= nx < width:
                    nb += counts[ny * width + nx]
                    n_nb += 1
        if counts[k] > ratio * (nb / n_nb + 0.5):
            out[m] = k
            m += 1
    for j in range(n_u):
        counts[uniq[j]] = 0
    return np.sort(out[:m])


def spike_pixels_numpy(pix, width, height, min_events, ratio) -> np.ndarray:
    """Reference of the compiled spike test: (s,) sorted flat pixel indices."""
    counts = np.bincount(pix, minlength=width * height)
    cand = np.flatnonzero(counts >= min_events)
    if not cand.size:
        return cand
    cy, cx = np.divmod(cand, width)
    nb = np.zeros(cand.size)
    n_nb = np.zeros(cand.size)
    for dy in (-1, 0, 1):
        for dx in (-1, 0, 1):
            if dx == 0 and dy == 0:
                continue
            ny, nx = cy + dy, cx + dx
            ok = (ny >= 0) & (ny < height) & (nx >= 0) & (nx < width)
            nb[ok] += counts[ny[ok] * width + nx[ok]]
            n_nb += ok
    return cand[counts[cand] > ratio * (nb / n_nb + 0.5)]


class HotPixelMap:
    """Per-pixel spike score (EMA over moving windows) and the derived hot mask."""

    def __init__(self, width: int, height: int, config: HotPixelConfig | None = None) -> None:
        self.width, self.height = width, height
        self.cfg = config or HotPixelConfig.default()
        self.score = np.zeros(width * height, np.float32)  # (H*W,) EMA of the spike indicator
        self.mask = np.zeros(width * height, bool)  # (H*W,) hot pixels
        self._counts = np.zeros(width * height, np.int32)  # scratch, all zero between calls
        self.n_updates = 0
        self.n_hot = 0

    def set_known(self, x: np.ndarray, y: np.ndarray) -> None:
        """Mark pixels hot from a calibration list (they stay hot)."""
        idx = np.asarray(y, np.int64) * self.width + np.asarray(x, np.int64)
        self.score[idx] = 1.0e9
        self.mask[idx] = True
        self.n_hot = int(self.mask.sum())

    def update(self, pix: np.ndarray) -> None:
        """Learn from one moving window's events, given as flat pixel indices ``y*W + x``."""
        cfg = self.cfg
        spikes = _spike_pixels_jit(
            np.asarray(pix), self.width, self.height, cfg.min_events, float(cfg.ratio),
            self._counts,
        )  # fmt: skip
        self.score *= np.float32(1.0 - cfg.alpha)
        self.score[spikes] += np.float32(cfg.alpha)
        self.mask = self.score > cfg.threshold
        self.n_hot = int(self.mask.sum())
        self.n_updates += 1

    def is_hot(self, pix: np.ndarray) -> np.ndarray:
        """(n,) bool, for flat pixel indices."""
        if self.n_hot == 0:
            return np.zeros(pix.shape, bool)
        return self.mask[pix]
