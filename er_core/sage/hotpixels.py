"""Image-plane hot-pixel map: pixels that fire regardless of where the camera points.

A hot pixel is an isolated spike in the per-window count image: it fires far more than its
eight neighbours. The map learns only from windows in which the image moved by several
pixels, because then anything fixed in the world (a hovering drone included) has moved off
the pixel, while a hot pixel has not. The map is applied in every window, dwells included.
"""

from __future__ import annotations

import numpy as np

from er_core.sage.config import HotPixelConfig


class HotPixelMap:
    """Per-pixel spike score (EMA over moving windows) and the derived hot mask."""

    def __init__(self, width: int, height: int, config: HotPixelConfig | None = None) -> None:
        self.width, self.height = width, height
        self.cfg = config or HotPixelConfig()
        self.score = np.zeros(width * height, np.float32)  # (H*W,) EMA of the spike indicator
        self.mask = np.zeros(width * height, bool)  # (H*W,) hot pixels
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
        counts = np.bincount(pix, minlength=self.mask.size)
        cand = np.flatnonzero(counts >= cfg.min_events)
        self.score *= np.float32(1.0 - cfg.alpha)
        if cand.size:
            cy, cx = np.divmod(cand, self.width)
            nb = np.zeros(cand.size)
            n_nb = np.zeros(cand.size)
            for dy in (-1, 0, 1):
                for dx in (-1, 0, 1):
                    if dx == 0 and dy == 0:
                        continue
                    ny, nx = cy + dy, cx + dx
                    ok = (ny >= 0) & (ny < self.height) & (nx >= 0) & (nx < self.width)
                    nb[ok] += counts[ny[ok] * self.width + nx[ok]]
                    n_nb += ok
            spike = counts[cand] > cfg.ratio * (nb / n_nb + 0.5)
            self.score[cand[spike]] += np.float32(cfg.alpha)
        self.mask = self.score > cfg.threshold
        self.n_hot = int(self.mask.sum())
        self.n_updates += 1

    def is_hot(self, pix: np.ndarray) -> np.ndarray:
        """(n,) bool, for flat pixel indices."""
        if self.n_hot == 0:
            return np.zeros(pix.shape, bool)
        return self.mask[pix]
