"""Environment configuration: frozen dataclasses loaded from ``configs/env/*.yaml``.

The defaults here equal ``configs/env/scan.yaml`` (a test keeps them in step).

An env file either lists every key (``configs/env/scan.yaml``) or names a base with
``inherit: <name>`` and overrides a few keys (mappings merge recursively, lists are
replaced), like the scenario files. An unknown or missing key fails with its dotted path
(``scan.reward.breach: missing key``). Degrees and seconds appear only here; the env
converts once, at construction.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path

from er_core.config import load_named, packaged

ENV_CONFIG_DIR = packaged("er_env", "configs")
"""The shipped env configs (``er_env/configs/<name>.yaml``)."""


@dataclass(frozen=True)
class FieldConfig:
    az_deg: tuple[float, float] = (-47.0, 47.0)  # field of regard, azimuth [deg]
    el_deg: tuple[float, float] = (-2.0, 18.0)  # field of regard, elevation [deg]
    cell_deg: float = 1.0  # polar memory (observation) cell [deg]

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
class IntruderConfig:
    count: int = 2  # drones spawned per episode, beyond detection range [-]
    models: tuple[str, ...] = ("m30t", "mavic3")  # airframes, drawn uniformly
    az_deg: tuple[float, float] = (-40.0, 40.0)  # spawn bearing, uniform [deg]
    range_m: tuple[float, float] = (1800.0, 2300.0)  # spawn slant range, uniform [m]
    alt_m: tuple[float, float] = (40.0, 150.0)  # height above the camera, uniform [m]
    speed_m_s: tuple[float, float] = (15.0, 25.0)  # approach speed, uniform [m/s]

    def __post_init__(self) -> None:
        if self.count < 0 or not self.models:
            raise ValueError("count must be >= 0 and models non-empty")
        for name in ("az_deg", "range_m", "alt_m", "speed_m_s"):
            lo, hi = getattr(self, name)
            if lo > hi:
                raise ValueError(f"{name}={(lo, hi)} must not decrease")


@dataclass(frozen=True)
class TaskConfig:
    sectors: tuple[SectorConfig, ...] = (
        SectorConfig("runway", (-10.0, 10.0), (0.0, 15.0), 1.0),
        SectorConfig("west", (-45.0, -10.0), (0.0, 15.0), 0.5),
        SectorConfig("east", (10.0, 45.0), (0.0, 15.0), 0.5),
    )
    watch_range_m: float = 1500.0  # a target in a sector and nearer than this is "watched" [m]
    perimeter_m: float = 500.0  # crossing this range undetected is a breach [m]
    match_deg: float = 0.5  # a confirmed track this close to a drone detects it [deg]
    unsectored_priority: float = 0.25  # priority of a target outside every sector [-]
    intruders: IntruderConfig = IntruderConfig()

    def __post_init__(self) -> None:
        if not self.sectors:
            raise ValueError("at least one sector is needed")
        if not 0 < self.perimeter_m < self.watch_range_m:
            raise ValueError(f"need 0 < perimeter_m < watch_range_m, got {self}")
        names = [s.name for s in self.sectors]
        if len(set(names)) != len(names):
            raise ValueError(f"sector names must be unique, got {names}")


@dataclass(frozen=True)
class BackendConfig:
    type: str = "synthetic"  # registry in er_env.backends.BACKENDS
    scenario: str = "scan_site"  # configs/scenarios/<name>.yaml (synthetic backend)
    binning: int = 0  # camera binning override: 0 = the scenario's; 4 = the -Fast variants


@dataclass(frozen=True)
class DetectorConfig:
    pipeline: str = "default"  # configs/pipeline/<name>.yaml (its sage section)
    cell_deg: float = 0.03  # SAGE fine cell at binning 1; scaled with the binning [deg]
    threshold: float | None = 1.2  # per-window acceptance; None: the verifier's own [-]
    freq_tol: float = 0.03  # confirmation: M hits' fundamentals agree to this fraction [-]
    # CHG-LISTA weights (er_core/chg/weights/<name> or a path); v0 pins v1, see docs/env.md
    weights: str = "chg_lista_v1.npz"


@dataclass(frozen=True)
class ActionConfig:
    type: str = "discrete_grid"  # continuous | discrete_grid | sector
    mode: str = "absolute"  # continuous: absolute | relative
    max_step_deg: float = 12.0  # continuous relative: the largest step per axis [deg]
    dwell_steps: int = 3  # sector: windows per tile of the built-in sweep [-]


@dataclass(frozen=True)
class ObservationConfig:
    type: str = "dict"  # dict | flat
    top_k: int = 8  # rows of the candidate table [-]
    since_cap_s: float = 30.0  # time-since-observed saturates here [s]
    rate_scale: float = 2000.0  # events/s/cell mapped to 0.5 by x / (x + scale) [1/s]
    confidence_tau_s: float = 2.0  # decay of the candidate-confidence channel [s]
    max_freq_hz: float = 800.0  # frequency normalisation [Hz]
    max_age_s: float = 10.0  # track age and dwell-channel normalisation [s]


@dataclass(frozen=True)
class RewardConfig:
    type: str = "weighted"  # registry in er_env.rewards.REWARDS
    first_detection: float = 1.0  # x priority x exp(-latency / latency_tau_s)
    latency_tau_s: float = 30.0  # [s]
    false_track: float = 0.2  # per false confirmed track
    breach: float = 1.0  # x priority, per breach
    slew: float = 0.0001  # per degree of commanded slew [1/deg]


@dataclass(frozen=True)
class EnvConfig:
    name: str = "scan"
    description: str = "two intruders approaching a site with three protected sectors, by day"
    window_us: int = 100_000  # one step = one decision window [us]
    max_episode_steps: int = 1200  # TimeLimit of the registered ids [steps]
    field: FieldConfig = FieldConfig()
    task: TaskConfig = TaskConfig()
    backend: BackendConfig = BackendConfig()
    detector: DetectorConfig = DetectorConfig()
    action: ActionConfig = ActionConfig()
    observation: ObservationConfig = ObservationConfig()
    reward: RewardConfig = RewardConfig()

    def __post_init__(self) -> None:
        if self.window_us <= 0 or self.max_episode_steps <= 0:
            raise ValueError("window_us and max_episode_steps must be > 0")


def load_env_config(path_or_name: str | Path = "scan") -> EnvConfig:
    """Load an env YAML (a path, or a name in ``configs/env``), ``inherit`` resolved."""
    return load_named(EnvConfig, path_or_name, ENV_CONFIG_DIR, "env config")
