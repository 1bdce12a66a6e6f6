"""Scan-policy baselines: raster, sector raster, random, a greedy heuristic and an oracle.

Every baseline is a :class:`ScanPolicy` built from an env (``BASELINES[name](env, seed=0,
**kwargs)``) and called like an SB3 model: ``action, state = policy.predict(obs)``. The
policies keep their own per-episode state (tile, dwell counter); ``policy.reset()`` or a
truthy ``episode_start`` restarts it.

Design notes. A policy thinks in *bearings* (yaw, pitch) [rad] and one small encoder turns a
bearing into the env's action: the nearest admissible tile of ``discrete_grid``, or the
``continuous`` absolute action over the pointing range. The admissible range is the
pointing range (the field of regard shrunk by half the FOV) intersected with the gimbal's
joint limits, so a policy never asks for an attitude the gimbal cannot take, and a grid tile
whose centre lies outside the joint limits is never chosen. Relative continuous actions are
not supported by the pointing policies: the command they step from is the env's, which a
policy cannot observe exactly while the gimbal is still slewing. Geometry is read once, at
construction, from ``env.unwrapped`` (action tiles, sectors, joint limits, the memory grid);
only the oracle reads ground truth (``env.unwrapped.truth`` and the task book), every other
policy sees the observation alone.
"""

from __future__ import annotations

import math
from typing import Any, ClassVar

import numpy as np

from er_env.actions import (
    ACTIONS,
    ContinuousAction,
    DiscreteGridAction,
    PointingRange,
    SectorAction,
    tile_centres,
)
from er_env.observations import CANDIDATE_COLUMNS, MEMORY_CHANNELS
from er_env.scan_env import ScanEnv

_OBS_KEYS = ("memory", "candidates", "gimbal")
_VALID, _AZ, _EL, _CONF = (CANDIDATE_COLUMNS.index(c) for c in ("valid", "az", "el", "confidence"))
_CONFIRMED = CANDIDATE_COLUMNS.index("confirmed")
_SINCE = MEMORY_CHANNELS.index("since_observed")
_MEM_CONFIRMED = MEMORY_CHANNELS.index("confirmed")


# --------------------------------------------------------------------------- pure geometry
def span_centres(lo: float, hi: float, step: float) -> np.ndarray:
    """Evenly spaced tile centres from ``lo`` to ``hi`` [rad], at most ``step`` apart.

    With ``step`` = the FOV and [lo, hi] the pointing range this is the env's own tiling
    (:func:`er_env.actions.tile_centres` of the field of regard); a smaller step overlaps.
    """
    if step <= 0:
        raise ValueError(f"{step=} must be > 0")
    if hi - lo <= 1e-12:
        return np.array([0.5 * (lo + hi)])
    n = math.ceil((hi - lo) / step - 1e-9) + 1
    return np.linspace(lo, hi, n)


def boustrophedon(
    az_rad: np.ndarray, el_rad: np.ndarray
) -> list[tuple[float, float]]:  # az (cols,), el (rows,) top first
    """Tile centres row by row, row 0 left to right, row 1 right to left, ..."""
    return [
        (float(a), float(e))
        for r, e in enumerate(el_rad)
        for a in (az_rad if r % 2 == 0 else az_rad[::-1])
    ]


def smooth_round_robin(weights: np.ndarray, current: np.ndarray) -> int:
    """One pick of the smooth weighted round robin: ``current`` (updated in place) gains
    every weight, the largest wins (lowest index on ties) and pays the total back. Over a
    cycle each index is picked in proportion to its weight, interleaved."""
    current += weights
    k = int(np.argmax(current))
    current[k] -= weights.sum()
    return k


