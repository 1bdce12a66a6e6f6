"""The sector-raster baseline: sectors visited in proportion to their priority."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.baselines.common import ScanPolicy, boustrophedon, positive_int, smooth_round_robin
from er_env.actions import SectorAction, tile_centres


class SectorRasterPolicy(ScanPolicy):
    """Sectors visited in proportion to their priority, a boustrophedon inside each.

    The sector of each visit comes from a smooth weighted round robin over the priorities
    (runway 1, west 0.5, east 0.5 -> runway, west, east, runway, ...); a visit is
    ``tiles_per_visit`` tiles of that sector's boustrophedon, ``dwell_steps`` windows each,
    and every sector keeps its place in its sweep. A sector's tiles are the grid tiles whose
    centre lies in it (``discrete_grid``; the nearest tile to its centre if none does) or
    its own FOV tiling (``continuous``). With the ``sector`` action type the action is the
    sector index and the env's built-in sweep (its own ``dwell_steps``) does the rest.

    Args:
        dwell_steps: windows per tile (not used with the ``sector`` action type).
        tiles_per_visit: tiles swept per visit of a sector.
    """

    name = "sector_raster"
    action_types = ("discrete_grid", "continuous", "sector")

    def __init__(
        self, env: Any, *, seed: int = 0, dwell_steps: int = 6, tiles_per_visit: int = 1
    ) -> None:
        self.dwell_steps = positive_int("dwell_steps", dwell_steps)
        self.tiles_per_visit = positive_int("tiles_per_visit", tiles_per_visit)
        super().__init__(env, seed=seed)

    def _build(self) -> None:
        sectors = self.env.task.sectors
        self.priorities = np.array([s.priority for s in sectors], np.float64)  # (n_sectors,)
        if isinstance(self.env.action, SectorAction):
            self.sweeps: list[list[Any]] = [[self.tile_action(k)] for k in range(len(sectors))]
            self._visit_steps = self.env.action.dwell * self.tiles_per_visit
            self._dwell = self._visit_steps  # the env sweeps; the policy holds the index
            return
        self._visit_steps = self.dwell_steps * self.tiles_per_visit
        self._dwell = self.dwell_steps
        self.sweeps = []
        for s in sectors:
            if self.action_type == "discrete_grid":
                path = self._grid_sweep(s)
            else:
                az = tile_centres(*s.az_rad, self.hfov_rad)
                el = tile_centres(*s.el_rad, self.vfov_rad)[::-1]
                path = []
                for t in boustrophedon(az, el):
                    t = self.clip(*t)
                    if not path or path[-1] != t:
                        path.append(t)
                path = [self.aim(*t) for t in path]
            self.sweeps.append(path)

    def _grid_sweep(self, s: Any) -> list[np.ndarray]:
        rows, cols = self.env.action.shape
        inside = [
            k
            for k in range(rows * cols)
            if self.admissible[k] and s.contains(*map(float, self._grid[k]))
        ]
        if not inside:
            mid = (0.5 * sum(s.az_rad), 0.5 * sum(s.el_rad))
            return [self.aim(*mid)]
        by_row: dict[int, list[int]] = {}
        for k in inside:
            by_row.setdefault(k // cols, []).append(k)
        order = []
        for i, r in enumerate(sorted(by_row)):
            order += by_row[r] if i % 2 == 0 else by_row[r][::-1]
        return [self.tile_action(k) for k in order]

    def _reset(self) -> None:
        self._current = np.zeros(len(self.sweeps))  # round-robin credit per sector
        self._pos = [0] * len(self.sweeps)
        self._count = [0] * len(self.sweeps)
        self._sector, self._left = 0, 0

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        if self._left == 0:
            self._sector = smooth_round_robin(self.priorities, self._current)
            self._left = self._visit_steps
        k = self._sector
        action = self.sweeps[k][self._pos[k]]
        self._count[k] += 1
        if self._count[k] >= self._dwell:
            self._pos[k], self._count[k] = (self._pos[k] + 1) % len(self.sweeps[k]), 0
        self._left -= 1
        return action.copy()
