"""The site: horizon, buildings, trees, masts and clouds as contrast edges at world bearings.

Every structure is a set of straight segments in (azimuth, elevation) with a log-intensity
step ``dL >= 0`` across it and the side that is brighter. Static segments never move in
world bearings, so they fire only while the camera turns; cloud segments drift slowly in
azimuth and carry a wide blur (soft, low-contrast edges). The sky's smooth brightness
gradient in elevation is a separate field term (see ``SyntheticWorld``).

Bright-side convention: ``bright = +1`` when the left normal of the segment's direction in
(az, el) coordinates, ``(-d_el, d_az)``, points to the brighter side. Image rows grow
downward while elevation grows upward, so the image-plane left normal has the opposite
sense (the world flips the sign once when it projects).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from er_core.pose import ray_of_bearing
from er_core.sim.config import SceneConfig

_MAX_SEG_RAD = math.radians(0.08)  # longer segments are split (keeps projection linear)
_DEG = math.radians(1.0)


@dataclass
class Segments:
    """A set of world-bearing edge segments (struct of arrays)."""

    az: np.ndarray  # (S, 2) end-point azimuths [rad]
    el: np.ndarray  # (S, 2) end-point elevations [rad]
    dL: np.ndarray  # (S,) log-intensity step [log_e], >= 0
    bright: np.ndarray  # (S,) +1 / -1 bright side (bearing-space left normal)
    blur_px: np.ndarray  # (S,) across-edge blur sigma on top of the PSF [px]
    drift_rad_s: np.ndarray  # (S,) azimuth drift [rad/s] (clouds), 0 for structure

    @property
    def size(self) -> int:
        return int(self.dL.size)

    def rays_W(self, t_s: float = 0.0) -> np.ndarray:
        """(S, 2, 3) world rays of the end points at time ``t_s`` (drift applied)."""
        az = self.az + (self.drift_rad_s * t_s)[:, None]
        return ray_of_bearing(az, self.el)

    @staticmethod
    def concat(parts: list[Segments]) -> Segments:
        return Segments(
            *[
                np.concatenate([getattr(p, f) for p in parts])
                for f in ("az", "el", "dL", "bright", "blur_px", "drift_rad_s")
            ]
        )


def _split(az: np.ndarray, el: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Split (S, 2) segments into pieces no longer than ``_MAX_SEG_RAD``; returns the
    pieces' az, el and the index of the parent segment."""
    length = np.hypot(np.diff(az, axis=1)[:, 0], np.diff(el, axis=1)[:, 0])
    k = np.maximum(1, np.ceil(length / _MAX_SEG_RAD)).astype(int)
    parent = np.repeat(np.arange(az.shape[0]), k)
    i = np.concatenate([np.arange(n) for n in k]) if k.size else np.zeros(0, int)
    f0 = i / k[parent]
    f1 = (i + 1) / k[parent]
    a0, a1 = az[parent, 0], az[parent, 1]
    e0, e1 = el[parent, 0], el[parent, 1]
    naz = np.stack([a0 + f0 * (a1 - a0), a0 + f1 * (a1 - a0)], axis=1)
    nel = np.stack([e0 + f0 * (e1 - e0), e0 + f1 * (e1 - e0)], axis=1)
    return naz, nel, parent


def _segments(az, el, dL, bright, blur_px=0.0, drift=0.0) -> Segments:
    az = np.asarray(az, float).reshape(-1, 2)
    el = np.asarray(el, float).reshape(-1, 2)
    n = az.shape[0]
    naz, nel, parent = _split(az, el)
    full = [np.broadcast_to(np.asarray(v, float), (n,))[parent] for v in (dL, bright)]
    rest = [np.broadcast_to(np.asarray(v, float), (n,))[parent] for v in (blur_px, drift)]
    return Segments(naz, nel, full[0], full[1], rest[0], rest[1])


def _polygon(az_c, el_c, r_az, r_el, n, rng=None, rough=0.0):
    """Closed polygon (n, 2) end points around a centre, counter-clockwise in (az, el)."""
    th = np.linspace(0.0, 2 * math.pi, n + 1)
    rad = 1.0 + (rough * rng.standard_normal(n + 1) if rng is not None else 0.0)
    rad[-1] = rad[0]
    a = az_c + r_az * rad * np.cos(th)
    e = el_c + r_el * rad * np.sin(th)
    return np.stack([a[:-1], a[1:]], 1), np.stack([e[:-1], e[1:]], 1)


# ----------------------------------------------------------------------------- builders
# One structure per call; each kind draws from its own child of the layout seed, in a fixed
# order, so adding a building never moves a tree.
@dataclass(frozen=True)
class Site:
    """What the structure builders read besides their stream."""

    cfg: SceneConfig
    horizon_el: Callable[[float], float]  # azimuth [rad] -> horizon elevation [rad]
    contrast_scale: float  # the lighting's contrast factor [-]