def _angle_diff(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    return np.remainder(np.asarray(a) - b + math.pi, 2 * math.pi) - math.pi


def tile_cells(grid: Any, tiles: Any, hfov_rad: float, vfov_rad: float) -> np.ndarray:
    """``(n_tiles, n_el, n_az)`` bool: the memory cells (of ``grid``, SAGE's coarse polar
    grid) whose centre lies inside each tile's field of view; a grid coarser than the FOV
    gets the cell of the tile's centre."""
    out = np.zeros((len(tiles), grid.el_rad.size, grid.az_rad.size), bool)
    for k, (a, e) in enumerate(tiles):
        col = np.abs(_angle_diff(grid.az_rad, a)) <= 0.5 * hfov_rad + 1e-9  # (n_az,)
        row = np.abs(grid.el_rad - e) <= 0.5 * vfov_rad + 1e-9  # (n_el,)
        out[k] = np.outer(row, col)
        if not out[k].any():
            r = np.argmin(np.abs(grid.el_rad - e))
            out[k, r, np.argmin(np.abs(_angle_diff(grid.az_rad, a)))] = True
    return out


# --------------------------------------------------------------------------- base class
def _action_type(action: Any) -> str:
    for name, cls in ACTIONS.items():
        if type(action) is cls:
            return name
    raise ValueError(
        f"action object {type(action).__name__} is not one of the env's action types "
        f"({', '.join(ACTIONS)})"
    )


class ScanPolicy:
    """A scan policy over an :class:`er_env.ScanEnv` with SB3's ``predict``.

    Subclasses set ``name``, ``action_types`` (and ``modes``: continuous modes), store
    their options before calling ``super().__init__`` and implement ``_build`` (geometry,
    once), ``_reset`` (per episode) and ``_act`` (the single-env observation as a dict ->
    the single-env action).

    Args:
        env: a gymnasium env whose ``unwrapped`` is a ``ScanEnv``; geometry is read now.
        seed: seed of the policy's own generator (only ``random`` draws from it).
    """

    name: ClassVar[str] = ""
    action_types: ClassVar[tuple[str, ...]] = ("discrete_grid", "continuous")
    modes: ClassVar[tuple[str, ...]] = ("absolute",)  # continuous modes supported

    def __init__(self, env: Any, *, seed: int = 0) -> None:
        u = getattr(env, "unwrapped", env)
        if not isinstance(u, ScanEnv):
            raise TypeError(f"env.unwrapped must be an er_env.ScanEnv, got {type(u).__name__}")
        self.env, self.seed = u, int(seed)
        self.action_space = u.action_space
        self.action_type = _action_type(u.action)
        if self.action_type not in self.action_types:
            raise ValueError(
                f"the {self.name!r} baseline does not support action type "
                f"{self.action_type!r} (supported: {', '.join(self.action_types)})"
            )
        if isinstance(u.action, ContinuousAction) and u.action.cfg.mode not in self.modes:
            raise ValueError(
                f"the {self.name!r} baseline needs continuous action.mode in {self.modes}, "
                f"got {u.action.cfg.mode!r}"
            )
        cam = u.backend.camera
        self.pointing: PointingRange = getattr(u.action, "p", None) or PointingRange.of(
            u.cfg.field, cam.hfov_rad, cam.vfov_rad
        )
        self.hfov_rad, self.vfov_rad = self.pointing.hfov_rad, self.pointing.vfov_rad
        lim = u.backend.limits
        self.yaw_range = (
            max(self.pointing.az[0], lim.yaw_rad[0]),
            min(self.pointing.az[1], lim.yaw_rad[1]),
        )
        self.pitch_range = (
            max(self.pointing.el[0], lim.pitch_rad[0]),
            min(self.pointing.el[1], lim.pitch_rad[1]),
        )
        if self.yaw_range[0] > self.yaw_range[1] or self.pitch_range[0] > self.pitch_range[1]:
            raise ValueError(
                f"the gimbal's joint limits {lim} leave no attitude inside the pointing range "
                f"{self.pointing}"
            )
        if isinstance(u.action, DiscreteGridAction):
            az, el = np.meshgrid(u.action.az, u.action.el)  # (rows, cols), row-major = index
            self._grid = np.stack([az.ravel(), el.ravel()], axis=1)  # (n_tiles, 2) [rad]
            self.admissible = (  # (n_tiles,) bool: centre inside the joint limits
                (self._grid[:, 0] >= lim.yaw_rad[0] - 1e-12)
                & (self._grid[:, 0] <= lim.yaw_rad[1] + 1e-12)
                & (self._grid[:, 1] >= lim.pitch_rad[0] - 1e-12)
                & (self._grid[:, 1] <= lim.pitch_rad[1] + 1e-12)
            )
            if not self.admissible.any():
                raise ValueError(f"no tile of the action grid lies inside the joint limits {lim}")
        # observation decoding (the normalisation of er_env.observations)
        g = u.observation.grid
        self._az_mid, self._az_half = 0.5 * (g.az0 + g.az1), 0.5 * g.span_az
        self._el_mid, self._el_half = 0.5 * (g.el0 + g.el1), 0.5 * (g.el1 - g.el0)
        self._dict_space = getattr(u.observation, "dict_space", u.observation_space)
        self.rng = np.random.default_rng(self.seed)
        self._build()
        self.reset()

    # ------------------------------------------------------------------ SB3 interface
    def predict(
        self,
        observation: Any,
        state: Any = None,
        episode_start: Any = None,
        deterministic: bool = True,
    ) -> tuple[Any, Any]:
        """SB3's ``predict``: the action for one env's observation (or a batch of one,
        as a VecEnv gives: the action is then batched too) and ``state`` unchanged."""
        obs, batched = self._unbatch(observation)
        if episode_start is not None and np.any(episode_start):
            self.reset()
        action = self._act(obs, deterministic)
        self.steps += 1
        if batched:
            action = np.asarray(action)[None]
        return action, state

    def reset(self) -> None:
        """Start a new episode (the policy's generator carries on: episodes differ)."""
        self.steps = 0
        self._reset()

    def __repr__(self) -> str:
        return f"{type(self).__name__}(action_type={self.action_type!r}, seed={self.seed})"

    # ------------------------------------------------------------------ subclass hooks
    def _build(self) -> None:
        """Precompute the policy's geometry (the base attributes are set)."""

    def _reset(self) -> None:
        pass

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> Any:
        raise NotImplementedError

    # ------------------------------------------------------------------ helpers
    def _unbatch(self, observation: Any) -> tuple[dict[str, np.ndarray], bool]:
        sp = self._dict_space
        if isinstance(observation, dict):
            obs = {k: np.asarray(observation[k]) for k in _OBS_KEYS}
            batched = obs["gimbal"].ndim == 2
            if batched:
                if obs["gimbal"].shape[0] != 1:
                    raise ValueError(
                        f"a batched observation must hold one env, got {obs['gimbal'].shape[0]}"
                    )
                obs = {k: v[0] for k, v in obs.items()}
        else:
            flat = np.asarray(observation)
            batched = flat.ndim == 2
            if batched:
                if flat.shape[0] != 1:
                    raise ValueError(
                        f"a batched observation must hold one env, got {flat.shape[0]}"
                    )
                flat = flat[0]
            sizes = [int(np.prod(sp[k].shape)) for k in _OBS_KEYS]
            if flat.ndim != 1 or flat.size != sum(sizes):
                raise ValueError(
                    f"observation of shape {np.shape(observation)} is neither the flat "
                    f"({sum(sizes)},) nor a batch of one of it"
                )
            parts = np.split(flat, np.cumsum(sizes)[:-1])
            obs = {k: p.reshape(sp[k].shape) for k, p in zip(_OBS_KEYS, parts, strict=True)}
        for k in _OBS_KEYS:
            if obs[k].shape != sp[k].shape:
                raise ValueError(f"observation[{k!r}] has shape {obs[k].shape}, not {sp[k].shape}")
        return obs, batched

    def bearing(self, az_unit: float, el_unit: float) -> tuple[float, float]:
        """(az, el) [rad] of a bearing normalised over the field of regard ([-1, 1])."""
        return (
            self._az_mid + float(az_unit) * self._az_half,
            self._el_mid + float(el_unit) * self._el_half,
        )

    def clip(self, yaw: float, pitch: float) -> tuple[float, float]:
        """Clip an attitude [rad] to the pointing range and the joint limits."""
        (y0, y1), (p0, p1) = self.yaw_range, self.pitch_range
        return min(max(yaw, y0), y1), min(max(pitch, p0), p1)

    def nearest_tile(self, yaw: float, pitch: float) -> int:
        """The admissible grid tile whose centre is nearest (lowest index on ties): for the
        regular grid, the tile containing the bearing."""
        d = _angle_diff(self._grid[:, 0], yaw) ** 2 + (self._grid[:, 1] - pitch) ** 2
        return int(np.argmin(np.where(self.admissible, d, np.inf)))

    def tile_action(self, k: int) -> np.ndarray:
        """The ``Discrete`` action of tile (or sector) ``k``: a 0-d int64 array, as SB3."""
        return np.array(k, dtype=np.int64)

    def aim(self, yaw: float, pitch: float) -> np.ndarray:
        """The action that points the optical axis at (yaw, pitch) [rad], clipped."""
        yaw, pitch = self.clip(yaw, pitch)
        if self.action_type == "discrete_grid":
            return self.tile_action(self.nearest_tile(yaw, pitch))
        (a0, a1), (e0, e1) = self.pointing.az, self.pointing.el
        x = (2 * yaw - a0 - a1) / (a1 - a0) if a1 > a0 else 0.0
        y = (2 * pitch - e0 - e1) / (e1 - e0) if e1 > e0 else 0.0
        return np.clip(np.array([x, y], np.float32), -1.0, 1.0)

    def own_tiling(self, overlap: float = 0.0) -> tuple[np.ndarray, np.ndarray]:
        """Tile centres (az (cols,), el (rows,) top first) [rad] over the admissible range,
        FOV-sized tiles overlapping by ``overlap`` of the FOV."""
        az = span_centres(*self.yaw_range, self.hfov_rad * (1.0 - overlap))
        el = span_centres(*self.pitch_range, self.vfov_rad * (1.0 - overlap))[::-1]
        return az, el

    def tile_grid(self) -> list[tuple[float, float]]:
        """Row-major tiles (top-left first): the action grid's admissible tiles, or for a
        continuous action its own FOV tiling of the admissible range."""
        if self.action_type == "discrete_grid":
            return [tuple(map(float, c)) for c in self._grid[self.admissible]]
        az, el = self.own_tiling()
        return [(float(a), float(e)) for e in el for a in az]


def _positive_int(name: str, value: int) -> int:
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    return int(value)


# --------------------------------------------------------------------------- baselines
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
        self.dwell_steps = _positive_int("dwell_steps", dwell_steps)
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
        self.dwell_steps = _positive_int("dwell_steps", dwell_steps)
        self.tiles_per_visit = _positive_int("tiles_per_visit", tiles_per_visit)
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


class RandomPolicy(ScanPolicy):
    """Uniform over the action space, redrawn every ``hold_steps`` windows.

    Uniform over what the joint limits admit: the admissible grid tiles, the sub-box of
    absolute continuous actions inside the limits; sectors and relative steps uniformly.

    Draws come from the policy's own ``np.random.Generator`` seeded by ``seed`` (not
    ``action_space.sample``), so a run is reproducible on its own; ``reset`` does not
    reseed, so episodes differ. ``deterministic`` is ignored: this policy is random by
    definition. Works with every action type (continuous relative included).

    Args:
        hold_steps: windows each draw is held.
    """

    name = "random"
    action_types = ("discrete_grid", "continuous", "sector")
    modes = ("absolute", "relative")

    def __init__(self, env: Any, *, seed: int = 0, hold_steps: int = 1) -> None:
        self.hold_steps = _positive_int("hold_steps", hold_steps)
        super().__init__(env, seed=seed)

    def _build(self) -> None:
        if self.action_type == "discrete_grid":
            self._tiles = np.flatnonzero(self.admissible)  # (n,) admissible grid tiles
        elif self.action_type == "continuous" and self.env.action.cfg.mode == "absolute":
            lo, hi = (
                self.aim(self.yaw_range[0], self.pitch_range[0]),
                self.aim(self.yaw_range[1], self.pitch_range[1]),
            )
            self._box = (lo.astype(np.float64), hi.astype(np.float64))  # admissible sub-box

    def _reset(self) -> None:
        self._held: np.ndarray | None = None

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        if self._held is None or self.steps % self.hold_steps == 0:
            if self.action_type == "discrete_grid":
                self._held = self.tile_action(int(self.rng.choice(self._tiles)))
            elif self.action_type == "sector":
                self._held = self.tile_action(int(self.rng.integers(self.action_space.n)))
            elif self.env.action.cfg.mode == "absolute":
                self._held = self.rng.uniform(*self._box).astype(np.float32)
            else:  # relative steps: the env clips the command to the pointing range
                self._held = self.rng.uniform(-1.0, 1.0, 2).astype(np.float32)
        return self._held.copy()


class GreedyPolicy(ScanPolicy):
    """Verify the best candidate, else look where it has been dark longest (weighted).

    From the observation only. If the candidate table holds a valid, unconfirmed
    candidate with normalised confidence above ``min_confidence`` (not at a confirmed
    track of the memory, not recently rejected), the policy points at the best one (nearest
    tile / absolute action) and dwells on it, following its bearing, until it is confirmed
    (its ``confirmed`` column or the memory's ``confirmed`` channel) or rejected: absent
    from the table for ``patience`` windows in a row, or pointed at for ``max_dwell``
    windows. A rejected bearing is ignored for ``cooldown_steps``. A *new* candidate is
    taken only from a window in which the gimbal moved less than ``still_deg`` (from the
    gimbal of the previous observation): in the env, a slewing window's table is mostly scan
    clutter, often above the verifier's threshold. While following, a ``discrete_grid``
    policy stays on its tile as long as the tile's FOV contains the candidate, so bearing
    jitter at a tile edge does not slew back and forth. A candidate seen before at the same
    place in the image (within ``match_deg``) while the camera looked elsewhere moves with
    the camera (a hot pixel) and is ignored; sightings are kept ``cooldown_steps``.
    Otherwise it goes to the
    tile with the largest priority x ``since_observed`` (mean over the memory cells inside
    the tile's FOV; priority of the sector containing the tile centre, the task's
    ``unsectored_priority`` elsewhere) and dwells there ``dwell_steps`` windows. Ties go to
    the lowest tile index (row-major from the top-left) / the first table row.

    Args:
        dwell_steps: windows per chosen tile.
        min_confidence: candidate confidence floor on the observation's scale (0.5 = the
            verifier's threshold).
        patience: windows a followed candidate may be missing before it is rejected.
        max_dwell: windows at most on one candidate.
        match_deg: a table row this close to the followed bearing is the same candidate,
            and a candidate this close to a rejected bearing is ignored [deg].
        cooldown_steps: windows a rejected bearing stays ignored.
        still_deg: largest gimbal motion between two observations whose window may
            start a new candidate [deg].
        still_rate_deg_s: > 0: a window after more motion still counts as still when the
            gimbal's end-of-window rate is below this [deg/s]. For a policy that observes
            every k-th window (``repeat=k``, or behind ``er_env.wrappers.ActionRepeat``),
            whose observations are k windows apart: the motion between them says nothing
            about the last window, which a slew of less than k - 1 windows leaves still.
        max_stay: > 0: after this many actions in a row on the same tile / attitude, the
            followed candidate is rejected and the policy goes to the best other tile
            (no new candidate that call). A still camera sees a steady trickle of clutter
            candidates above the floor, each at a new bearing: without a cap greedy can
            chase them on one tile until the episode ends. 0: no cap.
    """

    name = "greedy"

    def __init__(
        self,
        env: Any,
        *,
        seed: int = 0,
        dwell_steps: int = 6,
        min_confidence: float = 0.25,
        patience: int = 5,
        max_dwell: int = 20,
        match_deg: float = 1.5,
        cooldown_steps: int = 50,
        still_deg: float = 0.5,
        still_rate_deg_s: float = 0.0,
        max_stay: int = 0,
    ) -> None:
        self.dwell_steps = _positive_int("dwell_steps", dwell_steps)
        if isinstance(max_stay, bool) or not isinstance(max_stay, int) or max_stay < 0:
            raise ValueError(f"max_stay={max_stay!r} must be an integer >= 0")
        self.max_stay = max_stay
        self.patience = _positive_int("patience", patience)
        self.max_dwell = _positive_int("max_dwell", max_dwell)
        self.cooldown_steps = _positive_int("cooldown_steps", cooldown_steps)
        if not 0.0 <= min_confidence < 1.0:
            raise ValueError(f"{min_confidence=} must be in [0, 1)")
        if match_deg <= 0:
            raise ValueError(f"{match_deg=} must be > 0")
        if still_deg < 0 or still_rate_deg_s < 0:
            raise ValueError(f"{still_deg=} and {still_rate_deg_s=} must be >= 0")
        self.min_confidence, self.match_rad = float(min_confidence), math.radians(match_deg)
        self.still_rad = math.radians(still_deg)
        self.still_rate = math.radians(still_rate_deg_s)
        super().__init__(env, seed=seed)

    def _build(self) -> None:
        u = self.env
        self.tiles = self.tile_grid()
        if self.action_type == "discrete_grid":
            self._tile_actions = [self.tile_action(int(k)) for k in np.flatnonzero(self.admissible)]
        else:
            self._tile_actions = [self.aim(*t) for t in self.tiles]
        unsectored = u.task.cfg.unsectored_priority
        by_name = {s.name: s.priority for s in u.task.sectors}
        self.tile_priority = np.array(  # (n_tiles,)
            [by_name.get(u.task.sector_of(*t), unsectored) for t in self.tiles]
        )
        masks = tile_cells(u.observation.grid, self.tiles, self.hfov_rad, self.vfov_rad)
        self._masks = masks.reshape(len(self.tiles), -1).astype(np.float64)  # (n_tiles, n_cells)
        self._cells = self._masks.sum(axis=1)  # (n_tiles,)

    def _reset(self) -> None:
        self._cand: tuple[float, float] | None = None  # followed bearing [rad]
        self._cand_steps = 0
        self._absent = 0
        self._rejected: list[tuple[float, float, int]] = []  # (az, el, until step)
        # candidates of still windows: (offset from the optical axis, bearing, until step)
        self._sightings: list[tuple[tuple[float, float], tuple[float, float], int]] = []
        self._tile: int | None = None
        self._tile_left = 0
        self._gimbal: tuple[float, float] | None = None  # of the previous observation [rad]
        self._aimed: np.ndarray | None = None  # action while following
        self._last: np.ndarray | None = None  # the previous action
        self._stay = 0  # actions in a row equal to it

    # -- observation reading
    def tile_scores(self, memory: np.ndarray) -> np.ndarray:
        """Priority x mean ``since_observed`` of each tile, (n_tiles,) float64."""
        since = memory[_SINCE].astype(np.float64).ravel()
        return self.tile_priority * (self._masks @ since) / self._cells

    def _rows(self, cand: np.ndarray) -> list[tuple[int, float, float]]:
        return [
            (i, *self.bearing(cand[i, _AZ], cand[i, _EL]))
            for i in range(cand.shape[0])
            if cand[i, _VALID] >= 0.5
        ]

    def _near(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        return self._distance(a, b) <= self.match_rad

    def _confirmed_cell(self, memory: np.ndarray, az: float, el: float) -> bool:
        idx = int(self.env.observation.grid.index(np.array([az]), np.array([el]))[0])
        return idx >= 0 and memory[_MEM_CONFIRMED].ravel()[idx] >= 0.5

    def best_candidate(self, obs: dict[str, np.ndarray]) -> tuple[float, float] | None:
        """Bearing [rad] of the most confident candidate worth verifying, or None."""
        cand, mem = obs["candidates"], obs["memory"]
        self._rejected = [r for r in self._rejected if r[2] > self.steps]
        best, best_conf = None, -1.0
        for i, az, el in self._rows(cand):
            conf = float(cand[i, _CONF])
            if (
                conf <= self.min_confidence
                or cand[i, _CONFIRMED] >= 0.5
                or conf <= best_conf
                or self._confirmed_cell(mem, az, el)
                or any(self._near((az, el), r[:2]) for r in self._rejected)
                or self._camera_fixed(az, el)
            ):
                continue
            best, best_conf = (az, el), conf
        return best

    def _offset(self, az: float, el: float) -> tuple[float, float]:
        """Bearing relative to the optical axis of the latest observation [rad]."""
        assert self._gimbal is not None
        yaw, pitch = self._gimbal
        return float(_angle_diff(az, yaw)) * math.cos(el), el - pitch

    def _camera_fixed(self, az: float, el: float) -> bool:
        """Seen before at the same place in the image but elsewhere in the world: an
        artefact that moves with the camera (a hot pixel), not a target."""
        off = self._offset(az, el)
        return any(
            math.dist(off, o) <= self.match_rad and not self._near((az, el), b)
            for o, b, _ in self._sightings
        )

    def _sight(self, cand: np.ndarray) -> None:
        """Remember this (still) window's candidates above the floor."""
        until = self.steps + self.cooldown_steps
        kept = [s for s in self._sightings if s[2] > self.steps]
        for i, az, el in self._rows(cand):
            if cand[i, _CONF] <= self.min_confidence:
                continue
            off = self._offset(az, el)
            kept = [
                s for s in kept if not (math.dist(off, s[0]) <= 1e-3 and self._near((az, el), s[1]))
            ]
            kept.append((off, (az, el), until))
        self._sightings = kept

    # -- decision
    def _follow(self, obs: dict[str, np.ndarray]) -> None:
        """Update the followed candidate from this window's table; drop it when done."""
        assert self._cand is not None
        cand, mem = obs["candidates"], obs["memory"]
        hits = [(i, az, el) for i, az, el in self._rows(cand) if self._near((az, el), self._cand)]
        if hits:
            i, az, el = min(hits, key=lambda h: self._distance(h[1:], self._cand))
            self._cand, self._absent = (az, el), 0
            if cand[i, _CONFIRMED] >= 0.5 or self._confirmed_cell(mem, az, el):
                self._cand = None  # confirmed: done
                return
        else:
            self._absent += 1
        if self._absent >= self.patience or self._cand_steps >= self.max_dwell:
            self._rejected.append((*self._cand, self.steps + self.cooldown_steps))
            self._cand = None

    def _still(self, obs: dict[str, np.ndarray]) -> bool:
        """Whether the gimbal moved less than ``still_deg`` over the observed window."""
        g = obs["gimbal"]
        now = self.bearing(*g[:2])
        prev, self._gimbal = self._gimbal, now
        if prev is None or self._distance(now, prev) <= self.still_rad:
            return True
        rate = math.hypot(float(g[2]), float(g[3])) * self.env.observation.max_rate
        return self.still_rate > 0 and rate <= self.still_rate

    @staticmethod
    def _distance(a: tuple[float, float], b: tuple[float, float]) -> float:
        daz = float(_angle_diff(a[0], b[0])) * math.cos(0.5 * (a[1] + b[1]))
        return math.hypot(daz, a[1] - b[1])

    def _aim_at(self, az: float, el: float) -> np.ndarray:
        if self.action_type == "discrete_grid" and self._aimed is not None:
            yaw, pitch = self._grid[int(self._aimed)]
            if (
                abs(float(_angle_diff(az, yaw))) <= 0.5 * self.hfov_rad
                and abs(el - pitch) <= 0.5 * self.vfov_rad
            ):
                return self._aimed.copy()
        self._aimed = self.aim(az, el)
        return self._aimed.copy()

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        a = self._decide(obs)
        if self.max_stay and self._last is not None and np.array_equal(a, self._last):
            self._stay += 1
            if self._stay > self.max_stay:  # leave: the best other tile
                if self._cand is not None:
                    self._rejected.append((*self._cand, self.steps + self.cooldown_steps))
                    self._cand, self._aimed = None, None
                scores = self.tile_scores(obs["memory"])
                same = [np.array_equal(t, a) for t in self._tile_actions]
                self._tile = int(np.argmax(np.where(same, -np.inf, scores)))
                self._tile_left = self.dwell_steps - 1
                a = self._tile_actions[self._tile].copy()
        if self._last is None or not np.array_equal(a, self._last):
            self._stay = 1
        self._last = a.copy()
        return a

    def _decide(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        still = self._still(obs)
        if self._cand is not None:
            self._follow(obs)
        if self._cand is None:
            self._cand = self.best_candidate(obs) if still else None
            self._cand_steps, self._absent, self._aimed = 0, 0, None
        if still:
            self._sight(obs["candidates"])
        if self._cand is not None:
            self._cand_steps += 1
            self._tile, self._tile_left = None, 0
            return self._aim_at(*self._cand)
        if self._tile is None or self._tile_left <= 0:
            self._tile = int(np.argmax(self.tile_scores(obs["memory"])))
            self._tile_left = self.dwell_steps
        self._tile_left -= 1
        return self._tile_actions[self._tile].copy()


class OraclePolicy(ScanPolicy):
    """Upper bound for normalised scores: points at the true drones. **Evaluation only;
    reads ground truth** (``env.unwrapped.truth`` and the task book), which no deployable
    policy has.

    Among the drones not yet resolved (detected or breached), those within the task's
    watch range rank by the priority of the sector containing them (the task's
    ``unsectored_priority`` outside every sector), then by range (nearest to the perimeter
    first); the policy points at the first and stays on it until it is resolved, switching
    only to a drone of a higher rank class (watched, priority). With none within the watch
    range it pre-positions on the nearest unresolved drone; with none left (or no ground
    truth, as on a real gimbal) it holds its last action.
    """

    name = "oracle"

    def _reset(self) -> None:
        self._target: int | None = None  # track id
        self._last: np.ndarray | None = None

    def _rank(self, truth: Any, k: int) -> tuple[bool, float]:
        task = self.env.task
        watched = bool(truth.range_m[k] <= task.cfg.watch_range_m)
        if not watched:
            return False, 0.0
        sec = task.sector_of(float(truth.az_rad[k]), float(truth.el_rad[k]))
        prio = {s.name: s.priority for s in task.sectors}.get(sec, task.cfg.unsectored_priority)
        return True, float(prio)

    def choose(self) -> int | None:
        """Index into ``env.unwrapped.truth`` of the drone to look at, or None."""
        truth, targets = self.env.truth, self.env.task.targets
        if truth is None:
            return None
        open_ = [
            k
            for k, tid in enumerate(truth.track_id.tolist())
            if tid not in targets or not targets[tid].resolved
        ]
        if not open_:
            self._target = None
            return None
        best = max(open_, key=lambda k: (*self._rank(truth, k), -float(truth.range_m[k]), -k))
        ids = truth.track_id.tolist()
        if self._target in ids:
            cur = ids.index(self._target)
            if cur in open_ and self._rank(truth, cur) == self._rank(truth, best):
                return cur
        self._target = int(ids[best])
        return best

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        k = self.choose()
        if k is not None:
            truth = self.env.truth
            self._last = self.aim(float(truth.az_rad[k]), float(truth.el_rad[k]))
        elif self._last is None:
            self._last = self.aim(*self.bearing(*obs["gimbal"][:2]))
        return self._last.copy()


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
]
