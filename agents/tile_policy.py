"""A tile-scoring actor-critic for ``discrete_grid`` actions (``features: tiles``).

The ``greedy`` heuristic scores each tile of the action grid from what the observation
says about that tile (time since observed x priority, candidates inside it). This policy
has the same structure, learnt: every tile gets a feature vector pooled from its own part
of the observation, one small MLP shared by all tiles maps it to a hidden vector and a
logit (plus a learnt per-tile bias), and the action distribution is the softmax over the
tiles. The critic reads the tiles' hidden vectors pooled (mean and max) and the gimbal.
A tile's logit depends on nothing outside its own features, so what is learnt on one tile
transfers to every other (the CNN + MLP policy has to learn each of the 24 tiles apart).

Tile features (``TILE_FEATURES``), from the ``dict`` observation:

* mean and max of each memory channel over the tile's memory cells (the cells whose
  centre lies inside the tile's FOV, :func:`agents.baselines.tile_cells`);
* over the candidate table's valid rows inside the tile's FOV: best confidence of an
  unconfirmed one, how many unconfirmed (/ table rows), whether a confirmed one is there;
* the gimbal: distance from the optical axis to the tile centre (in tile widths / heights),
  whether this is the tile the camera points at (nearest centre), the slew rate;
* the tile's priority (its sector's, as the task book defines it).

The geometry (:func:`tile_layout`) is read from the env when the model is built and saved
with it (``policy_kwargs``), so a saved model needs no env to rebuild.
"""

from __future__ import annotations

from typing import Any

import numpy as np
import torch
from gymnasium import spaces
from stable_baselines3.common.policies import MultiInputActorCriticPolicy
from stable_baselines3.common.torch_layers import BaseFeaturesExtractor
from torch import nn

from er_env.observations import MEMORY_CHANNELS

TILE_FEATURES = (
    *(f"mean_{c}" for c in MEMORY_CHANNELS),
    *(f"max_{c}" for c in MEMORY_CHANNELS),
    "cand_best",
    "cand_count",
    "cand_confirmed",
    "distance",
    "here",
    "slew",
    "priority",
)
"""Names of a tile's input features, in order."""


def tile_layout(env: Any) -> dict[str, list]:
    """The action grid's tiles as the extractor needs them, from a ``discrete_grid`` env:
    ``rects`` [row0, row1, col0, col1) of each tile's memory cells, ``centres`` and
    ``half_fov`` in the observation's [-1, 1] coordinates, ``priority`` per tile. Plain
    lists (saved in the model's ``policy_kwargs``).

    Raises:
        ValueError: the env's action is not ``discrete_grid``, or a tile's cells are not a
            rectangle of the grid (a field of regard wrapping through +-180 deg).
    """
    from agents.baselines import tile_cells
    from er_env.actions import DiscreteGridAction

    u = env.unwrapped
    act, obs = u.action, u.observation
    if not isinstance(act, DiscreteGridAction):
        raise ValueError(
            f"features: tiles needs action type discrete_grid, got {type(act).__name__}"
        )
    tiles = [act.centre(k) for k in range(int(act.space.n))]
    masks = tile_cells(obs.grid, tiles, act.p.hfov_rad, act.p.vfov_rad)
    rects = []
    for k, m in enumerate(masks):
        rows, cols = np.flatnonzero(m.any(axis=1)), np.flatnonzero(m.any(axis=0))
        r0, r1, c0, c1 = int(rows[0]), int(rows[-1]) + 1, int(cols[0]), int(cols[-1]) + 1
        if m.sum() != (r1 - r0) * (c1 - c0):
            raise ValueError(f"tile {k}: its memory cells are not a rectangle of the grid")
        rects.append([r0, r1, c0, c1])
    by_name = {s.name: s.priority for s in u.task.sectors}
    unsectored = u.task.cfg.unsectored_priority
    return {
        "rects": rects,
        "centres": [[obs.unit_az(a), obs.unit_el(e)] for a, e in tiles],
        "half_fov": [
            0.5 * act.p.hfov_rad / obs.az_half_rad,
            0.5 * act.p.vfov_rad / obs.el_half_rad,
        ],
        "priority": [float(by_name.get(u.task.sector_of(a, e), unsectored)) for a, e in tiles],
    }


