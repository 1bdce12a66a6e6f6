"""Environment configuration: frozen dataclasses loaded from ``er_env/configs/*.yaml``.

The defaults are ``er_env/configs/scan.yaml`` (``EnvConfig.default()``; the dataclasses
carry none). An env file either lists every key (like ``scan.yaml``) or names a base with
``inherit: <name>`` and overrides a few keys (mappings merge recursively, lists are
replaced), like the scenario files. An unknown or missing key fails with its dotted path
(``scan.reward.breach: missing key``). Degrees and seconds appear only here; the env
converts once, at construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

from er_core.config import Defaults, load_named, packaged

ENV_CONFIG_DIR = packaged("er_env", "configs")
"""The shipped env configs (``er_env/configs/<name>.yaml``)."""


@dataclass(frozen=True)
class FieldConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "field")

    az_deg: tuple[float, float]  # field of regard, azimuth [deg]
    el_deg: tuple[float, float]  # field of regard, elevation [deg]
    cell_deg: float  # polar memory (observation) cell [deg]

    def __post_init__(self) -> None:
        if not (self.az_deg[0] < self.az_deg[1] <= self.az_deg[0] + 360):
            raise ValueError(f"az_deg={self.az_deg} must increase, span <= 360")
        if not (-90 <= self.el_deg[0] < self.el_deg[1] <= 90):
            raise ValueError(f"el_deg={self.el_deg} must increase within [-90, 90]")
        if self.cell_deg <= 0:
            raise ValueError(f"cell_deg={self.cell_deg} must be > 0")


@dataclass(frozen=True)
class SectorConfig:
    name: str = "sector"
    az_deg: tuple[float, float] = (-10.0, 10.0)  # azimuth bounds [deg]
    el_deg: tuple[float, float] = (0.0, 10.0)  # elevation bounds [deg]
    priority: float = 1.0  # weight of its detections and breaches [-]

    def __post_init__(self) -> None:
        if not (self.az_deg[0] < self.az_deg[1] and self.el_deg[0] < self.el_deg[1]):
            raise ValueError(f"sector {self.name!r}: bounds must increase")
        if self.priority <= 0:
            raise ValueError(f"sector {self.name!r}: priority={self.priority} must be > 0")


@dataclass(frozen=True)
class IntruderConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "task.intruders")

    count: int  # drones spawned per episode, beyond detection range [-]
    models: tuple[str, ...]  # airframes, drawn uniformly
    az_deg: tuple[float, float]  # spawn bearing, uniform [deg]
    range_m: tuple[float, float]  # spawn slant range, uniform [m]
    alt_m: tuple[float, float]  # height above the camera, uniform [m]
    speed_m_s: tuple[float, float]  # approach speed, uniform [m/s]

    def __post_init__(self) -> None:
        if self.count < 0 or not self.models:
            raise ValueError("count must be >= 0 and models non-empty")
        for name in ("az_deg", "range_m", "alt_m", "speed_m_s"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}={(lo, hi)} must not decrease")


@dataclass(frozen=True)
class TaskConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "task")

    sectors: tuple[SectorConfig, ...]
    watch_range_m: float  # a target in a sector and nearer than this is "watched" [m]
    perimeter_m: float  # crossing this range undetected is a breach [m]
    match_deg: float  # a confirmed track this close to a drone detects it [deg]
    unsectored_priority: float  # priority of a target outside every sector [-]
    intruders: IntruderConfig

    def __post_init__(self) -> None:
        if not self.sectors:
            raise ValueError("at least one sector is needed")
        if not 0 < self.perimeter_m < self.watch_range_m:
            raise ValueError(f"need 0 < perimeter_m < watch_range_m, got {self}")
        names = [s.name for s in self.sectors]
        if len(set(names)) != len(names):
            raise ValueError(f"sector names must be unique, got {names}")


@dataclass(frozen=True)
class BackendConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "backend")

    type: Literal["synthetic", "replay", "gimbal"]  # er_env.backends.BACKENDS
    scenario: str  # er_core/configs/scenarios/<name>.yaml (synthetic backend)
    binning: int  # camera binning override: 0 = the scenario's; 4 = the -Fast variants
    # keyword arguments of the backend (replay: recording, mode, crop, ...), overridden by
    # those given to the env's constructor
    options: dict[str, Any]


@dataclass(frozen=True)
class DetectorConfig(Defaults):
    """The env's detector: a pipeline file with some of its keys overridden by dotted path
    (``pipeline.threshold: 1.2``, ``sage.proposal.min_support: 20``); the env then sets
    what it owns (window, field of regard, readout cell) and scales SAGE's fine cell with
    the camera binning."""

    DEFAULTS = ("er_env", "configs/scan.yaml", "detector")

    pipeline: str  # er_core/configs/pipeline/<name>.yaml, or a YAML path of that layout
    # CHG-LISTA weights (er_core/chg/weights/<name> or a path); v0 pins v1, see docs/env.md
    weights: str
    overrides: dict[str, Any]  # dotted key of the pipeline file -> value


@dataclass(frozen=True)
class ActionConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "action")

    type: Literal["discrete_grid", "continuous", "sector"]  # er_env.actions.ACTIONS
    mode: Literal["absolute", "relative"]  # continuous: absolute | relative
    max_step_deg: float  # continuous relative: the largest step per axis [deg]
    dwell_steps: int  # sector: windows per tile of the built-in sweep [-]


@dataclass(frozen=True)
class ObservationConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "observation")

    type: Literal["dict", "flat"]  # er_env.observations.OBSERVATIONS
    top_k: int  # rows of the candidate table [-]
    since_cap_s: float  # time-since-observed saturates here [s]
    rate_scale: float  # events/s/cell mapped to 0.5 by x / (x + scale) [1/s]
    confidence_tau_s: float  # decay of the candidate-confidence channel [s]
    max_freq_hz: float  # frequency normalisation [Hz]
    max_age_s: float  # track age and dwell-channel normalisation [s]


@dataclass(frozen=True)
class RewardConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "reward")

    type: Literal["weighted"]  # er_env.rewards.REWARDS
    first_detection: float  # x priority x exp(-latency / latency_tau_s)
    latency_tau_s: float  # [s]
    false_track: float  # per false confirmed track
    breach: float  # x priority, per breach
    slew: float  # per degree of commanded slew [1/deg]


@dataclass(frozen=True)
class EnvConfig(Defaults):
    DEFAULTS = ("er_env", "configs/scan.yaml", "")

    name: str
    description: str
    window_us: int  # one step = one decision window [us]
    max_episode_steps: int  # TimeLimit of the registered ids [steps]
    field: FieldConfig
    task: TaskConfig
    backend: BackendConfig
    detector: DetectorConfig
    action: ActionConfig
    observation: ObservationConfig
    reward: RewardConfig

    def __post_init__(self) -> None:
        if self.window_us <= 0 or self.max_episode_steps <= 0:
            raise ValueError("window_us and max_episode_steps must be > 0")


def load_env_config(path_or_name: str | Path = "scan") -> EnvConfig:
    """Load an env YAML (a path, or a name in ``er_env/configs``), ``inherit`` resolved."""
    return load_named(EnvConfig, path_or_name, ENV_CONFIG_DIR, "env config")
