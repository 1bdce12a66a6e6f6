"""SAGE configuration: one frozen dataclass per part, loaded from ``configs/pipeline``.

The defaults here equal ``configs/pipeline/default.yaml`` (a test keeps them in step).
"""

from __future__ import annotations

from dataclasses import dataclass, field
from pathlib import Path

from er_core.config import load_section


@dataclass(frozen=True)
class GridConfig:
    cell_deg: float = 0.03  # fine memory cell side [deg] (3.2 px of the default camera)
    field_az_deg: tuple[float, float] = (-180.0, 180.0)  # field of regard, azimuth [deg]
    field_el_deg: tuple[float, float] = (-10.0, 30.0)  # field of regard, elevation [deg]
    coarse_deg: float = 0.25  # coverage / polar-readout cell [deg]

    def __post_init__(self) -> None:
        if self.cell_deg <= 0 or self.coarse_deg < self.cell_deg:
            raise ValueError(
                f"need 0 < cell_deg <= coarse_deg, got {self.cell_deg}, {self.coarse_deg}"
            )
        az0, az1 = self.field_az_deg
        el0, el1 = self.field_el_deg
        if not (az0 < az1 <= az0 + 360):
            raise ValueError(f"field_az_deg={self.field_az_deg} must increase, span <= 360")
        if not (-90 <= el0 < el1 <= 90):
            raise ValueError(f"field_el_deg={self.field_el_deg} must increase within [-90, 90]")


@dataclass(frozen=True)
class PersistenceConfig:
    bin_us: int = 10_000  # short time bin [us]
    n_bins: int = 32  # bins in the recent scan window (<= 32): 320 ms by default
    background_ratio: float = 0.5  # persistence at or above which a swept cell is background
    min_observed_bins: int = 3  # observed-while-moving bins before a cell's ratio is trusted
    moving_rate_deg_s: float = 1.0  # camera rate above which static edges emit events [deg/s]
    count_tau_s: float = 5.0  # decay time of the per-cell event count [s]
    readout_tau_s: float = 1.0  # decay time of the polar readout's event channels [s]

    def __post_init__(self) -> None:
        if not 1 <= self.n_bins <= 32:
            raise ValueError(f"n_bins={self.n_bins} must be in [1, 32]")
        if self.bin_us <= 0:
            raise ValueError(f"bin_us={self.bin_us} must be > 0")


@dataclass(frozen=True)
class ProposalConfig:
    cell_px: int = 2  # density raster cell [px]
    box_px: int = 5  # side of the density box filter [px] (rounded up to whole cells)
    min_box_events: int = 6  # a box must hold at least this many events to seed support
    noise_sigma: float = 6.0  # seed threshold above the window's mean box count, in sqrt units
    min_support: int = 24  # events a candidate needs to form a time signal
    max_extent_px: int = 40  # larger supports are extended structure (edges, horizon)
    bbox_trim: float = 0.05  # outlier fraction left out of the box on each side [0..0.5)
    max_candidates: int = 32  # kept per window, ranked by support
    max_canvas_px: int = 4096  # cap on the motion-compensated image side [px]
    protect_hold_us: int = 400_000  # a candidate's cells stay out of the background this long


@dataclass(frozen=True)
class HotPixelConfig:
    min_events: int = 8  # a pixel must fire this often in a window to count as a spike
    ratio: float = 6.0  # ... and this many times its neighbours' mean
    alpha: float = 0.1  # EMA weight per moving window
    threshold: float = 0.5  # EMA above which a pixel is hot
    min_motion_px: float = 8.0  # the image must move this far in a window to update the map


@dataclass(frozen=True)
class SageConfig:
    grid: GridConfig = field(default_factory=GridConfig)
    persistence: PersistenceConfig = field(default_factory=PersistenceConfig)
    proposal: ProposalConfig = field(default_factory=ProposalConfig)
    hot_pixels: HotPixelConfig = field(default_factory=HotPixelConfig)
    max_rotation_err_px: float = 0.75  # fast-path pose error bound, in pixels of IFOV

    @classmethod
    def from_yaml(cls, path: str | Path, section: str = "sage") -> SageConfig:
        return load_section(cls, path, section)