class TileScoreExtractor(BaseFeaturesExtractor):
    """Features: the tiles' logits (n_tiles), then the critic's input (mean and max of the
    tiles' hidden vectors, the gimbal vector). See the module docstring.

    Args:
        observation_space: the env's ``Dict`` observation (memory, candidates, gimbal).
        rects, centres, half_fov, priority: :func:`tile_layout`.
        hidden: width of the shared tile MLP (two layers, tanh).
    """

    def __init__(
        self,
        observation_space: spaces.Dict,
        *,
        rects: list[list[int]],
        centres: list[list[float]],
        half_fov: list[float],
        priority: list[float],
        hidden: int = 64,
    ) -> None:
        keys = ("memory", "candidates", "gimbal")
        if not isinstance(observation_space, spaces.Dict) or any(
            k not in observation_space.spaces for k in keys
        ):
            raise ValueError(
                "features: tiles needs the dict observation (memory, candidates, gimbal)"
            )
        n = len(rects)
        if not (len(centres) == len(priority) == n and len(half_fov) == 2 and n > 0):
            raise ValueError(
                f"tile layout: {n} rects, {len(centres)} centres, {len(priority)} priorities, "
                f"half_fov {half_fov!r} (want one centre and priority per rect, 2 half-FOVs)"
            )
        super().__init__(observation_space, features_dim=n + 2 * hidden + 4)
        self.rects = [tuple(int(v) for v in r) for r in rects]
        self.n_tiles = n
        self.register_buffer("centres", torch.tensor(centres, dtype=torch.float32))
        self.register_buffer("half_fov", torch.tensor(half_fov, dtype=torch.float32))
        self.register_buffer("priority", torch.tensor(priority, dtype=torch.float32))
        d_in = len(TILE_FEATURES)
        if 2 * observation_space["memory"].shape[0] + 7 != d_in:
            raise ValueError(
                f"observation['memory'] has {observation_space['memory'].shape[0]} channels, "
                f"the tile features expect {(d_in - 7) // 2}"
            )
        self.mlp = nn.Sequential(
            nn.Linear(d_in, hidden), nn.Tanh(), nn.Linear(hidden, hidden), nn.Tanh()
        )
        self.logit = nn.Linear(hidden, 1)
        self.bias = nn.Parameter(torch.zeros(n))

    def tile_features(self, obs: dict[str, torch.Tensor]) -> torch.Tensor:
        """``(B, n_tiles, len(TILE_FEATURES))``."""
        mem, cand, g = obs["memory"], obs["candidates"], obs["gimbal"]
        b, k = mem.shape[0], cand.shape[1]
        blocks = [mem[:, :, r0:r1, c0:c1].flatten(2) for r0, r1, c0, c1 in self.rects]
        mean = torch.stack([x.mean(2) for x in blocks], 1)  # (B, T, C)
        peak = torch.stack([x.amax(2) for x in blocks], 1)
        valid = cand[..., 0] >= 0.5  # (B, K)
        off = (cand[:, :, None, 1:3] - self.centres).abs()  # (B, K, T, 2)
        inside = valid[..., None] & (off <= self.half_fov + 1e-6).all(-1)  # (B, K, T)
        confirmed = (cand[..., 7] >= 0.5)[..., None]
        open_ = inside & ~confirmed
        best = (cand[..., 3, None] * open_).amax(1)  # (B, T)
        count = open_.sum(1).float() / k
        conf_here = (inside & confirmed).any(1).float()
        dist = ((g[:, None, :2] - self.centres) / (2 * self.half_fov)).norm(dim=-1)  # (B, T)
        here = nn.functional.one_hot(dist.argmin(1), self.n_tiles).float()
        slew = g[:, 2:].norm(dim=-1, keepdim=True).expand(b, self.n_tiles)
        prio = self.priority.expand(b, self.n_tiles)
        scalars = torch.stack([best, count, conf_here, dist, here, slew, prio], -1)
        return torch.cat([mean, peak, scalars], -1)

    def forward(self, observations: dict[str, torch.Tensor]) -> torch.Tensor:
        h = self.mlp(self.tile_features(observations))  # (B, T, hidden)
        logits = self.logit(h).squeeze(-1) + self.bias
        return torch.cat([logits, h.mean(1), h.amax(1), observations["gimbal"]], 1)


class _FirstColumns(nn.Module):
    """The action net: the first ``n`` features are already the logits."""

    def __init__(self, n: int) -> None:
        super().__init__()
        self.n = n

    def forward(self, latent: torch.Tensor) -> torch.Tensor:
        return latent[:, : self.n]


class TilePolicy(MultiInputActorCriticPolicy):
    """SB3's actor-critic with :class:`TileScoreExtractor`: the actor's logits come from the
    extractor unchanged (``net_arch.pi`` empty, no action layer); the critic is an MLP on
    the extractor's output (``net_arch.vf``). Pass the layout as
    ``features_extractor_kwargs``."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("features_extractor_class", TileScoreExtractor)
        arch = kwargs.get("net_arch")
        vf = arch.get("vf", [64, 64]) if isinstance(arch, dict) else (arch or [64, 64])
        kwargs["net_arch"] = {"pi": [], "vf": list(vf)}
        super().__init__(*args, **kwargs)

    def _build(self, lr_schedule: Any) -> None:
        super()._build(lr_schedule)
        if not isinstance(self.action_space, spaces.Discrete):
            raise ValueError(f"TilePolicy needs a Discrete action space, got {self.action_space}")
        ext = self.features_extractor
        if int(self.action_space.n) != ext.n_tiles:
            raise ValueError(f"{ext.n_tiles} tiles for {self.action_space}")
        self.action_net = _FirstColumns(ext.n_tiles)
        nn.init.orthogonal_(ext.logit.weight, gain=0.01)  # near-uniform over tiles at first
        nn.init.zeros_(ext.logit.bias)
        self.optimizer = self.optimizer_class(
            self.parameters(), lr=lr_schedule(1), **self.optimizer_kwargs
        )
