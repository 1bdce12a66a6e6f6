"""Coverage: which coarse bearing cells were in view, when, and in which short time bins
while the camera moved (the denominator of the memory's persistence ratio).

A coarse cell counts as in view when any part of it is inside the image: its centre projects
within half a cell of the sensor. Visibility is recomputed only when the attitude changed by
more than 2% of a coarse cell since the last bin, so a dwell costs one projection per window,
not one per bin.
"""

from __future__ import annotations

import math

import numpy as np

from er_core.camera import CameraModel, pinhole_pixels
from er_core.pose import PoseTrack
from er_core.sage.cells import aligned_bits, pack_state, unpack_state
from er_core.sage.grid import PolarGrid


def in_view(rays_W: np.ndarray, R_WC: np.ndarray, camera: CameraModel, pad_px: float):
    """(m,) bool: the (m, 3) world rays project inside the image grown by ``pad_px``."""
    rc = rays_W @ R_WC
    z = rc[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        u, v = pinhole_pixels(rc[:, 0], rc[:, 1], 1.0 / z, *camera.intrinsics)
    vis = (z > 0) & (u >= -pad_px) & (u <= camera.width - 1 + pad_px)
    vis &= (v >= -pad_px) & (v <= camera.height - 1 + pad_px)
    return vis


class Coverage:
    """Per coarse cell: the bins in which it was observed while the camera moved, and the
    time it was last in view.

    Args:
        camera: the calibrated camera; grid: the coarse grid; bin_us: the memory's bin [us].
    """

    def __init__(self, camera: CameraModel, grid: PolarGrid, bin_us: int) -> None:
        self.camera, self.grid, self.bin_us = camera, grid, bin_us
        self._half_diag_rad = 0.5 * math.hypot(camera.hfov_rad, camera.vfov_rad)
        self.reset()

    def reset(self) -> None:
        # (coarse,) bins observed while moving, packed like the cell state (bit k = k bins
        # before the cell's newest observed bin); only cells in view are touched per bin
        self.observed = np.zeros(self.grid.size, np.uint64)
        self.last_observed_us = np.full(self.grid.size, np.iinfo(np.int64).min, np.int64)
        self.bin_done: int | None = None  # newest bin whose coverage is booked
        # (coarse,) bins observed while moving / while still so far (the slots of the memory's
        # "observed" rings), and bit k = observed in bin k of the last booked chunk
        self.n_moving = np.zeros(self.grid.size, np.int64)
        self.n_still = np.zeros(self.grid.size, np.int64)
        self.win_moving = np.zeros(self.grid.size, np.uint64)
        self.win_still = np.zeros(self.grid.size, np.uint64)
        self._win_cells = np.zeros(0, np.int64)

    def book(
        self,
        poses: PoseTrack,
        t_origin_us: int,
        b_first: int,
        b_last: int,
        moving_bins: np.ndarray,
        still_bins: np.ndarray | None = None,
    ) -> None:
        """Mark the cells in view during bins ``b_first .. b_last`` (those not booked yet) as
        observed, and as observed-while-moving in the bins where ``moving_bins`` (nb,), or
        observed-while-still where ``still_bins``; the counts and the chunk bits
        (:attr:`win_moving`, :attr:`win_still`, bit ``b - b_first``) need nb <= 63."""
        self.win_moving[self._win_cells] = 0
        self.win_still[self._win_cells] = 0
        start = b_first if self.bin_done is None else max(b_first, self.bin_done + 1)
        if start > b_last:
            self._win_cells = self._win_cells[:0]
            return
        mids = t_origin_us + self.bin_us * np.arange(start, b_last + 1) + self.bin_us // 2
        mids = np.clip(mids, poses.t0_us, poses.t1_us)
        R = poses.at(mids)  # (nb, 3, 3)
        near = self._cells_near(R)
        rays = self.grid.rays_W[near]
        # any part of a cell in view: its centre within half a cell of the image
        pad = 0.5 * self.grid.d_az * self.camera.focal_px
        tol = 0.02 * self.grid.d_el
        R_seen, seen = None, near[:0]
        for i, b in enumerate(range(start, b_last + 1)):
            if R_seen is None or np.abs(R[i] - R_seen).max() > tol:
                R_seen = R[i]
                seen = near[in_view(rays, R[i], self.camera, pad)]
            self.last_observed_us[seen] = int(mids[i])
            bit = np.uint64(1) << np.uint64(b - b_first) if b - b_first < 64 else np.uint64(0)
            if moving_bins[b - b_first]:
                last_obs, bits = unpack_state(self.observed[seen])
                bits = aligned_bits(bits, b - last_obs) | np.uint32(1)
                self.observed[seen] = pack_state(np.full(1, b), bits)
                self.n_moving[seen] += 1
                self.win_moving[seen] |= bit
            elif still_bins is not None and still_bins[b - b_first]:
                self.n_still[seen] += 1
                self.win_still[seen] |= bit
        self._win_cells = near
        self.bin_done = b_last

    def _cells_near(self, R_WC: np.ndarray) -> np.ndarray:
        """Cells that can be in view at any of the (nb, 3, 3) attitudes."""
        axis = R_WC[:, :, 2].mean(axis=0)
        axis /= np.linalg.norm(axis)
        spread = float(np.arccos(np.clip(R_WC[:, :, 2] @ axis, -1, 1)).max())
        margin = 1.5 * (self.grid.d_az + self.grid.d_el)
        return self.grid.cells_near(axis, self._half_diag_rad + spread + margin)
