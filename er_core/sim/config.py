"""Scenario configuration of the synthetic world: frozen dataclasses loaded from YAML.

The defaults are ``er_core/configs/scenarios/default.yaml`` (``ScenarioConfig.default()``;
the section dataclasses carry none; list items such as targets keep field defaults, as no
file has a section for them). A scenario file either lists every key (``default.yaml``) or
names a base
with ``inherit: <name>`` and overrides a few keys (mappings merge recursively, lists are
replaced). The merged mapping goes through :func:`er_core.config.from_mapping`, so an unknown
or missing key fails with its dotted path (``default.sensor.ba_rate_hz: missing key``).
Degrees appear only here (``_deg``); the simulator converts once, at construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from er_core.config import Defaults, load_named, packaged

SCENARIO_DIR = packaged("er_core", "configs", "scenarios")
"""The shipped scenarios (``er_core/configs/scenarios/<name>.yaml``)."""


@dataclass(frozen=True)
class CameraSection(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "camera")

    focal_mm: float  # lens focal length [mm] (EVK4 HD, 4.86 um pixels)
    binning: int  # 1: 1280x720; 2: 640x360 with the same field of view

    def __post_init__(self) -> None:
        if self.focal_mm <= 0 or self.binning not in (1, 2, 4):
            raise ValueError(f"need focal_mm > 0 and binning in (1, 2, 4), got {self}")


@dataclass(frozen=True)
class SensorConfig(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "sensor")

    contrast_on: float  # mean ON threshold [log_e]
    contrast_off: float  # mean OFF threshold [log_e]
    contrast_sigma: float  # per-pixel threshold spread (fixed pattern) [log_e]
    refractory_us: int  # dead time after an event [us]
    ba_rate_hz: float  # median background activity per pixel (day) [Hz]
    ba_spread_decades: float  # log-normal spread of the per-pixel BA rate [decades]
    ba_on_fraction: float  # ON share of BA events [0..1]
    hot_pixel_fraction: float  # share of pixels that are hot [0..1]
    hot_rate_hz: float  # median hot-pixel rate [Hz]
    hot_spread_decades: float  # log-normal spread of hot-pixel rates [decades]
    psf_sigma_px: float  # optical blur (Gaussian sigma) [px]
    jitter_us: float  # timestamp jitter of signal events (day) [us]
    rate_limit_ev_s: float  # event-rate controller cap; 0 = off [events/s]
    rate_limit_slice_us: int  # the controller's time slice [us]
    fpn_seed: int  # fixed-pattern seed: thresholds and hot pixels belong to the sensor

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
class GimbalConfig(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "gimbal")

    yaw_limits_deg: tuple[float, float]  # joint limits [deg]
    pitch_limits_deg: tuple[float, float]  # joint limits [deg]
    max_rate_deg_s: float  # slew rate limit [deg/s]
    max_accel_deg_s2: float  # acceleration limit [deg/s^2]
    settle_hz: float  # natural frequency of the settling response [Hz]
    settle_damping: float  # damping ratio of the settling response [-]
    encoder_noise_urad: float  # feedback noise (1 sigma) [urad]
    encoder_bits: int  # encoder resolution per turn [bits]
    feedback_hz: float  # pose feedback rate [Hz]
    initial_yaw_deg: float  # start attitude [deg]
    initial_pitch_deg: float  # start attitude [deg]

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
class SceneConfig(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "scene")

    layout_seed: int  # the site is fixed: its own seed, not the episode's
    field_az_deg: tuple[float, float]  # azimuth span of the site [deg]
    horizon_el_deg: float  # mean horizon elevation [deg]
    horizon_relief_deg: float  # terrain undulation amplitude [deg]
    horizon_contrast: float  # log(sky / ground) [log_e]
    n_buildings: int  # buildings on the horizon [-]
    building_height_deg: tuple[float, float]  # [deg]
    building_width_deg: tuple[float, float]  # [deg]
    building_contrast: tuple[float, float]  # against the sky [log_e]
    n_trees: int  # tree crowns (foliage texture) [-]
    tree_size_deg: tuple[float, float]  # crown diameter [deg]
    n_masts: int  # thin lattice masts [-]
    n_clouds: int  # soft cloud outlines [-]
    cloud_contrast: float  # [log_e]
    cloud_blur_px: float  # soft edge width (sigma) [px]
    cloud_drift_deg_s: float  # drift in azimuth [deg/s]
    sky_gradient_per_deg: float  # sky log-brightness gradient in elevation [1/deg]
    n_points: int  # compact static features (lights, pole and tree tops, antenna tips) [-]
    point_size_deg: tuple[float, float]  # their side, uniform [deg]
    point_contrast: tuple[float, float]  # |log contrast| against the background, uniform
    point_el_deg: tuple[float, float]  # elevation above the local horizon, uniform [deg]

    def __post_init__(self) -> None:
        if not self.field_az_deg[0] < self.field_az_deg[1]:
            raise ValueError(f"field_az_deg={self.field_az_deg} must increase")
        counts = (self.n_buildings, self.n_trees, self.n_masts, self.n_clouds, self.n_points)
        if min(counts) < 0:
            raise ValueError("object counts must be >= 0")
        if not 0 < self.point_size_deg[0] <= self.point_size_deg[1]:
            raise ValueError(f"point_size_deg={self.point_size_deg} must be > 0 and increase")


@dataclass(frozen=True)
class ScanConfig(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "scan")

    pattern: Literal["sweep", "raster", "stare"]  # the CLI's scan policy
    az_range_deg: tuple[float, float]  # sweep / raster span [deg]
    el_deg: tuple[float, ...]  # raster rows (the sweep uses the first) [deg]
    rate_deg_s: float  # sweep rate [deg/s]
    step_deg: float  # raster step between dwells [deg]
    dwell_ms: float  # raster dwell [ms]
    slew_rate_deg_s: float  # raster: rate cap of the steps; 0 = the gimbal's own limit [deg/s]

    def __post_init__(self) -> None:
        if not self.az_range_deg[0] <= self.az_range_deg[1] or not self.el_deg:
            raise ValueError("az_range_deg must increase and el_deg be non-empty")
        if self.rate_deg_s <= 0 or self.step_deg <= 0 or self.dwell_ms < 0:
            raise ValueError("rate_deg_s and step_deg must be > 0, dwell_ms >= 0")
        if self.slew_rate_deg_s < 0:
            raise ValueError(f"slew_rate_deg_s={self.slew_rate_deg_s} must be >= 0")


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
    appear_s: float = 0.0  # absent before this time (takes off, clears cover) [s]

    def __post_init__(self) -> None:
        if self.appear_s < 0:
            raise ValueError(f"appear_s={self.appear_s} must be >= 0")
        if not 50 <= self.range_m <= 20_000 or self.speed_m_s < 0:
            raise ValueError(f"range_m={self.range_m} must be in [50, 2e4], speed_m_s >= 0")
        if self.rotor_rev_s and not 20 <= self.rotor_rev_s <= 250:
            raise ValueError(f"rotor_rev_s={self.rotor_rev_s} must be 0 or in [20, 250]")
        if not -0.95 <= self.contrast <= 2.0:
            raise ValueError(f"contrast={self.contrast} must be in [-0.95, 2]")


@dataclass(frozen=True)
class RandomTargetsConfig(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "random_targets")

    count: int  # targets drawn at every reset from the episode seed [-]
    range_m: tuple[float, float]  # uniform [m]
    az_deg: tuple[float, float]  # uniform [deg]
    alt_m: tuple[float, float]  # uniform [m]
    speed_m_s: tuple[float, float]  # uniform, for moving states [m/s]
    models: tuple[str, ...]  # drawn uniformly
    states: tuple[str, ...]  # drawn uniformly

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
class InsectConfig(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "insects")

    rate_hz: float  # fly-bys per second [1/s]
    size_px: tuple[float, float]  # defocused blob diameter [px]
    speed_px_s: tuple[float, float]  # image speed [px/s]
    contrast: float  # defocused, so weak [-]
    wingbeat_hz: tuple[float, float]  # [Hz]


@dataclass(frozen=True)
class ScenarioConfig(Defaults):
    DEFAULTS = ("er_core", "configs/scenarios/default.yaml", "")

    name: str
    description: str
    lighting: Literal["day", "dusk", "night"]  # presets in sensor.LIGHTING
    visibility_m: float  # meteorological visibility (contrast attenuation) [m]
    # x the propeller model's events per blade pass (er_core.sim.movers): its one factor no
    # public recording calibrates (bench/yield_sensitivity.py measures what it moves)
    propeller_gain: float
    window_us: int  # ground-truth / step window [us]
    substep_us: int  # finest linearisation step while the camera moves [us]
    # times of the sky's events while the camera pitches: "independent" of the row;
    # "sweep" (the env's v0 ids) ties them to the row, so every sky patch fires at a fixed
    # phase of each linear sub-step: a comb at the sub-step rate (bench/clutter_spectrum.py)
    sky_timing: Literal["independent", "sweep"]
    # times of swept edge and outline events: "crossing", when the edge's ramp brings the
    # pixel across its threshold level (a line at the image rate / IFOV, er_core.sim.edges);
    # "uniform" (the env's v0 ids) over the sub-step, Poisson-like
    edge_timing: Literal["crossing", "uniform"]
    camera: CameraSection
    sensor: SensorConfig
    gimbal: GimbalConfig
    scene: SceneConfig
    scan: ScanConfig
    targets: tuple[TargetConfig, ...]
    random_targets: RandomTargetsConfig
    distractors: tuple[DistractorConfig, ...]
    insects: InsectConfig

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
    """Load a scenario YAML (a path, or a name in ``er_core/configs/scenarios``), ``inherit``
    chain resolved."""
    return load_named(ScenarioConfig, path_or_name, SCENARIO_DIR, "scenario")
