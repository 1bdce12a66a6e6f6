"""What every scan-policy baseline shares: :class:`ScanPolicy` (SB3's ``predict`` over an
:class:`er_env.ScanEnv`, the bearing-to-action encoder) and the pure geometry helpers.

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

from er_env.actions import ACTIONS, ContinuousAction, DiscreteGridAction, PointingRange
from er_env.scan_env import ScanEnv

OBS_KEYS = ("memory", "candidates", "gimbal")
"""The keys of the dict observation a policy reads (a flat observation is split in this order)."""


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


def angle_diff(a: np.ndarray | float, b: np.ndarray | float) -> np.ndarray:
    """``a - b`` wrapped to [-pi, pi) [rad]."""
    return np.remainder(np.asarray(a) - b + math.pi, 2 * math.pi) - math.pi


def tile_cells(grid: Any, tiles: Any, hfov_rad: float, vfov_rad: float) -> np.ndarray:
    """``(n_tiles, n_el, n_az)`` bool: the memory cells (of ``grid``, SAGE's coarse polar
    grid) whose centre lies inside each tile's field of view; a grid coarser than the FOV
    gets the cell of the tile's centre."""
    out = np.zeros((len(tiles), grid.el_rad.size, grid.az_rad.size), bool)
    for k, (a, e) in enumerate(tiles):
        col = np.abs(angle_diff(grid.az_rad, a)) <= 0.5 * hfov_rad + 1e-9  # (n_az,)
        row = np.abs(grid.el_rad - e) <= 0.5 * vfov_rad + 1e-9  # (n_el,)
        out[k] = np.outer(row, col)
        if not out[k].any():
            r = np.argmin(np.abs(grid.el_rad - e))
            out[k, r, np.argmin(np.abs(angle_diff(grid.az_rad, a)))] = True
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
            obs = {k: np.asarray(observation[k]) for k in OBS_KEYS}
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
            sizes = [int(np.prod(sp[k].shape)) for k in OBS_KEYS]
            if flat.ndim != 1 or flat.size != sum(sizes):
                raise ValueError(
                    f"observation of shape {np.shape(observation)} is neither the flat "
                    f"({sum(sizes)},) nor a batch of one of it"
                )
            parts = np.split(flat, np.cumsum(sizes)[:-1])
            obs = {k: p.reshape(sp[k].shape) for k, p in zip(OBS_KEYS, parts, strict=True)}
        for k in OBS_KEYS:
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
        d = angle_diff(self._grid[:, 0], yaw) ** 2 + (self._grid[:, 1] - pitch) ** 2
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


def positive_int(name: str, value: int) -> int:
    """``value`` as an int, else a ValueError naming ``name`` (options of the baselines)."""
    if isinstance(value, bool) or not isinstance(value, int | np.integer) or value < 1:
        raise ValueError(f"{name}={value!r} must be an integer >= 1")
    return int(value)
