"""Camera model: pixel <-> unit ray through an OpenCV calibration, with a per-pixel ray table.

Conventions (declared once here, used everywhere):

* Pixels: ``x`` is the column, ``y`` the row; integer coordinates are pixel centres
  (OpenCV's convention), so the image spans ``[-0.5, width - 0.5) x [-0.5, height - 0.5)``.
* Frames: ``C`` camera (x right, y down, z forward along the optical axis); ``G`` gimbal
  (the camera frame at zero yaw/pitch, before the mount extrinsic); ``W`` world, fixed to
  the site, with the same axis sense at zero yaw/pitch: x east-ish, y down, z the reference
  bearing. ``R_WC`` maps camera rays to world rays.
* Bearings of a world ray ``p``: azimuth ``az = atan2(p_x, p_z)`` (positive to the right),
  elevation ``el = asin(-p_y)`` (positive up), both in radians.
* Pinhole projection of a camera-frame point ``(x, y, z)``, ``z > 0``, through the upper
  triangle ``(fx, skew, cx, fy, cy)`` of ``K`` (:attr:`CameraModel.intrinsics`):
  ``u = fx x/z + skew y/z + cx``, ``v = fy y/z + cy`` [px]. :func:`pinhole_pixels` is its one
  implementation (numpy and, as :func:`pinhole_pixels_jit`, inlined into numba kernels) and
  :func:`pinhole_normalised` its inverse; distortion goes through OpenCV instead.

Design notes: the hot path (SAGE) never undistorts per event; it gathers from a float32
``(height, width, 3)`` table of unit rays built once with ``cv2.undistortPoints`` under
explicit stopping criteria (OpenCV 5 removed ``undistortPointsIter``; the criteria argument
of ``undistortPoints`` replaces it). :meth:`CameraModel.pixel_to_ray` is the exact float64
path for arbitrary (sub-pixel) coordinates.
"""

from __future__ import annotations

import math
from functools import cached_property
from pathlib import Path
from typing import Any

import cv2
import numba
import numpy as np

EVK4_WIDTH = 1280
EVK4_HEIGHT = 720
EVK4_PIXEL_UM = 4.86
DEFAULT_FOCAL_MM = 30.0
"""Lens of ``CameraModel.default()``: IFOV = 4.86 um / 30 mm = 0.162 mrad, HFOV 11.8 x VFOV
6.7 deg: the env v0 ids' camera and the hand-built test scenes'.

How the lens is chosen: the longest focal length whose raster over the env's field of
regard revisits every tile before the fastest intruder crosses the watch band (1.5 -> 0.5
km at 25 m/s: 40 s). Up to that limit a longer lens helps: both drone classes should span
several pixels at 700-1500 m (the paper's baselines return partial propeller regions
inside full-body boxes there), and propeller events grow as f^2. ``bench/lens_table.py``
measures all of this per lens (table and reading in ``docs/lens.md``). By that principle
the choice is 50 mm (M30T 6-13 px, Mavic 3 2.6-5.6 px, revisit 37 s; at 30 mm the Mavic
class spans 1.6-3.4 px): the simulator's scenarios use it (``camera.focal_mm`` in
``er_core/configs/scenarios/default.yaml``), while the env's v0 site pins 30 mm, since the
env's tile grid (``Discrete(24)``) and every published v0 number follow the lens; the env
ids take 50 mm with their v1."""

# Stopping criteria for iterative undistortion: converge to 1e-12 in normalised coordinates
# (about 6e-9 px at f = 6000 px) or stop after 100 iterations.
UNDISTORT_CRITERIA = (cv2.TERM_CRITERIA_COUNT | cv2.TERM_CRITERIA_EPS, 100, 1e-12)


def pinhole_pixels(x, y, w, fx, skew, cx, fy, cy):
    """Pixel coordinates ``(u, v)`` of the undistorted pinhole model (numpy arrays or scalars).

    ``u = fx * x * w + skew * y * w + cx``, ``v = fy * y * w + cy``, evaluated in exactly this
    order and in the arguments' dtype: ``w = 1 / z`` for a camera-frame point ``(x, y, z)``,
    or ``w = 1`` for normalised coordinates ``(x/z, y/z)``. The order is part of the
    contract: ``(fx * x) * w``, ``fx * (x * w)`` and ``(fx * x) / z`` round differently, and
    SAGE floors float32 pixels of millions of events, so the compiled passes
    (:func:`pinhole_pixels_jit`, the same code) and their numpy references must agree bit
    for bit.
    """
    return fx * x * w + skew * y * w + cx, fy * y * w + cy