def horizon_profile(cfg: SceneConfig, rng: np.random.Generator) -> tuple[np.ndarray, np.ndarray]:
    """Horizon vertices every 0.05 deg: az, el [rad], a sum of a few random undulations."""
    az0, az1 = np.radians(cfg.field_az_deg)
    n_v = math.ceil((az1 - az0) / math.radians(0.05)) + 1
    az_v = np.linspace(az0, az1, n_v)
    el_v = np.full(n_v, math.radians(cfg.horizon_el_deg))
    for _ in range(6):
        wl = rng.uniform(0.5, 8.0) * _DEG
        el_v += (
            math.radians(cfg.horizon_relief_deg)
            / 3
            * np.sin(2 * math.pi * az_v / wl + rng.uniform(0, 2 * math.pi))
        )
    return az_v, el_v


def building(site: Site, rng: np.random.Generator) -> list[Segments]:
    """One building: left, top and right outline (darker than the sky), rows of windows."""
    cfg, contrast_scale, deg = site.cfg, site.contrast_scale, _DEG
    az0, az1 = np.radians(cfg.field_az_deg)
    w = rng.uniform(*cfg.building_width_deg) * deg
    h = rng.uniform(*cfg.building_height_deg) * deg
    a = rng.uniform(az0 + w, az1 - w)
    base = site.horizon_el(a) - 0.05 * deg
    c = rng.uniform(*cfg.building_contrast)
    top = base + h
    # outline counter-clockwise from bottom-right: right side up, top leftward, left down
    parts = [
        _segments(
            [[a + w / 2, a + w / 2], [a + w / 2, a - w / 2], [a - w / 2, a - w / 2]],
            [[base, top], [top, top], [top, base]],
            c * contrast_scale,
            -1.0,  # interior on the left of a ccw outline is dark: sky is bright
        )
    ]
    n_rows = int(rng.integers(0, 4))
    for r in range(n_rows):
        e = base + h * (r + 1) / (n_rows + 1)
        parts.append(
            _segments(
                [[a - 0.4 * w, a + 0.4 * w]],
                [[e, e]],
                rng.uniform(0.1, 0.4) * contrast_scale,
                float(rng.choice([-1.0, 1.0])),
            )
        )
    return parts


def tree(site: Site, rng: np.random.Generator) -> list[Segments]:
    """One tree: a rough dark crown outline plus short foliage texture segments inside."""
    cfg, contrast_scale, deg = site.cfg, site.contrast_scale, _DEG
    az0, az1 = np.radians(cfg.field_az_deg)
    d = rng.uniform(*cfg.tree_size_deg) * deg
    a = rng.uniform(az0 + d, az1 - d)
    e = site.horizon_el(a) + 0.45 * d
    pa, pe = _polygon(a, e, d / 2, d / 2, 24, rng, rough=0.15)
    crown = _segments(pa, pe, rng.uniform(0.5, 1.0) * contrast_scale, -1.0)
    n_tex = int(30 * d / deg / 0.3)
    ca = a + rng.uniform(-0.4, 0.4, n_tex) * d
    ce = e + rng.uniform(-0.4, 0.4, n_tex) * d
    ln = rng.uniform(0.01, 0.04, n_tex) * deg
    th = rng.uniform(0, math.pi, n_tex)
    texture = _segments(
        np.stack([ca - ln * np.cos(th) / 2, ca + ln * np.cos(th) / 2], 1),
        np.stack([ce - ln * np.sin(th) / 2, ce + ln * np.sin(th) / 2], 1),
        rng.uniform(0.1, 0.5, n_tex) * contrast_scale,
        rng.choice([-1.0, 1.0], n_tex),
    )
    return [crown, texture]


def mast(site: Site, rng: np.random.Generator) -> list[Segments]:
    """One mast: two close vertical edges (a dark lattice 2-4 px wide) and cross braces."""
    cfg, contrast_scale, deg = site.cfg, site.contrast_scale, _DEG
    az0, az1 = np.radians(cfg.field_az_deg)
    a = rng.uniform(az0 + deg, az1 - deg)
    base = site.horizon_el(a)
    h = rng.uniform(0.8, 2.5) * deg
    half = rng.uniform(0.01, 0.02) * deg
    edges = _segments(
        [[a - half, a - half], [a + half, a + half]],
        [[base + h, base], [base, base + h]],
        0.8 * contrast_scale,
        -1.0,  # both edges have the dark lattice on their left normal
    )
    n_br = int(h / (0.1 * deg))
    eb = base + np.arange(1, n_br + 1) * 0.1 * deg
    braces = _segments(
        np.tile([[a - half, a + half]], (n_br, 1)),
        np.stack([eb, eb + 0.05 * deg], 1),
        0.3 * contrast_scale,
        -1.0,
    )
    return [edges, braces]


