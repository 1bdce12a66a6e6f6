"""Things that move in the sky: drones (targets) and distractors (birds, kites, aircraft,
insects near the lens).

Each object reports, per window, its silhouette (an ellipse: centre track and semi-axes in
pixels, log contrast) and its periodic pulse trains (propeller blade passes, wing beats,
kite flutter). The world turns silhouettes into moving-edge events like the site's edges
(:mod:`er_core.sim.edges`: events ~ swept area x |dL| / C, so a still object against a
still camera emits none) and pulse trains into events directly (:mod:`er_core.sim.pulses`).

Propeller model (per rotor, per blade pass): a dark blade of area ``A_b = BLADE_AREA_FRAC *
d_prop^2`` crosses the rotor disk; with optical blur the per-pixel change is small, and with
the pixels' reference levels at random phase the expected events per pass are
``2 |ln(1 + c)| A_b_px / C`` (one OFF as the blade arrives, one ON as it leaves, per
threshold's worth of log change). ``A_b_px`` falls as ``range^-2`` and ``c = c0 exp(-R / V)``
with the meteorological visibility V, so the count per pass is

    m(R) = PROP_GAIN * G * g_light * 2 |ln(1 + c0 exp(-R/V))| * A_b (f_px / R)^2 / C,

with the scenario's ``propeller_gain`` G (1 by default): no public long-range recording of a
drone calibrates the yield, so it is a knob, and ``bench/yield_sensitivity.py`` measures
how the detector's table moves with it.

Passes are dropped with the model's ``missing_cycle_prob`` (and Poisson zeros), events of a
pass spread over ``PASS_SPREAD`` of the blade-pass period plus Gaussian timestamp jitter.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from er_core.pose import ray_of_bearing
from er_core.sim.config import DistractorConfig, InsectConfig, TargetConfig

PROP_GAIN = 2.0  # blade twist / pitch presents more area than the plan-form estimate
BLADE_AREA_FRAC = 0.04  # blade plan-form area / prop diameter^2 [-]
PASS_SPREAD = 0.3  # fraction of the blade-pass period a pass's events spread over [-]


@dataclass(frozen=True)
class DroneModel:
    span_m: float  # tip-to-tip width incl. propellers [m]
    height_m: float  # body height [m]
    rotors: int
    blades: int
    prop_diameter_m: float
    hover_rev_s: float  # [rev/s]
    missing_cycle_prob: float  # [0..1]


DRONE_MODELS: dict[str, DroneModel] = {
    "m30t": DroneModel(0.90, 0.30, 4, 2, 0.43, 95.0, 0.15),  # DJI M30T class
    "mavic3": DroneModel(0.38, 0.11, 4, 2, 0.24, 130.0, 0.15),  # DJI Mavic 3 class
}
"""Airframe registry keyed by ``TargetConfig.model``."""


@dataclass
class Trains:
    """Pulse trains of one object for one window (struct of arrays, one row per train)."""

    next_us: np.ndarray  # (R,) float64 time of the next pulse [us, absolute]
    period_us: np.ndarray  # (R,) float64
    mean_count: np.ndarray  # (R,) expected events per pulse
    p_miss: np.ndarray  # (R,) probability a pulse is missing
    spread_us: np.ndarray  # (R,) uniform spread of a pulse's events [us]
    offset_px: np.ndarray  # (R, 2) train centre relative to the object centre [px]
    axes_px: np.ndarray  # (R, 2) semi-axes of the emitting area [px]
    ring: bool = False  # events on the outline (flutter) instead of inside (rotor disk)
    first_off: bool = True  # dark pulse: OFF first, then ON


@dataclass
class WorldObject:
    """Base: an object in world coordinates (camera at the origin, frame W, metres)."""

    track_id: int
    kind: str  # ground-truth class
    model: str = ""
    state: str = ""
    contrast0: float = -0.5  # at zero range [-]
    image_plane: bool = False
    alive: bool = True
    appear_us: int = 0  # absent (no events, not on the sensor) before this time [us]
    extra: dict = field(default_factory=dict)

    def position_m(self, t_s: np.ndarray) -> np.ndarray:  # (n, 3)
        raise NotImplementedError

    def size_m(self, t_s: float) -> tuple[float, float]:  # full width, height [m]
        raise NotImplementedError

    def trains(self, t0_us: int, t1_us: int, range_m: float, f_px: float, k: dict) -> Trains | None:
        return None

    def rotor_hz(self) -> float:
        return 0.0

    def freq_hz(self) -> float:
        return 0.0


def _tangent(az_rad: float) -> np.ndarray:
    """Horizontal unit vector to the right of azimuth ``az_rad`` (world frame)."""
    return np.array([math.cos(az_rad), 0.0, -math.sin(az_rad)])


class Drone(WorldObject):
    """A multirotor with a physical parameterisation (see the module docstring)."""

    def __init__(self, cfg: TargetConfig, track_id: int, rng: np.random.Generator) -> None:
        super().__init__(track_id, "drone", cfg.model, cfg.state, cfg.contrast)
        self.appear_us = round(cfg.appear_s * 1e6)
        self.cfg = cfg
        self.spec = DRONE_MODELS[cfg.model]
        self.rng = rng
        az = math.radians(cfg.az_deg)
        el = math.asin(min(0.99, cfg.alt_m / cfg.range_m))
        self.p0 = cfg.range_m * ray_of_bearing(az, el)  # (3,) [m]
        horiz = np.array([self.p0[0], 0.0, self.p0[2]])
        horiz /= np.linalg.norm(horiz)
        if cfg.state == "approach":
            self.vel = -cfg.speed_m_s * horiz
        elif cfg.state == "translate":
            self.vel = cfg.direction * cfg.speed_m_s * _tangent(az)
        else:
            self.vel = np.zeros(3)
        # hover wobble: ~0.2 m at 0.2-0.5 Hz per axis
        self.wob_f = rng.uniform(0.2, 0.5, 3)
        self.wob_ph = rng.uniform(0, 2 * math.pi, 3)
        self.yaw0 = rng.uniform(0, 2 * math.pi)
        self.spin_rad_s = math.radians(cfg.spin_deg_s) if cfg.state == "spin" else 0.0
        spec = self.spec
        base = cfg.rotor_rev_s or spec.hover_rev_s
        if cfg.state in ("approach", "translate"):
            base *= 1 + 0.012 * cfg.speed_m_s  # forward flight needs more thrust
        sense = np.where(np.arange(spec.rotors) % 2 == 0, 1.0, -1.0)  # CW / CCW pairs
        split = 0.08 * np.sign(self.spin_rad_s) * sense  # yaw torque: one pair faster
        self.rev_nominal = base * (1 + split) * (1 + 0.01 * rng.standard_normal(spec.rotors))
        self.rev_factor = np.ones(spec.rotors)
        self.rev_s = self.rev_nominal.copy()
        period = 1e6 / (spec.blades * self.rev_s)
        self.next_us = rng.uniform(0, 1, spec.rotors) * period
        self._hub_angles = math.pi / 4 + np.arange(spec.rotors) * math.pi / 2
        self._p_miss = np.full(spec.rotors, spec.missing_cycle_prob)
        self._disk = np.tile([1.0, 0.3], (spec.rotors, 1))  # rotor disk seen edge-on

    def position_m(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, float).reshape(-1, 1)
        wob = 0.2 * np.sin(2 * math.pi * self.wob_f * t + self.wob_ph)
        return self.p0 + self.vel * t + wob

    def yaw_rad(self, t_s: float) -> float:
        return self.yaw0 + self.spin_rad_s * t_s

    def size_m(self, t_s: float) -> tuple[float, float]:
        # an X airframe's silhouette narrows by 1/sqrt(2) between diagonal and side views
        w = self.spec.span_m * (0.85 + 0.15 * math.cos(4 * self.yaw_rad(t_s)))
        return w, self.spec.height_m

    def prop_mean_count(self, range_m: float, f_px: float, k: dict) -> float:
        """Expected events per blade pass of one rotor at ``range_m`` (module docstring)."""
        c = self.contrast0 * k["contrast_scale"] * math.exp(-range_m / k["visibility_m"])
        area_px = BLADE_AREA_FRAC * self.spec.prop_diameter_m**2 * (f_px / range_m) ** 2
        gain = PROP_GAIN * k["propeller_gain"] * k["bandwidth_gain"]
        return gain * 2 * abs(math.log1p(c)) * area_px / k["c_mean"]

    def expected_prop_events(self, window_us: int, range_m: float, f_px: float, k: dict) -> float:
        """Expected propeller events in a window (before dead time) at ``range_m``."""
        passes = self.spec.blades * self.rev_s.sum() * window_us * 1e-6
        return passes * (1 - self.spec.missing_cycle_prob) * self.prop_mean_count(range_m, f_px, k)

    def trains(self, t0_us: int, t1_us: int, range_m: float, f_px: float, k: dict) -> Trains:
        spec = self.spec
        # rotor speeds wander (Ornstein-Uhlenbeck, tau 2 s, ~1 % rms) window by window
        dt = (t1_us - t0_us) * 1e-6
        noise = self.rng.standard_normal(spec.rotors)
        self.rev_factor += (1 - self.rev_factor) * (dt / 2.0) + (0.01 * math.sqrt(dt)) * noise
        self.rev_s = self.rev_nominal * self.rev_factor
        period = 1e6 / (spec.blades * self.rev_s)
        if self.next_us.min() < t0_us:  # created mid-episode, or a long gap
            behind = np.maximum(0.0, np.ceil((t0_us - self.next_us) / period))
            self.next_us = self.next_us + behind * period
        m = self.prop_mean_count(range_m, f_px, k)
        px = f_px / range_m
        t_mid = 0.5 * (t0_us + t1_us) * 1e-6
        hub = 0.5 * (spec.span_m - spec.prop_diameter_m) * px
        ang = self.yaw_rad(t_mid) + self._hub_angles
        offset = np.empty((spec.rotors, 2))
        offset[:, 0] = hub * np.sin(ang)
        offset[:, 1] = -0.35 * spec.height_m * px
        r = 0.5 * spec.prop_diameter_m * px
        return Trains(
            next_us=self.next_us,
            period_us=period,
            mean_count=np.full(spec.rotors, m),
            p_miss=self._p_miss,
            spread_us=PASS_SPREAD * period,
            offset_px=offset,
            axes_px=self._disk * r,
            first_off=self.contrast0 < 0,
        )

    def rotor_hz(self) -> float:
        return float(self.rev_s.mean())

    def freq_hz(self) -> float:
        return float(self.spec.blades * self.rev_s.mean())


class Bird(WorldObject):
    """Flapping (wing beat at ``freq_hz``; strokes at twice that) alternating with glides."""

    def __init__(self, cfg: DistractorConfig, track_id: int, rng: np.random.Generator) -> None:
        super().__init__(track_id, "bird", "bird", "flap", cfg.contrast)
        self.cfg, self.rng = cfg, rng
        az, el = math.radians(cfg.az_deg), math.radians(cfg.el_deg)
        self.p0 = cfg.range_m * ray_of_bearing(az, el)
        self.vel = cfg.speed_m_s * _tangent(az)
        self.next_us = np.array([rng.uniform(0, 5e5 / max(cfg.freq_hz, 1e-3))])

    def position_m(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, float).reshape(-1, 1)
        return self.p0 + self.vel * t + np.array([0.0, 0.3, 0.0]) * np.sin(1.3 * t)

    def size_m(self, t_s: float) -> tuple[float, float]:
        return self.cfg.size_m, 0.25 * self.cfg.size_m

    def trains(self, t0_us, t1_us, range_m, f_px, k) -> Trains | None:
        dt = (t1_us - t0_us) * 1e-6
        # flap bouts ~1.5 s, glides ~1 s on average
        if self.rng.random() < dt / (1.5 if self.state == "flap" else 1.0):
            self.state = "glide" if self.state == "flap" else "flap"
        if self.state == "glide" or self.cfg.freq_hz <= 0:
            self.next_us = np.array([float(t1_us)])
            return None
        period = 0.5e6 / self.cfg.freq_hz
        self.next_us = np.maximum(self.next_us, float(t0_us))
        px = f_px / range_m
        c = self.contrast0 * k["contrast_scale"] * math.exp(-range_m / k["visibility_m"])
        area = 0.15 * self.cfg.size_m**2 * px**2
        m = 2 * abs(math.log1p(c)) * area / k["c_mean"]
        half = 0.5 * self.cfg.size_m * px
        return Trains(
            self.next_us, np.array([period]), np.array([m]), np.zeros(1),
            np.array([0.4 * period]), np.zeros((1, 2)), np.array([[half, 0.4 * half]]),
        )  # fmt: skip

    def freq_hz(self) -> float:
        return self.cfg.freq_hz if self.state == "flap" else 0.0


class Kite(WorldObject):
    """A tethered kite: slow sway and outline flutter below 25 Hz; large support."""

    def __init__(self, cfg: DistractorConfig, track_id: int, rng: np.random.Generator) -> None:
        super().__init__(track_id, "kite", "kite", "flutter", cfg.contrast)
        self.cfg, self.rng = cfg, rng
        az, el = math.radians(cfg.az_deg), math.radians(cfg.el_deg)
        self.p0 = cfg.range_m * ray_of_bearing(az, el)
        self.side = _tangent(az)
        self.ph = rng.uniform(0, 2 * math.pi, 2)
        self.next_us = np.array([rng.uniform(0, 1e6 / max(cfg.freq_hz, 1e-3))])

    def position_m(self, t_s: np.ndarray) -> np.ndarray:
        t = np.asarray(t_s, float).reshape(-1, 1)
        s = self.cfg.size_m
        sway = 0.3 * s * np.sin(2 * math.pi * 0.25 * t + self.ph[0]) * self.side
        bob = 0.2 * s * np.sin(2 * math.pi * 0.4 * t + self.ph[1]) * np.array([0.0, 1.0, 0.0])
        return self.p0 + sway + bob

    def size_m(self, t_s: float) -> tuple[float, float]:
        return self.cfg.size_m, 0.8 * self.cfg.size_m

    def trains(self, t0_us, t1_us, range_m, f_px, k) -> Trains | None:
        if self.cfg.freq_hz <= 0:
            return None
        period = 1e6 / self.cfg.freq_hz
        self.next_us = np.maximum(self.next_us, float(t0_us))
        px = f_px / range_m
        c = self.contrast0 * k["contrast_scale"] * math.exp(-range_m / k["visibility_m"])
        a, b = 0.5 * self.cfg.size_m * px, 0.4 * self.cfg.size_m * px
        perimeter = math.pi * (a + b)
        amp = 0.03 * self.cfg.size_m * px  # flutter displacement of the outline [px]
        m = 2 * perimeter * amp * abs(math.log1p(c)) / k["c_mean"]
        return Trains(
            self.next_us, np.array([period]), np.array([m]), np.zeros(1),
            np.array([0.5 * period]), np.zeros((1, 2)), np.array([[a, b]]), ring=True,
        )  # fmt: skip

    def freq_hz(self) -> float:
        return self.cfg.freq_hz


class Aircraft(WorldObject):
    """A distant aircraft crossing: silhouette motion only, no rotor comb."""

    def __init__(self, cfg: DistractorConfig, track_id: int, rng: np.random.Generator) -> None:
        super().__init__(track_id, "aircraft", "aircraft", "cruise", cfg.contrast)
        self.cfg = cfg
        az, el = math.radians(cfg.az_deg), math.radians(cfg.el_deg)
        self.p0 = cfg.range_m * ray_of_bearing(az, el)
        self.vel = cfg.speed_m_s * _tangent(az)

    def position_m(self, t_s: np.ndarray) -> np.ndarray:
        return self.p0 + self.vel * np.asarray(t_s, float).reshape(-1, 1)

    def size_m(self, t_s: float) -> tuple[float, float]:
        return self.cfg.size_m, 0.15 * self.cfg.size_m


class Insect(WorldObject):
    """An insect near the lens: a large defocused blob crossing the image plane fast."""

    def __init__(
        self, cfg: InsectConfig, track_id: int, rng: np.random.Generator, t0_us: int, w: int, h: int
    ) -> None:
        super().__init__(track_id, "insect", "insect", "flyby", cfg.contrast, image_plane=True)
        side = rng.integers(4)
        d = rng.uniform(*cfg.size_px)
        along = rng.uniform(0.1, 0.9)
        start = [
            (-d, along * h), (w + d, along * h), (along * w, -d), (along * w, h + d)
        ][side]  # fmt: skip
        aim = np.array([rng.uniform(0.2, 0.8) * w, rng.uniform(0.2, 0.8) * h])
        direction = aim - start
        self.p_img0 = np.array(start, float)
        self.v_img = rng.uniform(*cfg.speed_px_s) * direction / np.linalg.norm(direction)
        self.t_birth_us = t0_us
        self.diam_px = d
        self.wb_hz = rng.uniform(*cfg.wingbeat_hz)
        self.bounds = (w, h)
        self.next_us = np.array([float(t0_us)])

    def centre_px(self, t_us: np.ndarray) -> np.ndarray:
        dt = (np.asarray(t_us, float) - self.t_birth_us) * 1e-6
        return self.p_img0 + self.v_img * dt[:, None]

    def size_px(self) -> tuple[float, float]:
        return self.diam_px, 0.7 * self.diam_px

    def trains(self, t0_us, t1_us, range_m, f_px, k) -> Trains | None:
        c = self.contrast0 * k["contrast_scale"]
        period = 1e6 / self.wb_hz
        self.next_us = np.maximum(self.next_us, float(t0_us))
        m = 0.005 * self.diam_px**2 * 2 * abs(math.log1p(c)) / k["c_mean"]
        a = 0.5 * self.diam_px
        return Trains(
            self.next_us, np.array([period]), np.array([m]), np.zeros(1),
            np.array([0.5 * period]), np.zeros((1, 2)), np.array([[a, 0.7 * a]]),
        )  # fmt: skip

    def freq_hz(self) -> float:
        return self.wb_hz


DISTRACTORS: dict[str, type[WorldObject]] = {"bird": Bird, "kite": Kite, "aircraft": Aircraft}
"""Distractor registry keyed by ``DistractorConfig.kind``."""
