"""Anchoring: event pixels to world directions (one camera-to-world rotation per sub-window)
and their bearings.

The compiled pass reads each event's direction from the camera's per-axis tables (an
undistorted, skew-free camera) or its per-pixel ray table, and rotates it by the rotation of
the sub-window the event falls in; :func:`world_directions_numpy` is the reference.
"""

from __future__ import annotations

import numba
import numpy as np

from er_core.camera import CameraModel


def world_directions_numpy(
    dirs_C: np.ndarray, t_us: np.ndarray, edges_us: np.ndarray, R_WC: np.ndarray
) -> np.ndarray:
    """Reference: rotate (n, 3) camera directions by the rotation of their sub-window.

    Args:
        dirs_C: (n, 3) float32 camera-frame directions.
        t_us: (n,) sorted event times; edges_us: (k + 1,) sub-window edges; R_WC: (k, 3, 3).

    Returns:
        (3, n) float32 world directions (component-major, for fast vector math after).
    """
    out = np.empty((3, dirs_C.shape[0]), np.float32)
    bounds = np.searchsorted(t_us, edges_us, side="left")
    R = R_WC.astype(np.float32)
    for k in np.flatnonzero(bounds[1:] > bounds[:-1]):
        s, e = bounds[k], bounds[k + 1]
        out[:, s:e] = R[k] @ dirs_C[s:e].T
    return out


@numba.njit(cache=True, inline="always")
def _store(out, pix, ny, hxz, i, p, x, y, z):  # pragma: no cover
    """Write event i's direction, pixel, and the elevation's arctan2 arguments."""
    out[0, i], out[1, i], out[2, i] = x, y, z
    pix[i] = p
    ny[i] = -y
    hxz[i] = np.sqrt(x * x + z * z)  # float32, rounded as numpy's x * x + z * z, sqrt


@numba.njit(cache=True, nogil=True)
def _world_directions_jit(x, y, t, xn, yn, edges, R, width, out, pix, ny, hxz):  # pragma: no cover
    k = 0
    last = R.shape[0] - 1
    for i in range(x.shape[0]):
        while k < last and t[i] >= edges[k + 1]:
            k += 1
        dx = xn[x[i]]
        dy = yn[y[i]]
        _store(out, pix, ny, hxz, i, np.int32(y[i]) * width + np.int32(x[i]),
               R[k, 0, 0] * dx + R[k, 0, 1] * dy + R[k, 0, 2],
               R[k, 1, 0] * dx + R[k, 1, 1] * dy + R[k, 1, 2],
               R[k, 2, 0] * dx + R[k, 2, 1] * dy + R[k, 2, 2])  # fmt: skip


@numba.njit(cache=True, nogil=True)
def _world_directions_table_jit(x, y, t, table, edges, R, width, out, pix, ny,
                                hxz):  # pragma: no cover  # fmt: skip
    k = 0
    last = R.shape[0] - 1
    for i in range(x.shape[0]):
        while k < last and t[i] >= edges[k + 1]:
            k += 1
        p = np.int32(y[i]) * width + np.int32(x[i])
        dx, dy, dz = table[p, 0], table[p, 1], table[p, 2]
        _store(out, pix, ny, hxz, i, p,
               R[k, 0, 0] * dx + R[k, 0, 1] * dy + R[k, 0, 2] * dz,
               R[k, 1, 0] * dx + R[k, 1, 1] * dy + R[k, 1, 2] * dz,
               R[k, 2, 0] * dx + R[k, 2, 1] * dy + R[k, 2, 2] * dz)  # fmt: skip


def anchor_events(
    camera: CameraModel, events: np.ndarray, edges_us: np.ndarray, R_WC: np.ndarray
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """World directions (3, n) float32, flat pixels ``y * W + x`` (n,) int32 and bearings
    ``az, el`` (n,) float32 of an event packet. One compiled pass rotates each event's
    direction and writes, beside it, its pixel and the elevation's arctan2 arguments
    (fusing the pixel index and the squares, sum, root and negation that numpy would run
    as five more passes); the two arctan2 stay numpy's, whose SIMD rounding sets the
    bearings' bits. Equal to :func:`world_directions_numpy` of ``camera.directions_at``
    and :func:`bearings_of_directions` of those (tested)."""
    n = events.shape[0]
    R = np.ascontiguousarray(R_WC, dtype=np.float32)
    edges = np.asarray(edges_us, np.int64)
    out = np.empty((3, n), np.float32)
    pix = np.empty(n, np.int32)
    ny, hxz = np.empty(n, np.float32), np.empty(n, np.float32)
    x, y, t, width = events["x"], events["y"], events["t"], np.int32(camera.width)
    sep = camera.separable
    if sep is not None:
        _world_directions_jit(x, y, t, sep[0], sep[1], edges, R, width, out, pix, ny, hxz)
    else:
        table = camera.ray_table.reshape(-1, 3)
        _world_directions_table_jit(x, y, t, table, edges, R, width, out, pix, ny, hxz)
    return out, pix, np.arctan2(out[0], out[2]), np.arctan2(ny, hxz)


def world_directions(
    camera: CameraModel, events: np.ndarray, edges_us: np.ndarray, R_WC: np.ndarray
) -> np.ndarray:
    """(3, n) float32 world directions of an event packet (:func:`anchor_events`)."""
    return anchor_events(camera, events, edges_us, R_WC)[0]


def bearings_of_directions(dirs_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth ``atan2(x, z)`` and elevation ``atan2(-y, sqrt(x^2 + z^2))`` [rad], (n,)
    float32 each, of (3, n) float32 world directions of any norm (the reference of
    :func:`anchor_events`' bearings)."""
    x, y, z = dirs_W
    return np.arctan2(x, z), np.arctan2(-y, np.sqrt(x * x + z * z))