def point_feature(site: Site, rng: np.random.Generator) -> Segments:
    """One compact static feature (a distant light, a pole or tree top, an antenna tip): a
    square one or two pixels wide, brighter or darker than its surroundings, at a random
    height above the local horizon."""
    cfg, deg = site.cfg, _DEG
    az0, az1 = np.radians(cfg.field_az_deg)
    a = rng.uniform(az0, az1)
    e = float(site.horizon_el(a)) + rng.uniform(*cfg.point_el_deg) * deg
    h = 0.5 * rng.uniform(*cfg.point_size_deg) * deg
    dL = rng.uniform(*cfg.point_contrast) * site.contrast_scale
    ha = h / math.cos(e)
    pa = np.array([a - ha, a + ha, a + ha, a - ha])  # counter-clockwise in (az, el)
    pe = np.array([e - h, e - h, e + h, e + h])
    return _segments(
        np.stack([pa, np.roll(pa, -1)], 1),
        np.stack([pe, np.roll(pe, -1)], 1),
        dL,
        float(rng.choice([-1.0, 1.0])),  # +1: brighter inside (on the left of a ccw outline)
    )


def cloud(site: Site, rng: np.random.Generator) -> Segments:
    """One soft, drifting cloud outline (brighter inside)."""
    cfg, contrast_scale, deg = site.cfg, site.contrast_scale, _DEG
    az0, az1 = np.radians(cfg.field_az_deg)
    ra = rng.uniform(0.5, 3.0) * deg
    re = rng.uniform(0.2, 0.8) * deg
    a = rng.uniform(az0, az1)
    e = rng.uniform(1.5, 12.0) * deg
    pa, pe = _polygon(a, e, ra, re, 48, rng, rough=0.12)
    return _segments(
        pa,
        pe,
        cfg.cloud_contrast * contrast_scale,
        1.0,  # brighter inside: on the left of a ccw outline
        cfg.cloud_blur_px,
        math.radians(cfg.cloud_drift_deg_s),
    )


class Scene:
    """The static site and its clouds, built once from ``cfg.layout_seed``.

    Attributes:
        structure: static segments (horizon, buildings, trees, masts, compact features).
        clouds: drifting soft segments.
    """

    def __init__(self, cfg: SceneConfig, contrast_scale: float = 1.0) -> None:
        self.cfg = cfg
        rng = np.random.default_rng(cfg.layout_seed)
        # spawn(6)'s first five children are spawn(5)'s: adding points moved nothing
        g_hor, g_bld, g_tree, g_mast, g_cloud, g_point = rng.spawn(6)
        self._hor_az, self._hor_el = horizon_profile(cfg, g_hor)
        parts = [
            _segments(
                np.stack([self._hor_az[:-1], self._hor_az[1:]], 1),
                np.stack([self._hor_el[:-1], self._hor_el[1:]], 1),
                cfg.horizon_contrast,
                1.0,  # sky above: bright on the left of +az
            )
        ]
        site = Site(cfg, self.horizon_el, contrast_scale)
        for n, build, g in (
            (cfg.n_buildings, building, g_bld),
            (cfg.n_trees, tree, g_tree),
            (cfg.n_masts, mast, g_mast),
        ):
            for _ in range(n):
                parts += build(site, g)
        parts += [point_feature(site, g_point) for _ in range(cfg.n_points)]
        self.structure = Segments.concat(parts)
        cl = [cloud(site, g_cloud) for _ in range(cfg.n_clouds)]
        self.clouds = Segments.concat(cl) if cl else _segments([], [], [], [])
        self.cloud_az = self.clouds.az.mean(axis=1)  # (Sc,) segment centres at t = 0 [rad]
        self.cloud_el = self.clouds.el.mean(axis=1)
        self.sky_gradient_per_rad = cfg.sky_gradient_per_deg / _DEG * contrast_scale
        s = self.structure
        self._rays_structure = ray_of_bearing(s.az, s.el)  # (S, 2, 3)
        self._az_lo = s.az.min(axis=1)
        self._az_hi = s.az.max(axis=1)

    def horizon_el(self, az_rad: float | np.ndarray) -> np.ndarray:
        """Horizon elevation at an azimuth [rad] (flat outside the site's span)."""
        return np.interp(az_rad, self._hor_az, self._hor_el)

    def structure_near(self, az_lo: float, az_hi: float) -> np.ndarray:
        """Indices of static segments that may lie within ``[az_lo, az_hi]`` [rad]."""
        return np.flatnonzero((self._az_hi >= az_lo) & (self._az_lo <= az_hi))

    def structure_rays(self, idx: np.ndarray) -> np.ndarray:
        """(k, 2, 3) world rays of the static segments ``idx``."""
        return self._rays_structure[idx]
