"""Camera attitude over time: gimbal kinematics, IMU attitudes, interpolation at event times.

Frames and bearings follow ``er_core.camera``. An ideal yaw/pitch gimbal with the camera at
the axes' centre has ``R_WC = R_y(yaw) @ R_x(pitch) @ R_GC``: yaw turns about the world's
vertical (y, down) axis, pitch about the yawed horizontal axis, so the optical axis points at
``az = yaw, el = pitch`` and image rows stay level. ``R_GC`` is the camera-to-gimbal mount
extrinsic (identity by default).

Design notes: exact per-event slerp costs ~1.6 Mev/s in scipy, far too slow for the hot path.
:meth:`PoseTrack.rays_to_world` instead rotates all events of a short sub-window by the one
rotation at its midpoint. The angular error of an event is then at most ``omega * dw / 2``
(``omega`` the largest angular rate in the window, ``dw`` the sub-window length), so choosing
``dw = 2 * max_err_rad / omega`` bounds it by ``max_err_rad``; the default bound is half a
pixel of the camera's IFOV (:func:`sub_window_us`). At the default gimbal's maximum slew of
180 deg/s and the default 0.162 mrad IFOV that is 51 us sub-windows; in a dwell, one.
"""

from __future__ import annotations

import math
from functools import cached_property
from typing import Any

import numpy as np
from scipy.spatial.transform import Rotation

from er_core.events import searchsorted_left


