"""Events of one camera re-projected into another that looks the other way: a virtual
gimbal inside a wide recording.

Each event pixel of the source camera ``S`` becomes its unit ray (the source's calibration,
distortion included, through its ray table), is rotated into the destination camera ``D``
by ``R_DS(t) = R_WD(t)^T R_WS(t)`` (both attitude tracks slerped), and projected through the
destination's model; events that land outside the destination image (or behind it) are
dropped, the rest keep their time and polarity and take the nearest destination pixel. This
is exact in bearing space, not a pixel shift: a crop of a distorted or differently focused
camera, or one rotated about its optical axis, maps correctly.

Design notes. Slerping two tracks per event would cost more than the detector; the window is
cut instead into bins short enough that ``R_DS`` turns by at most ``tol_px`` destination
pixels within half a bin (the bin length follows the fastest relative rotation in the
window, between 1 us and 1 ms), and every event of a bin takes the bin-midpoint rotation.
The error bound is therefore ``tol_px`` (a quarter pixel by default) plus the rounding to
the nearest pixel. A destination finer than the source (smaller IFOV) cannot be filled from
it: the events stay as sparse as the source's pixels; :func:`crop_camera` keeps the source's
focal length so a crop maps pixel for pixel when the two attitudes agree.
"""

from __future__ import annotations

import math

import numpy as np

from er_core.camera import CameraModel, pinhole_pixels
from er_core.pose import PoseTrack

COARSE_US = 1000
"""Sampling of the relative rotation for the bin length [us]."""


def crop_camera(source: CameraModel, width: int, height: int) -> CameraModel:
    """A ``width x height`` undistorted camera with the source's focal length and skew,
    principal point at its centre: the source's pixel scale in a narrower field of view."""
    if not (0 < width <= source.width and 0 < height <= source.height):
        raise ValueError(
            f"crop {width}x{height} must fit inside the source's {source.width}x{source.height}"
        )
    fx, skew, _, fy, _ = source.intrinsics
    K = [[fx, skew, (width - 1) / 2], [0, fy, (height - 1) / 2], [0, 0, 1]]
    return CameraModel(width, height, K)


def _relative(src: PoseTrack, dst: PoseTrack, t_us: np.ndarray) -> np.ndarray:
    """(n, 3, 3) ``R_DS = R_WD^T R_WS`` at ``t_us``."""
    return np.einsum("nji,njk->nik", dst.at(t_us), src.at(t_us))


def bin_length_us(src: PoseTrack, dst: PoseTrack, t0_us: int, t1_us: int, tol_rad: float) -> int:
    """The longest bin [us] (1..:data:`COARSE_US`) over which ``R_DS`` turns by at most
    ``2 tol_rad`` anywhere in ``[t0_us, t1_us]`` (so half a bin turns by ``tol_rad``)."""
    t = np.unique(np.r_[np.arange(t0_us, t1_us, COARSE_US), t1_us]).astype(np.int64)
    if t.size < 2:
        return COARSE_US
    R = _relative(src, dst, t)
    cos = (np.einsum("nij,nij->n", R[1:], R[:-1]) - 1.0) / 2.0
    rate = np.arccos(np.clip(cos, -1.0, 1.0)) / np.diff(t)  # [rad/us]
    fastest = float(rate.max())
    if fastest <= 0:
        return COARSE_US
    return int(min(COARSE_US, max(1, math.floor(2 * tol_rad / fastest))))


def reproject_events(
    events: np.ndarray,
    t0_us: int,
    t1_us: int,
    source: CameraModel,
    source_poses: PoseTrack,
    dest: CameraModel,
    dest_poses: PoseTrack,
    *,
    tol_px: float = 0.25,
) -> np.ndarray:
    """The events of ``[t0_us, t1_us)`` seen by ``source`` (attitudes ``source_poses``)
    as the destination camera (attitudes ``dest_poses``) would see them.

    Args:
        events: (n,) EVENTS_DTYPE on the source sensor, time-sorted, inside the window.
        tol_px: rotation error allowed within half a bin [destination px].

    Returns:
        (m,) EVENTS_DTYPE on the destination sensor, m <= n, in the same time order.
    """
    if events.size == 0:
        return events.copy()
    step = bin_length_us(source_poses, dest_poses, t0_us, t1_us, tol_px * dest.ifov_rad)
    n_bins = max(1, -(-(t1_us - t0_us) // step))
    mids = t0_us + step * np.arange(n_bins, dtype=np.int64) + step // 2
    R = _relative(source_poses, dest_poses, np.minimum(mids, t1_us))  # (n_bins, 3, 3)
    b = np.clip((events["t"] - t0_us) // step, 0, n_bins - 1)
    rays = source.rays_at(events["x"], events["y"]).astype(np.float64)  # (n, 3)
    Rb = R[b]  # (n, 3, 3)
    r = np.einsum("nij,nj->ni", Rb, rays)
    keep = r[:, 2] > 1e-9
    if dest.has_distortion:
        u, v, _ = dest.ray_to_pixel(r)
    else:
        with np.errstate(divide="ignore", invalid="ignore"):
            u, v = pinhole_pixels(r[:, 0], r[:, 1], 1.0 / r[:, 2], *dest.intrinsics)
    with np.errstate(invalid="ignore"):
        xi = np.floor(u + 0.5)
        yi = np.floor(v + 0.5)
        keep &= (xi >= 0) & (xi < dest.width) & (yi >= 0) & (yi < dest.height)
    out = events[keep].copy()
    out["x"] = xi[keep].astype(np.uint16)
    out["y"] = yi[keep].astype(np.uint16)
    return out
