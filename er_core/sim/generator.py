"""Episode generator: the drones an episode adds to its scenario, drawn from a seeded stream.

Usage::

    gen = DroneGenerator.from_config(cfg.random_targets, manoeuvres=True)
    targets = gen(rng)  # tuple of TargetConfig, gen.count of them

Design notes. One generator serves both users of random drones: the world draws its
scenario's ``random_targets`` with it, and the env's synthetic backend injects one built
from its ``IntruderConfig`` (the same field names, approach state only). The generator draws
*configs* only; the world builds each :class:`~er_core.sim.movers.Drone` with a child
stream of its own, so a drone's own randomness (wobble, rotor speeds) never shares a stream
with the draws that placed it. The draws per drone, in order: the state (when there is more
than one), the model, azimuth, range, altitude, speed (moving states), then, with
``manoeuvres``, the translation sense and the spin rate (the scenario's random targets draw
them whatever their state). Any change to this order changes every seeded episode.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from typing import Any

import numpy as np

from er_core.sim.config import TargetConfig

SPIN_DEG_S = (45.0, 180.0)  # spin-state yaw rate of a generated drone, uniform [deg/s]


@dataclass(frozen=True)
class DroneGenerator:
    """Draws ``count`` drones per episode; ranges are uniform ``(lo, hi)``."""

    count: int
    models: tuple[str, ...]  # airframes (``movers.DRONE_MODELS``), drawn uniformly
    az_deg: tuple[float, float]  # start bearing [deg]
    range_m: tuple[float, float]  # start slant range [m]
    alt_m: tuple[float, float]  # height above the camera [m]
    speed_m_s: tuple[float, float]  # speed of the moving states [m/s]
    states: tuple[str, ...] = ("approach",)  # flight states, drawn uniformly
    manoeuvres: bool = False  # also draw translation sense (+-1) and spin rate

    def __post_init__(self) -> None:
        if self.count < 0:
            raise ValueError(f"count={self.count} must be >= 0")
        if not self.models or not self.states:
            raise ValueError(f"models={self.models} and states={self.states} must be non-empty")

    @classmethod
    def from_config(cls, cfg: Any, **overrides: Any) -> DroneGenerator:
        """From a config dataclass with (a subset of) the generator's field names:
        ``RandomTargetsConfig``, ``er_env.config.IntruderConfig``."""
        kw = {f.name: getattr(cfg, f.name) for f in dataclasses.fields(cfg)}
        return cls(**(kw | overrides))

    def __call__(self, rng: np.random.Generator) -> tuple[TargetConfig, ...]:
        """The episode's drones (their track ids and own streams are the world's)."""
        return tuple(self._one(rng) for _ in range(self.count))

    def _one(self, rng: np.random.Generator) -> TargetConfig:
        # a single state costs no draw (as numpy's choice of one item draws nothing)
        state = self.states[0] if len(self.states) == 1 else str(rng.choice(self.states))
        kw: dict[str, Any] = dict(
            model=str(rng.choice(self.models)),
            state=state,
            az_deg=float(rng.uniform(*self.az_deg)),
            range_m=float(rng.uniform(*self.range_m)),
            alt_m=float(rng.uniform(*self.alt_m)),
            speed_m_s=float(rng.uniform(*self.speed_m_s)) if state != "hover" else 0.0,
        )
        if self.manoeuvres:
            kw["direction"] = float(rng.choice([-1.0, 1.0]))
            kw["spin_deg_s"] = float(rng.uniform(*SPIN_DEG_S))
        return TargetConfig(**kw)
