"""Bearing grids on the unit sphere over a field of regard.

* :class:`SphereGrid`: the scene memory's fine cells. Latitude rows of constant height; the
  number of cells in a row scales with ``cos(el)``, so each cell's azimuth width grows as
  ``1 / cos(el)`` and every cell covers about the same solid angle (the paper's regional
  density management). Cells are numbered row by row in one flat index.
* :class:`PolarGrid`: a regular az/el raster (equal angles), used for coverage bookkeeping
  and as the dense polar readout.

Azimuths wrap: the field is ``[az0, az0 + span)`` measured modulo 2 pi from ``az0``.
"""

from __future__ import annotations

import math

import numpy as np


class SphereGrid:
    """Equal-area latitude-longitude cells.

    Args:
        field_az_rad, field_el_rad: (lo, hi) bounds of the field of regard [rad].
        cell_rad: cell side at the equator [rad].
    """

    def __init__(
        self, field_az_rad: tuple[float, float], field_el_rad: tuple[float, float], cell_rad: float
    ) -> None:
        self.az0, self.az1 = map(float, field_az_rad)
        self.el0, self.el1 = map(float, field_el_rad)
        self.cell_rad = float(cell_rad)
        self.span_az = self.az1 - self.az0
        self.n_rows = max(1, math.ceil((self.el1 - self.el0) / self.cell_rad - 1e-9))
        el_mid = self.el0 + (np.arange(self.n_rows) + 0.5) * self.cell_rad
        self.row_el_rad = el_mid  # (n_rows,) row centre elevations
        self.row_cells = np.maximum(1, np.round(self.span_az * np.cos(el_mid) / self.cell_rad))
        self.row_cells = self.row_cells.astype(np.int64)  # (n_rows,)
        self.row_offset = np.concatenate([[0], np.cumsum(self.row_cells)])  # (n_rows + 1,)
        self.size = int(self.row_offset[-1])
        # hot-path copies (here and in the compiled ``er_core.sage.cells.bearing_cells``)
        self.row_scale32 = (self.row_cells / self.span_az).astype(np.float32)  # (n_rows,) [1/rad]
        self.row_start = self.row_offset[:-1].astype(np.int64)  # (n_rows,) first cell of a row
        # float32 azimuth span [rad], shrunk by a few ulps so that rounding never gives col == n_row
        self.span_in32 = np.float32(self.span_az * (1 - 1e-6))
        self.row_inv_scale32 = (1.0 / self.row_scale32).astype(np.float32)  # (n_rows,) [rad]
        self.row_el32 = self.row_el_rad.astype(np.float32)  # (n_rows,) row centres [rad]

    def index(self, az_rad: np.ndarray, el_rad: np.ndarray) -> np.ndarray:
        """Flat cell index (n,) int64 of each bearing; -1 outside the field."""
        az = np.asarray(az_rad, dtype=np.float32)
        el = np.asarray(el_rad, dtype=np.float32)
        daz = _rel_az(az, self.az0, self.span_az)
        rowf = (el - np.float32(self.el0)) * np.float32(1.0 / self.cell_rad)
        inside = (rowf >= 0) & (rowf < self.n_rows) & (daz >= 0) & (daz < self.span_in32)
        row = rowf.astype(np.int32)
        np.clip(row, 0, self.n_rows - 1, out=row)
        idx = self.row_start[row] + (daz * self.row_scale32[row]).astype(np.int64)
        idx[~inside] = -1
        return idx

    def center(self, index: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Bearing (az, el) [rad] of cell centres."""
        index = np.asarray(index, dtype=np.int64)
        row = np.searchsorted(self.row_offset, index, side="right") - 1
        col = index - self.row_offset[row]
        az = self.az0 + (col + 0.5) * self.span_az / self.row_cells[row]
        az = np.mod(az + math.pi, 2 * math.pi) - math.pi
        return az, self.row_el_rad[row]

    def solid_angle_sr(self, index: np.ndarray) -> np.ndarray:
        """Solid angle of cells [sr] (nearly equal across the grid, by construction)."""
        row = np.searchsorted(self.row_offset, np.asarray(index), side="right") - 1
        el_lo = self.el0 + row * self.cell_rad
        el_hi = np.minimum(el_lo + self.cell_rad, self.el1)
        return (np.sin(el_hi) - np.sin(el_lo)) * self.span_az / self.row_cells[row]


class PolarGrid:
    """Regular az/el raster: ``n_el`` rows (elevation descending: row 0 is the top) by
    ``n_az`` columns (azimuth ascending)."""

    def __init__(
        self, field_az_rad: tuple[float, float], field_el_rad: tuple[float, float], cell_rad: float
    ) -> None:
        self.az0, self.az1 = map(float, field_az_rad)
        self.el0, self.el1 = map(float, field_el_rad)
        self.span_az = self.az1 - self.az0
        self.n_az = max(1, math.ceil(self.span_az / cell_rad - 1e-9))
        self.n_el = max(1, math.ceil((self.el1 - self.el0) / cell_rad - 1e-9))
        self.d_az = self.span_az / self.n_az
        self.d_el = (self.el1 - self.el0) / self.n_el
        self.size = self.n_az * self.n_el
        self.shape = (self.n_el, self.n_az)
        col = np.arange(self.n_az)
        row = np.arange(self.n_el)
        az = self.az0 + (col + 0.5) * self.d_az
        el = self.el1 - (row + 0.5) * self.d_el
        self.az_rad = np.mod(az + math.pi, 2 * math.pi) - math.pi  # (n_az,) column centres
        self.el_rad = el  # (n_el,) row centres
        ce = np.cos(el)[:, None]
        self.rays_W = np.stack(  # (n_el, n_az, 3) unit rays of cell centres
            [ce * np.sin(az)[None, :], -np.sin(el)[:, None] + 0 * az, ce * np.cos(az)[None, :]],
            axis=-1,
        ).reshape(-1, 3)

    def index(self, az_rad: np.ndarray, el_rad: np.ndarray) -> np.ndarray:
        """Flat raster index (n,) int64 (row-major); -1 outside the field."""
        az = np.asarray(az_rad, dtype=np.float32)
        el = np.asarray(el_rad, dtype=np.float32)
        colf = _rel_az(az, self.az0, self.span_az) * np.float32(1.0 / self.d_az)
        rowf = (np.float32(self.el1) - el) * np.float32(1.0 / self.d_el)
        inside = (colf >= 0) & (colf < self.n_az) & (rowf >= 0) & (rowf < self.n_el)
        idx = rowf.astype(np.int64) * self.n_az + colf.astype(np.int64)
        idx[~inside] = -1
        return idx

    def cells_near(self, ray_W: np.ndarray, radius_rad: float) -> np.ndarray:
        """Flat indices of the cells whose centre lies within ``radius_rad`` of a unit ray;
        only the az/el block around it is examined, so the cost follows the radius, not the
        field of regard."""
        az_c = math.atan2(ray_W[0], ray_W[2])
        el_c = math.asin(max(-1.0, min(1.0, -ray_W[1])))
        el_lo, el_hi = el_c - radius_rad, el_c + radius_rad
        r0 = max(0, math.floor((self.el1 - el_hi) / self.d_el))
        r1 = min(self.n_el, math.ceil((self.el1 - el_lo) / self.d_el))
        if r1 <= r0:
            return np.zeros(0, np.int64)
        widest = max(abs(el_lo), abs(el_hi))
        if widest >= math.pi / 2 - 1e-9:
            cols = np.arange(self.n_az)
        else:
            half = radius_rad / math.cos(widest)
            if 2 * half >= 2 * math.pi:
                cols = np.arange(self.n_az)
            else:
                c_mid = math.fmod(az_c - self.az0, 2 * math.pi) % (2 * math.pi) / self.d_az
                c0 = math.floor(c_mid - half / self.d_az) - 1
                c1 = math.ceil(c_mid + half / self.d_az) + 1
                cols = np.arange(c0, c1 + 1)
                if self.span_az >= 2 * math.pi - 1e-9:
                    cols = np.unique(np.mod(cols, self.n_az))
                else:
                    cols = cols[(cols >= 0) & (cols < self.n_az)]
        block = (np.arange(r0, r1)[:, None] * self.n_az + cols[None, :]).ravel()
        return block[self.rays_W[block] @ ray_W >= math.cos(radius_rad)]


def _rel_az(az: np.ndarray, az0: float, span: float) -> np.ndarray:
    """Azimuth relative to the field's start [rad], float32; wraps only when the field
    crosses +-pi (the modulo is the costly part)."""
    daz = az - np.float32(az0)
    if az0 < -math.pi or az0 + span > math.pi:
        daz = np.mod(daz, np.float32(2 * math.pi))
    return daz
