"""Action types: how an action becomes a gimbal target attitude.

Each type has ``space`` (fixed at construction), ``reset(gimbal)`` and
``target(action, gimbal) -> (yaw_rad, pitch_rad)``. Targets stay inside the *pointing
range*: the field of regard shrunk by half the field of view, so that the image stays
inside the polar memory; the backend's joint limits clip again. A malformed action (wrong
shape, NaN, outside the space) raises ``ValueError`` naming it: a policy bug must not turn
into a silent clip.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Any

import numpy as np
from gymnasium import spaces

from er_env.config import ActionConfig, FieldConfig
from er_env.task import Sector
from er_env.types import GimbalState


@dataclass(frozen=True)
class PointingRange:
    """Where the optical axis may point [rad], and the field of view that fixed it."""

    az: tuple[float, float]
    el: tuple[float, float]
    hfov_rad: float
    vfov_rad: float

    @classmethod
    def of(cls, field: FieldConfig, hfov_rad: float, vfov_rad: float) -> PointingRange:
        az0, az1 = map(math.radians, field.az_deg)
        el0, el1 = map(math.radians, field.el_deg)
        ha, he = min(hfov_rad / 2, (az1 - az0) / 2), min(vfov_rad / 2, (el1 - el0) / 2)
        return cls((az0 + ha, az1 - ha), (el0 + he, el1 - he), hfov_rad, vfov_rad)

    def clip(self, yaw: float, pitch: float) -> tuple[float, float]:
        return (min(max(yaw, self.az[0]), self.az[1]), min(max(pitch, self.el[0]), self.el[1]))


def tile_centres(lo: float, hi: float, fov: float) -> np.ndarray:
    """Centres of the fewest FOV-wide tiles covering [lo, hi] (evenly overlapped)."""
    n = max(1, math.ceil((hi - lo) / fov - 1e-9))
    if n == 1:
        return np.array([0.5 * (lo + hi)])
    return np.linspace(lo + fov / 2, hi - fov / 2, n)


def _as_index(action: Any, n: int) -> int:
    a = np.asarray(action)
    if a.shape not in ((), (1,)) or a.dtype.kind not in "iu":
        raise ValueError(f"action={action!r} must be an integer in [0, {n}) (Discrete({n}))")
    k = int(a.reshape(()))
    if not 0 <= k < n:
        raise ValueError(f"action={k} is outside Discrete({n})")
    return k


class ContinuousAction:
    """``Box(-1, 1, (2,))``: absolute target over the pointing range, or a relative step of
    up to ``max_step_deg`` per axis from the current command."""

    def __init__(self, cfg: ActionConfig, pointing: PointingRange, sectors: list[Sector]) -> None:
        if cfg.mode not in ("absolute", "relative"):
            raise ValueError(f"action.mode={cfg.mode!r} must be 'absolute' or 'relative'")
        self.cfg, self.p = cfg, pointing
        self.space = spaces.Box(-1.0, 1.0, (2,), np.float32)
        self._step = math.radians(cfg.max_step_deg)

    def reset(self, gimbal: GimbalState) -> None:
        self._cmd = self.p.clip(gimbal.yaw_rad, gimbal.pitch_rad)

    def target(self, action: Any, gimbal: GimbalState) -> tuple[float, float]:
        a = np.asarray(action, dtype=np.float64)
        if a.shape != (2,):
            raise ValueError(f"action={action!r} must have shape (2,), got {a.shape}")
        if not np.all(np.isfinite(a)):
            raise ValueError(f"action={action!r} contains NaN or inf")
        if np.any(np.abs(a) > 1.0 + 1e-6):
            raise ValueError(f"action={action!r} is outside Box(-1, 1, (2,))")
        a = np.clip(a, -1.0, 1.0)
        if self.cfg.mode == "absolute":
            (a0, a1), (e0, e1) = self.p.az, self.p.el
            yaw = 0.5 * (a0 + a1) + 0.5 * (a1 - a0) * a[0]
            pitch = 0.5 * (e0 + e1) + 0.5 * (e1 - e0) * a[1]
        else:
            yaw, pitch = self._cmd[0] + self._step * a[0], self._cmd[1] + self._step * a[1]
        self._cmd = self.p.clip(float(yaw), float(pitch))
        return self._cmd


class DiscreteGridAction:
    """``Discrete(rows x cols)``: one tile of a FOV-sized tiling of the field of regard,
    row-major from the top-left; choosing the tile the camera is on is a dwell."""

    def __init__(self, cfg: ActionConfig, pointing: PointingRange, sectors: list[Sector]) -> None:
        self.p = pointing
        (a0, a1), (e0, e1) = pointing.az, pointing.el
        hf, vf = pointing.hfov_rad, pointing.vfov_rad
        self.az = tile_centres(a0 - hf / 2, a1 + hf / 2, hf)  # (cols,)
        self.el = tile_centres(e0 - vf / 2, e1 + vf / 2, vf)[::-1]  # (rows,) top first
        self.shape = (self.el.size, self.az.size)
        self.space = spaces.Discrete(self.el.size * self.az.size)

    def centre(self, k: int) -> tuple[float, float]:
        r, c = divmod(k, self.az.size)
        return float(self.az[c]), float(self.el[r])

    def reset(self, gimbal: GimbalState) -> None:
        pass

    def target(self, action: Any, gimbal: GimbalState) -> tuple[float, float]:
        return self.centre(_as_index(action, int(self.space.n)))


class SectorAction:
    """``Discrete(n_sectors)``: a protected sector (highest priority first), scanned by a
    built-in boustrophedon over FOV tiles inside it, ``dwell_steps`` windows per tile.
    Each sector keeps its place in its sweep when the policy switches away and back."""

    def __init__(self, cfg: ActionConfig, pointing: PointingRange, sectors: list[Sector]) -> None:
        if cfg.dwell_steps < 1:
            raise ValueError(f"action.dwell_steps={cfg.dwell_steps} must be >= 1")
        self.dwell = cfg.dwell_steps
        self.sweeps = []
        for s in sectors:
            az = tile_centres(*s.az_rad, pointing.hfov_rad)
            el = tile_centres(*s.el_rad, pointing.vfov_rad)
            path = [
                pointing.clip(float(a), float(e))
                for r, e in enumerate(el)
                for a in (az if r % 2 == 0 else az[::-1])
            ]
            self.sweeps.append(path)
        self.space = spaces.Discrete(len(sectors))

    def reset(self, gimbal: GimbalState) -> None:
        self._pos = [0] * len(self.sweeps)
        self._count = [0] * len(self.sweeps)

    def target(self, action: Any, gimbal: GimbalState) -> tuple[float, float]:
        k = _as_index(action, int(self.space.n))
        path = self.sweeps[k]
        cmd = path[self._pos[k]]
        self._count[k] += 1
        if self._count[k] >= self.dwell:
            self._pos[k], self._count[k] = (self._pos[k] + 1) % len(path), 0
        return cmd


ACTIONS = {
    "continuous": ContinuousAction,
    "discrete_grid": DiscreteGridAction,
    "sector": SectorAction,
}
"""Action types by ``type``."""
