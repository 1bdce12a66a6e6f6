"""Proposal canvas: world directions projected into a virtual undistorted image of the
camera held at the window's reference attitude, rounded to integer pixels and binned into the
density raster's cells.

The compiled passes gather the selected events, project and round in one pass and never
write the float coordinates; :func:`project_pinhole` and :func:`canvas_cells_numpy` are
their references.
"""

from __future__ import annotations

import numba
import numpy as np

from er_core.camera import pinhole_pixels, pinhole_pixels_jit


def camera_coordinates(R_WC, x, y, z):
    """``R_WC.T @ (x, y, z)`` component by component: the camera-frame coordinates of world
    directions (numpy arrays or scalars; float32 in, float32 out)."""
    return (
        R_WC[0, 0] * x + R_WC[1, 0] * y + R_WC[2, 0] * z,
        R_WC[0, 1] * x + R_WC[1, 1] * y + R_WC[2, 1] * z,
        R_WC[0, 2] * x + R_WC[1, 2] * y + R_WC[2, 2] * z,
    )


_camera_coordinates_jit = numba.njit(cache=True, nogil=True, inline="always")(camera_coordinates)


def _float32_intrinsics(intrinsics) -> tuple[np.float32, ...]:
    return tuple(np.float32(v) for v in intrinsics)


def project_pinhole(dirs_W: np.ndarray, R_WC: np.ndarray, intrinsics) -> np.ndarray:
    """(2, n) float32 undistorted pixel coordinates of (3, n) float32 world directions seen
    by a camera at attitude ``R_WC`` with ``intrinsics`` (``CameraModel.intrinsics``);
    directions behind the camera get NaN."""
    xc, yc, zc = camera_coordinates(R_WC.astype(np.float32), *dirs_W)
    with np.errstate(divide="ignore", invalid="ignore"):
        inv = np.where(zc > 0, np.float32(1) / zc, np.float32(np.nan))
    return np.stack(pinhole_pixels(xc, yc, inv, *_float32_intrinsics(intrinsics)))


@numba.njit(cache=True, nogil=True, inline="always")
def _project_one(dirs, i, R, fx, skew, cx, fy, cy):  # pragma: no cover
    """float32 pixel (u, v) of direction ``dirs[:, i]``; NaN behind the camera."""
    xc, yc, zc = _camera_coordinates_jit(R, dirs[0, i], dirs[1, i], dirs[2, i])
    if zc > 0:
        return pinhole_pixels_jit(xc, yc, np.float32(1.0) / zc, fx, skew, cx, fy, cy)
    nan = np.float32(np.nan)
    return nan, nan


@numba.njit(cache=True, nogil=True)
def _project_jit(dirs, idx, R, fx, skew, cx, fy, cy, out):  # pragma: no cover
    for j in range(idx.shape[0]):
        out[0, j], out[1, j] = _project_one(dirs, idx[j], R, fx, skew, cx, fy, cy)


def project_selected(dirs_W: np.ndarray, idx: np.ndarray, R_WC: np.ndarray, intrinsics):
    """``project_pinhole(dirs_W[:, idx], R_WC, intrinsics)`` in one compiled pass (no
    gather copy)."""
    out = np.empty((2, idx.size), np.float32)
    R = R_WC.astype(np.float32)
    _project_jit(dirs_W, idx.astype(np.int64), R, *_float32_intrinsics(intrinsics), out)
    return out


