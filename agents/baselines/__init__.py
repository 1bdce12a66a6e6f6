"""Scan-policy baselines: raster, sector raster, random, a greedy heuristic and an oracle.

Every baseline is a :class:`ScanPolicy` built from an env (``BASELINES[name](env, seed=0,
**kwargs)``) and called like an SB3 model: ``action, state = policy.predict(obs)``. The
policies keep their own per-episode state (tile, dwell counter); ``policy.reset()`` or a
truthy ``episode_start`` restarts it. One module per policy; the base class, the
bearing-to-action encoder and the geometry helpers are in :mod:`agents.baselines.common`.
"""

from __future__ import annotations

from agents.baselines.common import (
    ScanPolicy,
    boustrophedon,
    smooth_round_robin,
    span_centres,
    tile_cells,
)
from agents.baselines.greedy import GreedyPolicy
from agents.baselines.oracle import OraclePolicy
from agents.baselines.random import RandomPolicy
from agents.baselines.raster import RasterPolicy
from agents.baselines.sector_raster import SectorRasterPolicy

BASELINES: dict[str, type[ScanPolicy]] = {
    "random": RandomPolicy,
    "raster": RasterPolicy,
    "sector_raster": SectorRasterPolicy,
    "greedy": GreedyPolicy,
    "oracle": OraclePolicy,
}
"""Baseline policies by name: ``BASELINES[name](env, seed=0, **kwargs)``."""

__all__ = [
    "BASELINES",
    "GreedyPolicy",
    "OraclePolicy",
    "RandomPolicy",
    "RasterPolicy",
    "ScanPolicy",
    "SectorRasterPolicy",
    "boustrophedon",
    "smooth_round_robin",
    "span_centres",
    "tile_cells",
]