pinhole_pixels_jit = numba.njit(cache=True, nogil=True, inline="always")(pinhole_pixels)
""":func:`pinhole_pixels` compiled for numba kernels (inlined into the caller)."""


def pinhole_normalised(u, v, fx, skew, cx, fy, cy):
    """Inverse of :func:`pinhole_pixels` at ``w = 1``: normalised ``(x/z, y/z)`` of pixels."""
    yn = (v - cy) / fy
    return (u - cx - skew * yn) / fx, yn


def _as_K(K: Any) -> np.ndarray:
    K = np.asarray(K, dtype=np.float64)
    if K.shape != (3, 3):
        raise ValueError(f"K: expected a 3x3 camera matrix, got shape {K.shape}")
    if not np.all(np.isfinite(K)) or K[0, 0] <= 0 or K[1, 1] <= 0:
        raise ValueError(f"K: focal lengths must be finite and > 0, got fx={K[0, 0]}, fy={K[1, 1]}")
    if K[2, 2] != 1 or K[1, 0] != 0 or K[2, 0] != 0 or K[2, 1] != 0:
        raise ValueError(f"K: expected [[fx, s, cx], [0, fy, cy], [0, 0, 1]], got {K.tolist()}")
    return K


def _as_dist(dist: Any) -> np.ndarray:
    if dist is None:
        return np.zeros(5)
    dist = np.asarray(dist, dtype=np.float64).ravel()
    if dist.size not in (0, 4, 5, 8, 12, 14):
        raise ValueError(f"dist: OpenCV takes 4, 5, 8, 12 or 14 coefficients, got {dist.size}")
    if not np.all(np.isfinite(dist)):
        raise ValueError(f"dist: coefficients must be finite, got {dist.tolist()}")
    return dist if dist.size else np.zeros(5)


