import math

import numpy as np
import pytest
from scipy.spatial.transform import Rotation

from er_core.camera import CameraModel
from er_core.pose import (
    PoseTrack,
    bearing_of,
    gimbal_R_WC,
    ray_of_bearing,
    sub_window_us,
)
from er_core.sage import SageConfig


def angle_between(a, b):
    return np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1))


def test_gimbal_axis_points_at_yaw_pitch_with_level_rows():
    yaw, pitch = np.radians([30.0, -20.0]), np.radians([5.0, 12.0])
    R = gimbal_R_WC(yaw, pitch)
    az, el = bearing_of(R[:, :, 2])
    assert np.allclose(az, yaw, atol=1e-12) and np.allclose(el, pitch, atol=1e-12)
    assert np.allclose(R[:, 1, 0], 0, atol=1e-15)  # camera x axis has no vertical part


def test_yaw_moves_a_distant_point_by_the_predicted_pixel_shift():
    cam = CameraModel.default()
    point_W = ray_of_bearing(0.0, 0.0)  # at infinity, straight ahead at yaw 0
    for theta_deg in (0.5, 1.0, 3.0, 5.5):
        theta = math.radians(theta_deg)
        R = gimbal_R_WC([theta], [0.0])[0]
        u, v, ok = cam.ray_to_pixel(R.T @ point_W)
        assert ok[0]
        assert u[0] == pytest.approx(cam.K[0, 2] - cam.K[0, 0] * math.tan(theta), abs=1e-6)
        assert v[0] == pytest.approx(cam.K[1, 2], abs=1e-6)
    # tilting up by phi moves the horizon down by f tan(phi)
    R = gimbal_R_WC([0.0], [math.radians(2.0)])[0]
    u, v, _ = cam.ray_to_pixel(R.T @ point_W)
    assert v[0] == pytest.approx(cam.K[1, 2] + cam.K[1, 1] * math.tan(math.radians(2.0)), abs=1e-6)


def test_bearing_definition():
    rays = np.array([[0.0, 0.0, 1.0], [1.0, 0.0, 0.0], [0.0, -1.0, 0.0], [0.5, -0.5, 0.5]])
    rays /= np.linalg.norm(rays, axis=1, keepdims=True)
    az, el = bearing_of(rays)
    assert np.allclose(az[:3], [0, math.pi / 2, 0])
    assert np.allclose(el, np.arcsin(-rays[:, 1]), atol=1e-15)
    assert np.allclose(bearing_of(ray_of_bearing(az, el)), (az, el))


def test_slerp_between_gimbal_samples():
    poses = PoseTrack.from_gimbal([0, 1000], np.radians([0.0, 10.0]), [0.0, 0.0])
    R = poses.at([500])[0]
    assert np.allclose(R, gimbal_R_WC([math.radians(5.0)], [0.0])[0], atol=1e-12)
    # feedback lags the events: up to two sample intervals past the end get the end attitude
    assert np.allclose(poses.at([3000])[0], poses.at([1000])[0])
    with pytest.raises(ValueError, match=r"t_us outside the pose track \[0, 1000\] us"):
        poses.at([3001])


def test_imu_quaternions_with_extrinsic():
    t = np.array([0, 10, 20])
    q_WI = Rotation.from_euler("y", [[0], [10], [20]], degrees=True).as_quat()
    R_IC = Rotation.from_euler("x", 3, degrees=True).as_matrix()
    poses = PoseTrack.from_imu(t, q_WI, R_IC=R_IC)
    expected = Rotation.from_euler("y", 10, degrees=True).as_matrix() @ R_IC
    assert np.allclose(poses.at([10])[0], expected, atol=1e-12)
    gimbal = PoseTrack.from_gimbal(t, np.radians([0, 10, 20]), np.radians([3, 3, 3]))
    assert np.allclose(poses.at([15]), gimbal.at([15]), atol=1e-12)


def test_fast_path_error_stays_under_one_pixel_at_maximum_slew():
    """180 deg/s yaw with 720 deg/s^2 ramps and a pitch wobble, 1 kHz feedback."""
    cam = CameraModel.default()
    t = np.arange(0, 300_001, 1000, dtype=np.int64)
    ts = t * 1e-6
    w_max, acc = math.radians(180), math.radians(720)
    rate = np.minimum(w_max, acc * ts)  # ramp up to the maximum slew rate
    yaw = np.concatenate([[0.0], np.cumsum(0.5 * (rate[1:] + rate[:-1]) * np.diff(ts))])
    pitch = math.radians(2.0) * np.sin(2 * math.pi * 3 * ts)
    poses = PoseTrack.from_gimbal(t, yaw, pitch)
    assert poses.angular_rate_rad_s().max() == pytest.approx(w_max, rel=0.05)

    rng = np.random.default_rng(1)
    n = 50_000
    t_ev = np.sort(rng.integers(200_000, 300_000, n))  # at full speed
    x = rng.integers(0, cam.width, n)
    y = rng.integers(0, cam.height, n)
    rays = cam.pixel_to_ray(x, y)
    exact = poses.rays_to_world(rays, t_ev)
    err_px = SageConfig.default().max_rotation_err_px
    fast = poses.rays_to_world(rays, t_ev, max_err_rad=err_px * cam.ifov_rad)
    err = angle_between(exact, fast) / cam.ifov_rad
    assert err.max() <= err_px + 1e-6
    assert err.max() < 1.0
    assert err.max() > 0.3 * err_px  # the bound is tight, not vacuous
    sub = sub_window_us(poses.max_rate_rad_s(200_000, 300_000), err_px * cam.ifov_rad, 10**6)
    assert sub == int(2e6 * err_px * cam.ifov_rad / poses.max_rate_rad_s(200_000, 300_000))


def test_bad_pose_input():
    with pytest.raises(ValueError, match=r"must increase strictly: t_us\[2\]=5 <= t_us\[1\]=5"):
        PoseTrack.from_gimbal([0, 5, 5], [0, 0, 0], [0, 0, 0])
    with pytest.raises(ValueError, match=r"expected integer microseconds"):
        PoseTrack(np.array([0.0, 1.0]), [[0, 0, 0, 1], [0, 0, 0, 1]])
    with pytest.raises(ValueError, match=r"quat_xyzw\[1\] is not a unit quaternion"):
        PoseTrack([0, 1], [[0, 0, 0, 1], [0, 0, 0, 2]])
    with pytest.raises(ValueError, match=r"quat_xyzw: expected shape \(2, 4\)"):
        PoseTrack([0, 1], [[0, 0, 0, 1]])
    with pytest.raises(ValueError, match="gimbal angles at sample 1 are not finite"):
        PoseTrack.from_gimbal([0, 1], [0, np.nan], [0, 0])


def test_slerp_equals_scipy():
    from scipy.spatial.transform import Slerp

    rng = np.random.default_rng(4)
    t = np.cumsum(rng.integers(500, 1500, 50))
    q = Rotation.random(50, rng=rng).as_quat()
    q[10] = q[9]  # equal neighbours take the lerp branch
    poses = PoseTrack(t, q)
    tq = np.sort(rng.integers(t[0], t[-1], 400))
    ref = Slerp(t.astype(float), Rotation.from_quat(q))(tq.astype(float)).as_matrix()
    assert np.abs(poses.at(tq) - ref).max() < 1e-12
