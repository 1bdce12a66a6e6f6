"""SAGE configuration: one frozen dataclass per part, loaded from a pipeline YAML.

The defaults are the ``sage:`` section of ``er_core/configs/pipeline/default.yaml``
(``SageConfig.default()``); the dataclasses carry none, so each default is written once.
"""

from __future__ import annotations

from dataclasses import dataclass
from pathlib import Path
from typing import Literal

from er_core.config import Defaults, load_section


@dataclass(frozen=True)
class GridConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "sage.grid")

    cell_deg: float  # fine memory cell side [deg] (3.2 px of the default camera)
    field_az_deg: tuple[float, float]  # field of regard, azimuth [deg]
    field_el_deg: tuple[float, float]  # field of regard, elevation [deg]
    coarse_deg: float  # coverage / polar-readout cell [deg]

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
class PersistenceConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "sage.persistence")

    bin_us: int  # short time bin [us]
    # what the ring of a cell's fired bits advances with: "observed" = the bins in which
    # its coarse cell was in view while the camera moved (or was still); "time" = every bin
    # (the env v0 ids)
    ring: Literal["observed", "time"]
    n_bins: int  # bins in a cell's ring (<= 32): observed bins, or 320 ms of time
    background_ratio: float  # persistence at or above which a swept cell is background
    min_observed_bins: int  # observed-while-moving bins before a cell's ratio is trusted
    moving_rate_deg_s: float  # camera rate above which static edges emit events [deg/s]
    # ring "observed": a bin is still when the camera stayed within the cone of
    # still_rate_deg_s x still_settle_us over the last still_settle_us (settling fires edges)
    still_rate_deg_s: float  # [deg/s]
    still_settle_us: int  # [us]
    still_ratio: float  # ring "observed": a cell firing in this share of its still bins is
    # a source of its own (never background)
    count_tau_s: float  # decay time of the per-cell event count [s]
    readout_tau_s: float  # decay time of the polar readout's event channels [s]

    def __post_init__(self) -> None:
        if not 1 <= self.n_bins <= 32:
            raise ValueError(f"n_bins={self.n_bins} must be in [1, 32]")
        if self.bin_us <= 0:
            raise ValueError(f"bin_us={self.bin_us} must be > 0")
        if not 0 <= self.still_rate_deg_s <= self.moving_rate_deg_s:
            raise ValueError(
                f"still_rate_deg_s={self.still_rate_deg_s} must be in [0, moving_rate_deg_s="
                f"{self.moving_rate_deg_s}]"
            )


@dataclass(frozen=True)
class ProposalConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "sage.proposal")

    cell_px: int  # density raster cell [px]
    box_px: int  # side of the density box filter [px] (rounded up to whole cells)
    min_box_events: int  # a box must hold at least this many events to seed support
    noise_sigma: float  # seed threshold above the window's mean box count, in sqrt units
    min_support: int  # events a candidate needs to form a time signal
    max_extent_px: int  # larger supports are extended structure (edges, horizon)
    bbox_trim: float  # outlier fraction left out of the box on each side [0..0.5)
    max_candidates: int  # kept per window, ranked by support
    max_canvas_px: int  # cap on the motion-compensated image side [px]
    protect_hold_us: int  # a candidate's cells stay out of the background this long


@dataclass(frozen=True)
class HotPixelConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "sage.hot_pixels")

    min_events: int  # a pixel must fire this often in a window to count as a spike
    ratio: float  # ... and this many times its neighbours' mean
    alpha: float  # EMA weight per moving window
    threshold: float  # EMA above which a pixel is hot
    min_motion_px: float  # the image must move this far in a window to update the map


@dataclass(frozen=True)
class SageConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "sage")

    grid: GridConfig
    persistence: PersistenceConfig
    proposal: ProposalConfig
    hot_pixels: HotPixelConfig
    max_rotation_err_px: float  # fast-path pose error bound, in pixels of IFOV

    @classmethod
    def from_yaml(cls, path: str | Path, section: str = "sage") -> SageConfig:
        return load_section(cls, path, section)