def canvas_cells_numpy(uv: np.ndarray, width: int, height: int, cell_px: int, max_canvas_px: int):
    """Reference: integer pixels of reference-image coordinates and their raster cells.

    Args:
        uv: (2, n) float32 coordinates (NaN where a direction is behind the camera).
        width, height: sensor size; cell_px: raster cell; max_canvas_px: canvas cap.

    Returns:
        ``None`` when no event lands on the canvas, else ``(ui, vi, inside, lin_in,
        (x_lo, y_lo, cw, ch))``: (n,) int64 rounded pixels (-10^9 where not finite),
        (n,) bool on the canvas, (m,) int64 raster cell of each event on it, and the
        canvas origin [px] and size [cells]. The canvas is the sensor extended to the
        events' extent, capped at ``max_canvas_px`` around the sensor centre.
    """
    ok = np.isfinite(uv).all(axis=0)
    ui = np.floor(np.where(ok, uv[0], -1e9) + 0.5).astype(np.int64)
    vi = np.floor(np.where(ok, uv[1], -1e9) + 0.5).astype(np.int64)
    if not ok.any():
        return None
    c, half = cell_px, max_canvas_px // 2
    x_lo = max(int(ui[ok].min()), width // 2 - half)
    x_hi = min(int(ui[ok].max()) + 1, width // 2 + half)
    y_lo = max(int(vi[ok].min()), height // 2 - half)
    y_hi = min(int(vi[ok].max()) + 1, height // 2 + half)
    if x_hi <= x_lo or y_hi <= y_lo:
        return None
    cw, ch = -(-(x_hi - x_lo) // c), -(-(y_hi - y_lo) // c)
    inside = ok & (ui >= x_lo) & (ui < x_hi) & (vi >= y_lo) & (vi < y_hi)
    lin = ((vi - y_lo) // c) * cw + (ui - x_lo) // c
    return ui, vi, inside, lin[inside], (x_lo, y_lo, cw, ch)


_NOT_FINITE = -1_000_000_000  # floor(float32(-1e9) + 0.5), the reference's fill
_BIG = 2.0**62  # beyond this a float32 pixel does not fit int64: treated as not finite


@numba.njit(cache=True, nogil=True, inline="always")
def _keep_pixel(fu, fv, j, ui, vi, n_ok, x_min, x_max, y_min, y_max):  # pragma: no cover
    """Store the floored float32 pixel (fu, fv) of event j, or the not-finite fill;
    returns the extent (n_ok, x_min, x_max, y_min, y_max) grown by it."""
    big = np.float32(_BIG)
    if not (abs(fu) < big and abs(fv) < big):  # NaN and inf fail too
        ui[j] = _NOT_FINITE
        vi[j] = _NOT_FINITE
        return n_ok, x_min, x_max, y_min, y_max
    a, b = np.int64(fu), np.int64(fv)
    ui[j], vi[j] = a, b
    if n_ok == 0:
        return 1, a, a, b, b
    return n_ok + 1, min(x_min, a), max(x_max, a), min(y_min, b), max(y_max, b)


@numba.njit(cache=True, nogil=True)
def _round_pixels_jit(uv, ui, vi):  # pragma: no cover
    half = np.float32(0.5)
    n, x0, x1, y0, y1 = 0, np.int64(0), np.int64(0), np.int64(0), np.int64(0)
    for i in range(uv.shape[1]):
        fu, fv = np.floor(uv[0, i] + half), np.floor(uv[1, i] + half)
        n, x0, x1, y0, y1 = _keep_pixel(fu, fv, i, ui, vi, n, x0, x1, y0, y1)
    return n, x0, x1, y0, y1


@numba.njit(cache=True, nogil=True)
def _canvas_lin_jit(ui, vi, x_lo, x_hi, y_lo, y_hi, c, cw, inside):  # pragma: no cover
    lin = np.empty(ui.shape[0], np.int64)
    # offsets on the canvas are >= 0: a shift when the cell is a power of two (an
    # integer division per coordinate would be most of this loop's time)
    shift = -1
    for k in range(31):
        if c == 1 << k:
            shift = k
    m = 0
    for i in range(ui.shape[0]):
        a, b = ui[i], vi[i]
        ok = a >= x_lo and a < x_hi and b >= y_lo and b < y_hi
        inside[i] = ok
        if ok:
            if shift >= 0:
                lin[m] = ((b - y_lo) >> shift) * cw + ((a - x_lo) >> shift)
            else:
                lin[m] = ((b - y_lo) // c) * cw + (a - x_lo) // c
            m += 1
    return lin[:m]


@numba.njit(cache=True, nogil=True)
def _project_round_jit(dirs, idx, R, fx, skew, cx, fy, cy, ui, vi):  # pragma: no cover
    """:func:`_project_jit` then :func:`_round_pixels_jit` in one pass (same values)."""
    half = np.float32(0.5)
    n, x0, x1, y0, y1 = 0, np.int64(0), np.int64(0), np.int64(0), np.int64(0)
    for j in range(idx.shape[0]):
        u, v = _project_one(dirs, idx[j], R, fx, skew, cx, fy, cy)
        fu, fv = np.floor(u + half), np.floor(v + half)  # NaN behind the camera
        n, x0, x1, y0, y1 = _keep_pixel(fu, fv, j, ui, vi, n, x0, x1, y0, y1)
    return n, x0, x1, y0, y1


def _finish_canvas(ui, vi, extent, width, height, cell_px, max_canvas_px):
    n_ok, x_min, x_max, y_min, y_max = (int(v) for v in extent)
    if n_ok == 0:
        return None
    c, half = int(cell_px), int(max_canvas_px) // 2
    x_lo, x_hi = max(int(x_min), width // 2 - half), min(int(x_max) + 1, width // 2 + half)
    y_lo, y_hi = max(int(y_min), height // 2 - half), min(int(y_max) + 1, height // 2 + half)
    if x_hi <= x_lo or y_hi <= y_lo:
        return None
    cw, ch = -(-(x_hi - x_lo) // c), -(-(y_hi - y_lo) // c)
    inside = np.empty(ui.size, np.bool_)
    lin_in = _canvas_lin_jit(ui, vi, x_lo, x_hi, y_lo, y_hi, c, cw, inside)
    return ui, vi, inside, lin_in, (x_lo, y_lo, cw, ch)


def canvas_cells(uv, width, height, cell_px, max_canvas_px):
    """Compiled :func:`canvas_cells_numpy` (two passes over the events, equal output;
    pixels beyond +-2^62 count as not finite)."""
    uv = np.ascontiguousarray(uv, np.float32)
    n = uv.shape[1]
    ui, vi = np.empty(n, np.int64), np.empty(n, np.int64)
    extent = _round_pixels_jit(uv, ui, vi)
    return _finish_canvas(ui, vi, extent, width, height, cell_px, max_canvas_px)


def canvas_cells_projected(dirs_W, idx, R_WC, intrinsics, width, height, cell_px, max_canvas_px):
    """``canvas_cells(project_selected(dirs_W, idx, R_WC, intrinsics), ...)`` without
    writing the float coordinates (the projection and the rounding share one pass)."""
    n = idx.size
    ui, vi = np.empty(n, np.int64), np.empty(n, np.int64)
    R = R_WC.astype(np.float32)
    extent = _project_round_jit(
        dirs_W, idx.astype(np.int64), R, *_float32_intrinsics(intrinsics), ui, vi
    )
    return _finish_canvas(ui, vi, extent, width, height, cell_px, max_canvas_px)