class CameraModel:
    """Pinhole camera with OpenCV distortion and a cached per-pixel unit-ray table.

    Args:
        width, height: sensor size [px].
        K: 3x3 OpenCV camera matrix [px].
        dist: OpenCV distortion coefficients (k1, k2, p1, p2[, k3[, k4, k5, k6[, ...]]]);
            ``None`` means no distortion.
    """

    def __init__(self, width: int, height: int, K: Any, dist: Any = None) -> None:
        if int(width) != width or int(height) != height or width <= 0 or height <= 0:
            raise ValueError(f"sensor size must be positive integers, got {width=}, {height=}")
        self.width = int(width)
        self.height = int(height)
        self.K = _as_K(K)
        self.dist = _as_dist(dist)

    # ----------------------------------------------------------------- constructors
    @classmethod
    def pinhole(cls, width: int, height: int, hfov_deg: float) -> CameraModel:
        """Undistorted camera with square pixels, principal point at the image centre."""
        if not 0 < hfov_deg < 180:
            raise ValueError(f"{hfov_deg=} must be in (0, 180)")
        f = (width / 2) / math.tan(math.radians(hfov_deg) / 2)
        K = [[f, 0, (width - 1) / 2], [0, f, (height - 1) / 2], [0, 0, 1]]
        return cls(width, height, K)

    @classmethod
    def evk4(cls, focal_mm: float = DEFAULT_FOCAL_MM, dist: Any = None) -> CameraModel:
        """Prophesee EVK4 HD (IMX636, 1280x720, 4.86 um pixels) behind a ``focal_mm`` lens."""
        if focal_mm <= 0:
            raise ValueError(f"{focal_mm=} must be > 0")
        f = focal_mm * 1e3 / EVK4_PIXEL_UM
        K = [[f, 0, (EVK4_WIDTH - 1) / 2], [0, f, (EVK4_HEIGHT - 1) / 2], [0, 0, 1]]
        return cls(EVK4_WIDTH, EVK4_HEIGHT, K, dist)

    @classmethod
    def default(cls) -> CameraModel:
        """The project's default camera: EVK4 HD with the 30 mm lens, no distortion."""
        return cls.evk4()

    @classmethod
    def from_dict(cls, data: dict[str, Any], *, source: str = "camera") -> CameraModel:
        """From ``{width, height, K, dist}`` (EventRadar meta.yaml) or a ROS ``camera_info``
        mapping (``image_width``, ``image_height``, ``camera_matrix.data``,
        ``distortion_coefficients.data``)."""
        if not isinstance(data, dict):
            raise ValueError(f"{source}: expected a mapping, got {type(data).__name__}")
        if "image_width" in data:  # ROS camera_info / camera_calibration_parsers layout
            keys = {"width": "image_width", "height": "image_height", "K": "camera_matrix"}
            try:
                K = np.reshape(data["camera_matrix"]["data"], (3, 3))
                dist = data.get("distortion_coefficients", {}).get("data")
                return cls(data["image_width"], data["image_height"], K, dist)
            except KeyError as exc:
                raise ValueError(f"{source}: missing key {exc.args[0]!r} ({keys})") from exc
        for key in ("width", "height", "K"):
            if key not in data:
                raise ValueError(f"{source}.{key}: missing key")
        unknown = set(data) - {"width", "height", "K", "dist", "model"}
        if unknown:
            raise ValueError(f"{source}.{sorted(unknown)[0]}: unknown key")
        try:
            return cls(data["width"], data["height"], data["K"], data.get("dist"))
        except ValueError as exc:
            raise ValueError(f"{source}: {exc}") from exc

    @classmethod
    def from_yaml(cls, path: str | Path) -> CameraModel:
        """From a YAML calibration: EventRadar/ROS layout, or an OpenCV FileStorage file
        (``%YAML:1.0`` with ``camera_matrix``/``distortion_coefficients`` and
        ``image_width``/``image_height``)."""
        path = Path(path)
        try:
            text = path.read_text()
        except OSError as exc:
            raise ValueError(f"{path}: cannot read calibration ({exc.strerror})") from exc
        if text.lstrip().startswith("%YAML"):
            fs = cv2.FileStorage(str(path), cv2.FILE_STORAGE_READ)
            try:
                K = fs.getNode("camera_matrix").mat()
                dist = fs.getNode("distortion_coefficients").mat()
                w = fs.getNode("image_width").real()
                h = fs.getNode("image_height").real()
            finally:
                fs.release()
            if K is None or not w or not h:
                raise ValueError(
                    f"{path}: OpenCV calibration needs camera_matrix, image_width, image_height"
                )
            return cls(int(w), int(h), K, dist)
        import yaml

        data = yaml.safe_load(text)
        if isinstance(data, dict) and "camera" in data:
            data = data["camera"]
        return cls.from_dict(data, source=str(path))

    def to_dict(self) -> dict[str, Any]:
        """The mapping :meth:`from_dict` reads (plain lists, for YAML)."""
        return {
            "width": self.width,
            "height": self.height,
            "K": self.K.tolist(),
            "dist": self.dist.tolist(),
        }

    # ----------------------------------------------------------------- geometry
    @property
    def has_distortion(self) -> bool:
        return bool(np.any(self.dist != 0))

    @property
    def intrinsics(self) -> tuple[float, float, float, float, float]:
        """``(fx, skew, cx, fy, cy)`` [px]: the upper triangle of :attr:`K`, the arguments of
        :func:`pinhole_pixels` and :func:`pinhole_normalised`."""
        K = self.K
        return float(K[0, 0]), float(K[0, 1]), float(K[0, 2]), float(K[1, 1]), float(K[1, 2])

    @property
    def focal_px(self) -> float:
        """Mean focal length [px]."""
        return float(0.5 * (self.K[0, 0] + self.K[1, 1]))

    @property
    def ifov_rad(self) -> float:
        """Angular size of the central pixel [rad] (instantaneous field of view)."""
        return 2.0 * math.atan(0.5 / self.focal_px)

    @property
    def hfov_rad(self) -> float:
        """Horizontal field of view [rad], between the outer edges of the centre row."""
        y = (self.height - 1) / 2
        a, b = self.pixel_to_ray(np.array([-0.5, self.width - 0.5]), np.array([y, y]))
        return _angle(a, b)

    @property
    def vfov_rad(self) -> float:
        """Vertical field of view [rad], between the outer edges of the centre column."""
        x = (self.width - 1) / 2
        a, b = self.pixel_to_ray(np.array([x, x]), np.array([-0.5, self.height - 0.5]))
        return _angle(a, b)

    def pixel_to_ray(self, x: Any, y: Any) -> np.ndarray:
        """Unit rays in the camera frame for pixel coordinates (sub-pixel allowed).

        Args:
            x, y: (n,) column and row coordinates [px].

        Returns:
            (n, 3) float64 unit rays, z > 0.
        """
        x = np.asarray(x, dtype=np.float64).ravel()
        y = np.asarray(y, dtype=np.float64).ravel()
        if x.shape != y.shape:
            raise ValueError(f"x and y differ in length: {x.size} != {y.size}")
        if x.size == 0:
            return np.empty((0, 3))
        pts = np.stack([x, y], axis=-1).reshape(-1, 1, 2)
        if self.has_distortion:
            und = cv2.undistortPoints(pts, self.K, self.dist, criteria=UNDISTORT_CRITERIA)
            xn, yn = und[:, 0, 0], und[:, 0, 1]
        else:
            xn, yn = pinhole_normalised(x, y, *self.intrinsics)
        rays = np.stack([xn, yn, np.ones_like(xn)], axis=-1)
        rays /= np.linalg.norm(rays, axis=1, keepdims=True)
        return rays

    def ray_to_pixel(self, rays_C: Any) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """Project camera-frame rays to pixel coordinates.

        Args:
            rays_C: (n, 3) directions in the camera frame (need not be unit).

        Returns:
            x, y: (n,) float64 pixel coordinates (NaN where not valid).
            valid: (n,) bool, the ray is in front of the camera and lands on the sensor.
        """
        rays = np.asarray(rays_C, dtype=np.float64).reshape(-1, 3)
        n = rays.shape[0]
        x = np.full(n, np.nan)
        y = np.full(n, np.nan)
        front = rays[:, 2] > 1e-12
        if np.any(front):
            pts, _ = cv2.projectPoints(
                rays[front].reshape(-1, 1, 3), np.zeros(3), np.zeros(3), self.K, self.dist
            )
            x[front] = pts[:, 0, 0]
            y[front] = pts[:, 0, 1]
        with np.errstate(invalid="ignore"):
            valid = (
                front & (x >= -0.5) & (x < self.width - 0.5) & (y >= -0.5) & (y < self.height - 0.5)
            )
        return x, y, valid

    @cached_property
    def ray_table(self) -> np.ndarray:
        """(height, width, 3) float32 unit rays at every pixel centre, built once."""
        yy, xx = np.mgrid[0 : self.height, 0 : self.width]
        rays = self.pixel_to_ray(xx.ravel(), yy.ravel())
        return rays.astype(np.float32).reshape(self.height, self.width, 3)

    def rays_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(n, 3) float32 unit rays of integer pixels gathered from :attr:`ray_table`."""
        flat = self.ray_table.reshape(-1, 3)
        return flat[y.astype(np.intp) * self.width + x]

    @cached_property
    def separable(self) -> tuple[np.ndarray, np.ndarray] | None:
        """Per-column x/z (width,) and per-row y/z (height,) float32 of an undistorted,
        skew-free camera, whose directions they factor into; ``None`` for any other camera."""
        if self.has_distortion or self.K[0, 1] != 0:
            return None
        intr = self.intrinsics
        _, _, cx, _, cy = intr
        xn, _ = pinhole_normalised(np.arange(self.width), cy, *intr)  # along the row y = cy
        _, yn = pinhole_normalised(cx, np.arange(self.height), *intr)
        return xn.astype(np.float32), yn.astype(np.float32)

    def directions_at(self, x: np.ndarray, y: np.ndarray) -> np.ndarray:
        """(n, 3) float32 viewing directions of integer pixels, *not* normalised (hot path).

        Without distortion the direction is ``(x/z, y/z, 1)`` from two small per-axis tables
        (cache-resident, ~2x faster than the full table); otherwise the unit ray from
        :attr:`ray_table`. Bearings (``er_core.pose.bearing_of``) do not depend on the norm.
        """
        sep = self.separable
        if sep is None:
            return np.take(self.ray_table.reshape(-1, 3), y.astype(np.int32) * self.width + x, 0)
        out = np.empty((x.shape[0], 3), np.float32)
        np.take(sep[0], x, out=out[:, 0])
        np.take(sep[1], y, out=out[:, 1])
        out[:, 2] = 1.0
        return out

    def __repr__(self) -> str:
        return (
            f"CameraModel(width={self.width}, height={self.height}, "
            f"f={self.focal_px:.1f} px, hfov={math.degrees(self.hfov_rad):.2f} deg, "
            f"distortion={self.has_distortion})"
        )


def _angle(a: np.ndarray, b: np.ndarray) -> float:
    """Angle between two vectors [rad], accurate at small angles (atan2 of cross and dot)."""
    return float(math.atan2(np.linalg.norm(np.cross(a, b)), float(np.dot(a, b))))