def rot_x(angle_rad: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations about x (positive angle lifts the optical axis: -y is up)."""
    a = np.atleast_1d(np.asarray(angle_rad, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    R[..., 0, 0] = 1
    R[..., 1, 1] = c
    R[..., 1, 2] = -s
    R[..., 2, 1] = s
    R[..., 2, 2] = c
    return R


def rot_y(angle_rad: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotations about y (positive angle turns z toward +x: azimuth to the right)."""
    a = np.atleast_1d(np.asarray(angle_rad, dtype=np.float64))
    c, s = np.cos(a), np.sin(a)
    R = np.zeros((*a.shape, 3, 3))
    R[..., 0, 0] = c
    R[..., 0, 2] = s
    R[..., 1, 1] = 1
    R[..., 2, 0] = -s
    R[..., 2, 2] = c
    return R


def gimbal_R_WC(yaw_rad: Any, pitch_rad: Any, R_GC: np.ndarray | None = None) -> np.ndarray:
    """Camera-to-world rotations (n, 3, 3) of an ideal yaw/pitch gimbal."""
    R = rot_y(yaw_rad) @ rot_x(pitch_rad)
    return R if R_GC is None else R @ np.asarray(R_GC, dtype=np.float64)


def gimbal_quat_xyzw(yaw_rad: np.ndarray, pitch_rad: np.ndarray) -> np.ndarray:
    """(n, 4) quaternions of ``R_y(yaw) @ R_x(pitch)`` (:func:`gimbal_R_WC`), in
    closed form: 10x cheaper than building matrices and converting them."""
    cy, sy = np.cos(0.5 * yaw_rad), np.sin(0.5 * yaw_rad)
    cp, sp = np.cos(0.5 * pitch_rad), np.sin(0.5 * pitch_rad)
    return np.stack([cy * sp, sy * cp, -sy * sp, cy * cp], axis=-1)


def bearing_of(rays_W: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Azimuth ``atan2(p_x, p_z)`` and elevation ``asin(-p_y)`` [rad] of (n, 3) world rays.

    The elevation is evaluated as ``atan2(-p_y, sqrt(p_x^2 + p_z^2))``, equal to
    ``asin(-p_y)`` for unit rays and independent of the norm otherwise (the hot path skips
    normalising; numpy's arctan2 is also several times faster than its arcsin and hypot).
    """
    rays_W = np.asarray(rays_W)
    x, y, z = rays_W[..., 0], rays_W[..., 1], rays_W[..., 2]
    return np.arctan2(x, z), np.arctan2(-y, np.sqrt(x * x + z * z))


def ray_of_bearing(az_rad: Any, el_rad: Any) -> np.ndarray:
    """(n, 3) unit world rays for bearings: the inverse of :func:`bearing_of`."""
    az = np.asarray(az_rad, dtype=np.float64)
    el = np.asarray(el_rad, dtype=np.float64)
    ce = np.cos(el)
    return np.stack([ce * np.sin(az), -np.sin(el), ce * np.cos(az)], axis=-1)


def quat_to_matrix(q_xyzw: np.ndarray) -> np.ndarray:
    """(n, 3, 3) rotation matrices of (n, 4) unit quaternions (scalar last)."""
    x, y, z, w = np.asarray(q_xyzw, dtype=np.float64).T
    R = np.empty((x.size, 3, 3))
    R[:, 0, 0] = 1 - 2 * (y * y + z * z)
    R[:, 0, 1] = 2 * (x * y - z * w)
    R[:, 0, 2] = 2 * (x * z + y * w)
    R[:, 1, 0] = 2 * (x * y + z * w)
    R[:, 1, 1] = 1 - 2 * (x * x + z * z)
    R[:, 1, 2] = 2 * (y * z - x * w)
    R[:, 2, 0] = 2 * (x * z - y * w)
    R[:, 2, 1] = 2 * (y * z + x * w)
    R[:, 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def slerp_quat(t_us: np.ndarray, q_xyzw: np.ndarray, t_query_us: np.ndarray) -> np.ndarray:
    """Spherical linear interpolation of (n, 4) unit quaternions sampled at sorted ``t_us``
    at times ``t_query_us`` inside the samples' span; (m, 4). Equal to scipy's ``Slerp``
    (tested) at a fraction of its per-call overhead, which dominates for the few dozen
    queries per window of the hot path."""
    i = np.clip(np.searchsorted(t_us, t_query_us, side="right") - 1, 0, t_us.size - 2)
    f = ((t_query_us - t_us[i]) / (t_us[i + 1] - t_us[i]))[:, None]
    q0, q1 = q_xyzw[i], q_xyzw[i + 1]
    d = np.sum(q0 * q1, axis=1, keepdims=True)
    q1 = np.where(d < 0, -q1, q1)  # the shorter arc
    theta = np.arccos(np.minimum(np.abs(d), 1.0))
    s = np.sin(theta)
    near = s < 1e-9  # (nearly) equal samples: plain lerp
    s_safe = np.where(near, 1.0, s)
    w0 = np.where(near, 1 - f, np.sin((1 - f) * theta) / s_safe)
    w1 = np.where(near, f, np.sin(f * theta) / s_safe)
    q = w0 * q0 + w1 * q1
    return q / np.linalg.norm(q, axis=1, keepdims=True)


def sub_window_us(max_rate_rad_s: float, max_err_rad: float, cap_us: int) -> int:
    """Sub-window length [us] that bounds the fast path's angular error by ``max_err_rad``."""
    if max_rate_rad_s <= 0:
        return int(cap_us)
    return int(max(1, min(cap_us, math.floor(2e6 * max_err_rad / max_rate_rad_s))))


def _check_times(t_us: Any) -> np.ndarray:
    t = np.asarray(t_us)
    if t.ndim != 1 or t.size == 0:
        raise ValueError(f"t_us: expected a non-empty 1-D array, got shape {t.shape}")
    if not np.issubdtype(t.dtype, np.integer):
        raise ValueError(f"t_us: expected integer microseconds, got dtype {t.dtype}")
    t = t.astype(np.int64)
    bad = np.flatnonzero(np.diff(t) <= 0)
    if bad.size:
        i = int(bad[0]) + 1
        raise ValueError(
            f"t_us: pose timestamps must increase strictly: t_us[{i}]={int(t[i])} <= "
            f"t_us[{i - 1}]={int(t[i - 1])}"
        )
    return t


class PoseTrack:
    """Timestamped camera-to-world attitudes, interpolated by slerp.

    Args:
        t_us: (n,) int64 strictly increasing sample times [us].
        quat_xyzw: (n, 4) camera-to-world unit quaternions (scalar last, scipy order).
    """

    def __init__(self, t_us: Any, quat_xyzw: Any) -> None:
        self.t_us = _check_times(t_us)  # (n,) int64
        q = np.asarray(quat_xyzw, dtype=np.float64)
        if q.shape != (self.t_us.size, 4):
            raise ValueError(f"quat_xyzw: expected shape ({self.t_us.size}, 4), got {q.shape}")
        if not np.all(np.isfinite(q)):
            i = int(np.flatnonzero(~np.isfinite(q).all(axis=1))[0])
            raise ValueError(f"quat_xyzw[{i}] is not finite: {q[i].tolist()}")
        norm = np.linalg.norm(q, axis=1)
        if np.any(np.abs(norm - 1) > 1e-3):
            i = int(np.flatnonzero(np.abs(norm - 1) > 1e-3)[0])
            raise ValueError(f"quat_xyzw[{i}] is not a unit quaternion (norm {norm[i]:.6f})")
        self.rotations = Rotation.from_quat(q)
        self.quat_xyzw = self.rotations.as_quat()  # (n, 4) float64, normalised

    # ----------------------------------------------------------------- constructors
    @classmethod
    def from_gimbal(
        cls, t_us: Any, yaw_rad: Any, pitch_rad: Any, R_GC: np.ndarray | None = None
    ) -> PoseTrack:
        """From gimbal joint angles (feedback samples) and an optional mount extrinsic."""
        yaw = np.asarray(yaw_rad, dtype=np.float64).ravel()
        pitch = np.asarray(pitch_rad, dtype=np.float64).ravel()
        n = np.asarray(t_us).size
        if yaw.size != n or pitch.size != n:
            raise ValueError(f"yaw/pitch length {yaw.size}/{pitch.size} != {n} timestamps")
        bad = np.flatnonzero(~np.isfinite(yaw) | ~np.isfinite(pitch))
        if bad.size:
            i = int(bad[0])
            raise ValueError(f"gimbal angles at sample {i} are not finite: {yaw[i]}, {pitch[i]}")
        track = cls.from_matrices(t_us, gimbal_R_WC(yaw, pitch, R_GC))
        return track

    @classmethod
    def from_matrices(cls, t_us: Any, R_WC: np.ndarray) -> PoseTrack:
        """From (n, 3, 3) camera-to-world rotation matrices."""
        return cls(t_us, Rotation.from_matrix(np.asarray(R_WC, dtype=np.float64)).as_quat())

    @classmethod
    def from_imu(
        cls,
        t_us: Any,
        quat_xyzw: Any,
        R_IC: np.ndarray | None = None,
        R_WI0: np.ndarray | None = None,
    ) -> PoseTrack:
        """From IMU attitude quaternions (IMU body to the IMU's reference frame).

        Args:
            t_us: (n,) sample times [us].
            quat_xyzw: (n, 4) IMU attitudes, scalar last.
            R_IC: camera-to-IMU extrinsic (identity by default).
            R_WI0: IMU reference frame to the site world frame (identity by default), e.g.
                to align the IMU's north/gravity frame with the site's reference bearing.
        """
        R = Rotation.from_quat(np.asarray(quat_xyzw, dtype=np.float64)).as_matrix()
        if R_IC is not None:
            R = R @ np.asarray(R_IC, dtype=np.float64)
        if R_WI0 is not None:
            R = np.asarray(R_WI0, dtype=np.float64) @ R
        return cls.from_matrices(t_us, R)

    @classmethod
    def constant(cls, t0_us: int, t1_us: int, R_WC: np.ndarray) -> PoseTrack:
        """A fixed attitude over ``[t0_us, t1_us]``."""
        return cls.from_matrices([t0_us, max(t1_us, t0_us + 1)], np.stack([R_WC, R_WC]))

    # ----------------------------------------------------------------- queries
    @property
    def t0_us(self) -> int:
        return int(self.t_us[0])

    @property
    def t1_us(self) -> int:
        return int(self.t_us[-1])

    @cached_property
    def slack_us(self) -> int:
        """How far past either end a query may lie and still get the end attitude [us]:
        two feedback intervals (at least 1 ms), because feedback samples lag the events."""
        if self.t_us.size < 2:
            return 1000
        return int(max(1000, 2 * np.median(np.diff(self.t_us))))

    def _check_range(self, t: np.ndarray) -> np.ndarray:
        """``t`` clamped to the track; raises if a time lies beyond :attr:`slack_us`."""
        if t.size and (
            t.min() < self.t0_us - self.slack_us or t.max() > self.t1_us + self.slack_us
        ):
            raise ValueError(
                f"t_us outside the pose track [{self.t0_us}, {self.t1_us}] us: "
                f"got [{int(t.min())}, {int(t.max())}]"
            )
        return np.clip(t, self.t0_us, self.t1_us)

    def at(self, t_us: Any) -> np.ndarray:
        """(n, 3, 3) camera-to-world rotations at ``t_us`` (slerp between samples; the end
        attitudes within :attr:`slack_us` past the ends)."""
        t = self._check_range(np.atleast_1d(np.asarray(t_us, dtype=np.int64)))
        if self.t_us.size < 2:
            return np.repeat(self.rotations.as_matrix().reshape(1, 3, 3), t.size, axis=0)
        return quat_to_matrix(slerp_quat(self.t_us, self.quat_xyzw, t))

    def slice(self, t0_us: int, t1_us: int) -> PoseTrack:
        """The samples covering ``[t0_us, t1_us]``, with interpolated end points."""
        t0, t1 = max(int(t0_us), self.t0_us), min(int(t1_us), self.t1_us)
        if t1 < t0:
            raise ValueError(f"[{t0_us}, {t1_us}] does not overlap [{self.t0_us}, {self.t1_us}]")
        inner = self.t_us[(self.t_us > t0) & (self.t_us < t1)]
        t = np.unique(np.concatenate([[t0], inner, [t1]]))
        return (
            PoseTrack.from_matrices(t, self.at(t))
            if t.size > 1
            else PoseTrack.constant(t0, t0 + 1, self.at([t0])[0])
        )

    @cached_property
    def _rates(self) -> np.ndarray:
        if self.t_us.size < 2:
            return np.zeros(0)
        rel = self.rotations[:-1].inv() * self.rotations[1:]
        return rel.magnitude() / (np.diff(self.t_us) * 1e-6)

    def angular_rate_rad_s(self) -> np.ndarray:
        """(n - 1,) mean angular rate between consecutive samples [rad/s]."""
        return self._rates

    def max_rate_rad_s(self, t0_us: int, t1_us: int) -> float:
        """Largest angular rate over the samples touching ``[t0_us, t1_us]`` [rad/s]."""
        rates = self.angular_rate_rad_s()
        if rates.size == 0:
            return 0.0
        i0 = max(0, int(np.searchsorted(self.t_us, t0_us, side="right")) - 1)
        i1 = min(rates.size, int(np.searchsorted(self.t_us, t1_us, side="left")) + 1)
        return float(rates[i0:i1].max()) if i1 > i0 else 0.0

    def sub_window_rotations(
        self, t0_us: int, t1_us: int, sub_us: int
    ) -> tuple[np.ndarray, np.ndarray]:
        """Sub-window edges (k + 1,) int64 and midpoint rotations (k, 3, 3) over the span."""
        if sub_us <= 0:
            raise ValueError(f"{sub_us=} must be > 0")
        k = max(1, -(-(t1_us - t0_us) // sub_us))
        edges = t0_us + sub_us * np.arange(k + 1, dtype=np.int64)
        mid = np.clip((edges[:-1] + edges[1:]) // 2, self.t0_us, self.t1_us)
        return edges, self.at(mid)

    def rays_to_world(
        self,
        rays_C: np.ndarray,
        t_us: np.ndarray,
        *,
        max_err_rad: float | None = None,
        sub_us: int | None = None,
    ) -> np.ndarray:
        """Rotate time-sorted camera rays to the world frame.

        Args:
            rays_C: (n, 3) camera-frame rays (float32 or float64).
            t_us: (n,) non-decreasing event times [us], inside the track.
            max_err_rad: fast path: one rotation per sub-window, error bounded by this.
            sub_us: fast path with an explicit sub-window length [us].
            With neither, every event is rotated exactly (slerp per event; slow).

        Returns:
            (n, 3) world rays in the dtype of ``rays_C``.
        """
        t = np.asarray(t_us, dtype=np.int64)
        if t.size == 0:
            return np.empty((0, 3), dtype=rays_C.dtype)
        self._check_range(t)
        if max_err_rad is None and sub_us is None:
            R = self.at(t)
            return np.einsum("nij,nj->ni", R, rays_C).astype(rays_C.dtype, copy=False)
        t0, t1 = int(t[0]), int(t[-1]) + 1
        if sub_us is None:
            sub_us = sub_window_us(self.max_rate_rad_s(t0, t1), max_err_rad, t1 - t0)
        edges, R = self.sub_window_rotations(t0, t1, sub_us)
        R = R.astype(rays_C.dtype)
        bounds = searchsorted_left(t, edges)
        out = np.empty_like(rays_C)
        for k in np.flatnonzero(bounds[1:] > bounds[:-1]):
            s, e = bounds[k], bounds[k + 1]
            np.matmul(rays_C[s:e], R[k].T, out=out[s:e])
        return out

    def bearing(
        self, rays_C: np.ndarray, t_us: Any, *, max_err_rad: float | None = None
    ) -> tuple[np.ndarray, np.ndarray]:
        """World bearings (az, el) [rad] of camera rays observed at ``t_us``.

        ``t_us`` may be a scalar (one attitude for all rays) or (n,) sorted event times.
        """
        rays_C = np.asarray(rays_C)
        t = np.asarray(t_us, dtype=np.int64)
        if t.ndim == 0:
            rays_W = rays_C @ self.at(t)[0].T.astype(rays_C.dtype)
        else:
            rays_W = self.rays_to_world(rays_C, t, max_err_rad=max_err_rad)
        return bearing_of(rays_W)

    def __len__(self) -> int:
        return int(self.t_us.size)

    def __repr__(self) -> str:
        return f"PoseTrack(n={len(self)}, t=[{self.t0_us}, {self.t1_us}] us)"


def angular_distances_rad(az1, el1, az2, el2) -> np.ndarray:
    """Great-circle distances between bearings [rad] (haversine, stable at small angles);
    arrays broadcast."""
    s = np.sin((el2 - el1) / 2) ** 2 + np.cos(el1) * np.cos(el2) * np.sin((az2 - az1) / 2) ** 2
    return 2 * np.arcsin(np.minimum(1.0, np.sqrt(s)))


def angular_distance_rad(az1: float, el1: float, az2: float, el2: float) -> float:
    """:func:`angular_distances_rad` of two bearings, as a float."""
    return float(angular_distances_rad(az1, el1, az2, el2))
