"""Fixed scan policies that drive the gimbal for ``eventradar simulate`` (sweep, raster, stare).

A policy is called once per window, before ``world.step``, and issues gimbal commands. The
learned policies of the environment replace it; these are the baselines the paper uses.
"""

from __future__ import annotations

import math
from collections.abc import Callable

from er_core.sim.config import ScanConfig

_ARRIVED_RAD = 1e-4


class Sweep:
    """Back-and-forth in azimuth at ``rate_deg_s`` between the ends of ``az_range_deg``."""

    def __init__(self, cfg: ScanConfig) -> None:
        self.ends = [math.radians(a) for a in cfg.az_range_deg]
        self.el = math.radians(cfg.el_deg[0])
        self.rate = math.radians(cfg.rate_deg_s)
        self.leg = 1

    def __call__(self, world, t_us: int) -> None:
        yaw = float(world.gimbal.angles[0])
        if abs(yaw - self.ends[self.leg]) < _ARRIVED_RAD:
            self.leg = 1 - self.leg
        world.command(self.ends[self.leg], self.el, rate_rad_s=self.rate)


class Raster:
    """Boustrophedon over the rows ``el_deg``: step ``step_deg`` (at ``slew_rate_deg_s`` if
    set), dwell ``dwell_ms`` each."""

    def __init__(self, cfg: ScanConfig) -> None:
        lo, hi = cfg.az_range_deg
        n = max(1, math.floor((hi - lo) / cfg.step_deg + 1e-9) + 1)
        azs = [math.radians(lo + i * cfg.step_deg) for i in range(n)]
        self.points = []
        for r, el in enumerate(cfg.el_deg):
            row = azs if r % 2 == 0 else azs[::-1]
            self.points += [(a, math.radians(el)) for a in row]
        self.dwell_us = int(cfg.dwell_ms * 1000)
        self.rate = math.radians(cfg.slew_rate_deg_s) if cfg.slew_rate_deg_s > 0 else None
        self.i = 0
        self.arrived_us: int | None = None

    def __call__(self, world, t_us: int) -> None:
        az, el = self.points[self.i]
        g = world.gimbal
        if g.at_rest and abs(g.angles[0] - az) < _ARRIVED_RAD and abs(g.angles[1] - el) < 1e-3:
            if self.arrived_us is None:
                self.arrived_us = t_us
            elif t_us - self.arrived_us >= self.dwell_us:
                self.i = (self.i + 1) % len(self.points)
                self.arrived_us = None
                az, el = self.points[self.i]
        world.command(az, el, rate_rad_s=self.rate)


class Stare:
    """Hold the centre of the azimuth range at the first row."""

    def __init__(self, cfg: ScanConfig) -> None:
        self.az = math.radians(0.5 * sum(cfg.az_range_deg))
        self.el = math.radians(cfg.el_deg[0])

    def __call__(self, world, t_us: int) -> None:
        world.command(self.az, self.el)


SCAN_POLICIES: dict[str, Callable[[ScanConfig], Callable]] = {
    "sweep": Sweep,
    "raster": Raster,
    "stare": Stare,
}
"""Registry keyed by ``ScanConfig.pattern``."""


def make_scan(cfg: ScanConfig):
    if cfg.pattern not in SCAN_POLICIES:
        raise ValueError(f"scan.pattern={cfg.pattern!r} is not one of {sorted(SCAN_POLICIES)}")
    return SCAN_POLICIES[cfg.pattern](cfg)
