"""The raster baseline: a boustrophedon over the field of regard."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.baselines.common import ScanPolicy, boustrophedon, positive_int


class RasterPolicy(ScanPolicy):
    """Boustrophedon over the field of regard, ``dwell_steps`` windows per tile.

    With ``discrete_grid`` and ``overlap=0`` the tiles are the action grid's (row 0 left to
    right, row 1 right to left, ...; tiles outside the joint limits skipped). Otherwise the
    policy tiles the admissible range itself with FOV-sized tiles overlapping by
    ``overlap`` of the FOV and aims at each (nearest grid tile, or the absolute action).

    Args:
        dwell_steps: windows per tile; 6 by default: the tracker confirms 3 of 5 windows of
            100 ms and the first window after a slew is smeared.
        overlap: fraction of the FOV by which neighbouring tiles overlap, in [0, 1).
    """

    name = "raster"

    def __init__(self, env: Any, *, seed: int = 0, dwell_steps: int = 6, overlap: float = 0.0):
        self.dwell_steps = positive_int("dwell_steps", dwell_steps)
        if not 0.0 <= overlap < 1.0:
            raise ValueError(f"{overlap=} must be in [0, 1)")
        self.overlap = float(overlap)
        super().__init__(env, seed=seed)

    def _build(self) -> None:
        if self.action_type == "discrete_grid" and self.overlap == 0.0:
            rows, cols = self.env.action.shape
            order = [
                r * cols + c
                for r in range(rows)
                for c in (range(cols) if r % 2 == 0 else range(cols - 1, -1, -1))
            ]
            order = [k for k in order if self.admissible[k]]
            self.tiles = [tuple(map(float, self._grid[k])) for k in order]
            self._actions = [self.tile_action(k) for k in order]
        else:
            self.tiles = boustrophedon(*self.own_tiling(self.overlap))
            self._actions = [self.aim(*t) for t in self.tiles]

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        k = (self.steps // self.dwell_steps) % len(self._actions)
        return self._actions[k].copy()
