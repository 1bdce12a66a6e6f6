"""Scenario configuration of the synthetic world: frozen dataclasses loaded from YAML.

A scenario file either lists every key (``configs/scenarios/default.yaml``) or names a base
with ``inherit: <name>`` and overrides a few keys (mappings merge recursively, lists are
replaced). The merged mapping goes through :func:`er_core.config.from_mapping`, so an unknown
or missing key fails with its dotted path (``default.sensor.ba_rate_hz: missing key``).
Degrees appear only here (``_deg``); the simulator converts once, at construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from er_core.config import load_named, packaged

SCENARIO_DIR = packaged("er_core", "configs", "scenarios")
"""The shipped scenarios (``er_core/configs/scenarios/<name>.yaml``)."""


@dataclass(frozen=True)
class CameraSection:
    focal_mm: float = 30.0  # lens focal length [mm] (EVK4 HD, 4.86 um pixels)
    binning: int = 1  # 1: 1280x720; 2: 640x360 with the same field of view

    def __post_init__(self) -> None:
        if self.focal_mm <= 0 or self.binning not in (1, 2, 4):
            raise ValueError(f"need focal_mm > 0 and binning in (1, 2, 4), got {self}")


@dataclass(frozen=True)
class SensorConfig:
    contrast_on: float = 0.25  # mean ON threshold [log_e]
    contrast_off: float = 0.25  # mean OFF threshold [log_e]
    contrast_sigma: float = 0.03  # per-pixel threshold spread (fixed pattern) [log_e]
    refractory_us: int = 100  # dead time after an event [us]
    ba_rate_hz: float = 0.1  # median background activity per pixel (day) [Hz]
    ba_spread_decades: float = 0.2  # log-normal spread of the per-pixel BA rate [decades]
    ba_on_fraction: float = 0.6  # ON share of BA events [0..1]
    hot_pixel_fraction: float = 0.0002  # share of pixels that are hot [0..1]
    hot_rate_hz: float = 100.0  # median hot-pixel rate [Hz]
    hot_spread_decades: float = 0.5  # log-normal spread of hot-pixel rates [decades]
    psf_sigma_px: float = 0.6  # optical blur (Gaussian sigma) [px]
    jitter_us: float = 30.0  # timestamp jitter of signal events (day) [us]
    rate_limit_ev_s: float = 0.0  # event-rate controller cap; 0 = off [events/s]
    rate_limit_slice_us: int = 1000  # the controller's time slice [us]
    fpn_seed: int = 7  # fixed-pattern seed: thresholds and hot pixels belong to the sensor

    def __post_init__(self) -> None:
        if min(self.contrast_on, self.contrast_off) <= 0.02 or self.contrast_sigma < 0:
            raise ValueError(f"thresholds must exceed 0.02 and sigma be >= 0, got {self}")
        if self.refractory_us < 0 or self.ba_rate_hz < 0 or self.hot_rate_hz < 0:
            raise ValueError("refractory_us, ba_rate_hz and hot_rate_hz must be >= 0")
        if not 0 <= self.hot_pixel_fraction <= 0.1 or not 0 <= self.ba_on_fraction <= 1:
            raise ValueError("hot_pixel_fraction must be in [0, 0.1], ba_on_fraction in [0, 1]")
        if self.rate_limit_ev_s < 0 or self.rate_limit_slice_us <= 0:
            raise ValueError("rate_limit_ev_s must be >= 0 and rate_limit_slice_us > 0")


@dataclass(frozen=True)
class GimbalConfig:
    yaw_limits_deg: tuple[float, float] = (-170.0, 170.0)  # joint limits [deg]
    pitch_limits_deg: tuple[float, float] = (-20.0, 60.0)  # joint limits [deg]
    max_rate_deg_s: float = 180.0  # slew rate limit [deg/s]
    max_accel_deg_s2: float = 720.0  # acceleration limit [deg/s^2]
    settle_hz: float = 25.0  # natural frequency of the settling response [Hz]
    settle_damping: float = 0.7  # damping ratio of the settling response [-]
    encoder_noise_urad: float = 15.0  # feedback noise (1 sigma) [urad]
    encoder_bits: int = 20  # encoder resolution per turn [bits]
    feedback_hz: float = 1000.0  # pose feedback rate [Hz]
    initial_yaw_deg: float = 0.0  # start attitude [deg]
    initial_pitch_deg: float = 1.0  # start attitude [deg]

    def __post_init__(self) -> None:
        if self.max_rate_deg_s <= 0 or self.max_accel_deg_s2 <= 0 or self.settle_hz <= 0:
            raise ValueError("max_rate_deg_s, max_accel_deg_s2 and settle_hz must be > 0")
        if not 100 <= self.feedback_hz <= 100_000 or 1e6 % self.feedback_hz:
            raise ValueError(f"feedback_hz={self.feedback_hz} must divide 1e6, in [100, 1e5]")
        for name in ("yaw_limits_deg", "pitch_limits_deg"):
            lo, hi = getattr(self, name)
            if not lo < hi:
                raise ValueError(f"{name}={(lo, hi)} must increase")


@dataclass(frozen=True)
class SceneConfig:
    layout_seed: int = 3  # the site is fixed: its own seed, not the episode's
    field_az_deg: tuple[float, float] = (-45.0, 45.0)  # azimuth span of the site [deg]
    horizon_el_deg: float = -0.3  # mean horizon elevation [deg]
    horizon_relief_deg: float = 0.25  # terrain undulation amplitude [deg]
    horizon_contrast: float = 0.9  # log(sky / ground) [log_e]
    n_buildings: int = 18  # buildings on the horizon [-]
    building_height_deg: tuple[float, float] = (0.1, 0.8)  # [deg]
    building_width_deg: tuple[float, float] = (0.2, 1.5)  # [deg]
    building_contrast: tuple[float, float] = (0.3, 1.2)  # against the sky [log_e]
    n_trees: int = 30  # tree crowns (foliage texture) [-]
    tree_size_deg: tuple[float, float] = (0.15, 0.6)  # crown diameter [deg]
    n_masts: int = 3  # thin lattice masts [-]
    n_clouds: int = 6  # soft cloud outlines [-]
    cloud_contrast: float = 0.08  # [log_e]
    cloud_blur_px: float = 6.0  # soft edge width (sigma) [px]
    cloud_drift_deg_s: float = 0.05  # drift in azimuth [deg/s]
    sky_gradient_per_deg: float = 0.03  # sky log-brightness gradient in elevation [1/deg]

    def __post_init__(self) -> None:
        if not self.field_az_deg[0] < self.field_az_deg[1]:
            raise ValueError(f"field_az_deg={self.field_az_deg} must increase")
        if min(self.n_buildings, self.n_trees, self.n_masts, self.n_clouds) < 0:
            raise ValueError("object counts must be >= 0")


@dataclass(frozen=True)
class ScanConfig:
    pattern: Literal["sweep", "raster", "stare"] = "sweep"  # the CLI's scan policy
    az_range_deg: tuple[float, float] = (-15.0, 15.0)  # sweep / raster span [deg]
    el_deg: tuple[float, ...] = (1.5,)  # raster rows (the sweep uses the first) [deg]
    rate_deg_s: float = 60.0  # sweep rate [deg/s]
    step_deg: float = 8.0  # raster step between dwells [deg]
    dwell_ms: float = 300.0  # raster dwell [ms]

    def __post_init__(self) -> None:
        if not self.az_range_deg[0] <= self.az_range_deg[1] or not self.el_deg:
            raise ValueError("az_range_deg must increase and el_deg be non-empty")
        if self.rate_deg_s <= 0 or self.step_deg <= 0 or self.dwell_ms < 0:
            raise ValueError("rate_deg_s and step_deg must be > 0, dwell_ms >= 0")


@dataclass(frozen=True)
class TargetConfig:
    model: Literal["m30t", "mavic3"] = "m30t"  # airframe class (registry in targets.py)
    state: Literal["hover", "approach", "translate", "spin"] = "hover"  # flight state
    az_deg: float = 0.0  # start bearing [deg]
    range_m: float = 1000.0  # start slant range [m]
    alt_m: float = 60.0  # height above the camera [m]
    speed_m_s: float = 0.0  # approach / translation speed [m/s]
    direction: float = 1.0  # translation sense: +1 to the right, -1 to the left [-]
    rotor_rev_s: float = 0.0  # hover rotor speed; 0 = the model's default [rev/s]
    spin_deg_s: float = 90.0  # yaw rate in the spin state [deg/s]
    contrast: float = -0.5  # body contrast against the sky at 0 m (dark < 0) [-]

    def __post_init__(self) -> None:
        if not 50 <= self.range_m <= 20_000 or self.speed_m_s < 0:
            raise ValueError(f"range_m={self.range_m} must be in [50, 2e4], speed_m_s >= 0")
        if self.rotor_rev_s and not 20 <= self.rotor_rev_s <= 250:
            raise ValueError(f"rotor_rev_s={self.rotor_rev_s} must be 0 or in [20, 250]")
        if not -0.95 <= self.contrast <= 2.0:
            raise ValueError(f"contrast={self.contrast} must be in [-0.95, 2]")


@dataclass(frozen=True)
class RandomTargetsConfig:
    count: int = 0  # targets drawn at every reset from the episode seed [-]
    range_m: tuple[float, float] = (500.0, 2500.0)  # uniform [m]
    az_deg: tuple[float, float] = (-20.0, 20.0)  # uniform [deg]
    alt_m: tuple[float, float] = (30.0, 200.0)  # uniform [m]
    speed_m_s: tuple[float, float] = (3.0, 15.0)  # uniform, for moving states [m/s]
    models: tuple[str, ...] = ("m30t", "mavic3")  # drawn uniformly
    states: tuple[str, ...] = ("hover", "approach", "translate", "spin")  # drawn uniformly

    def __post_init__(self) -> None:
        if self.count < 0 or not self.models or not self.states:
            raise ValueError("count must be >= 0; models and states non-empty")


@dataclass(frozen=True)
class DistractorConfig:
    kind: Literal["bird", "kite", "aircraft"] = "bird"  # registry in distractors
    az_deg: float = 0.0  # start bearing [deg]
    el_deg: float = 2.0  # start elevation [deg]
    range_m: float = 300.0  # slant range [m]
    speed_m_s: float = 10.0  # crossing speed (signed: + to the right) [m/s]
    size_m: float = 0.8  # wingspan / kite span / aircraft length [m]
    freq_hz: float = 6.0  # wing beat / flutter; unused for aircraft [Hz]
    contrast: float = -0.4  # against the sky [-]


@dataclass(frozen=True)
class InsectConfig:
    rate_hz: float = 0.0  # fly-bys per second [1/s]
    size_px: tuple[float, float] = (20.0, 80.0)  # defocused blob diameter [px]
    speed_px_s: tuple[float, float] = (1500.0, 6000.0)  # image speed [px/s]
    contrast: float = -0.15  # defocused, so weak [-]
    wingbeat_hz: tuple[float, float] = (150.0, 400.0)  # [Hz]


@dataclass(frozen=True)
class ScenarioConfig:
    name: str = "default"
    description: str = ""
    lighting: Literal["day", "dusk", "night"] = "day"  # presets in sensor.LIGHTING
    visibility_m: float = 15000.0  # meteorological visibility (contrast attenuation) [m]
    # x the propeller model's events per blade pass (er_core.sim.movers): its one factor no
    # public recording calibrates (bench/yield_sensitivity.py measures what it moves)
    propeller_gain: float = 1.0
    window_us: int = 100_000  # ground-truth / step window [us]
    substep_us: int = 1000  # finest linearisation step while the camera moves [us]
    # times of the sky's events while the camera pitches: "independent" of the row;
    # "sweep" (the env's v0 ids) ties them to the row, so every sky patch fires at a fixed
    # phase of each linear sub-step: a comb at the sub-step rate (bench/clutter_spectrum.py)
    sky_timing: Literal["independent", "sweep"] = "independent"
    camera: CameraSection = CameraSection()
    sensor: SensorConfig = SensorConfig()
    gimbal: GimbalConfig = GimbalConfig()
    scene: SceneConfig = SceneConfig()
    scan: ScanConfig = ScanConfig()
    targets: tuple[TargetConfig, ...] = (TargetConfig(),)
    random_targets: RandomTargetsConfig = RandomTargetsConfig()
    distractors: tuple[DistractorConfig, ...] = ()
    insects: InsectConfig = InsectConfig()

    def __post_init__(self) -> None:
        if self.window_us <= 0 or self.substep_us <= 0 or self.window_us % self.substep_us:
            raise ValueError(
                f"window_us={self.window_us} must be a positive multiple of "
                f"substep_us={self.substep_us}"
            )
        if self.visibility_m <= 0:
            raise ValueError(f"visibility_m={self.visibility_m} must be > 0")
        if not 0 < self.propeller_gain <= 100:
            raise ValueError(f"propeller_gain={self.propeller_gain} must be in (0, 100]")


def load_scenario(path_or_name: str | Path = "default") -> ScenarioConfig:
    """Load a scenario YAML (a path, or a name in ``configs/scenarios``), ``inherit``
    chain resolved."""
    return load_named(ScenarioConfig, path_or_name, SCENARIO_DIR, "scenario")
