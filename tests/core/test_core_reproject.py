"""Re-projection between cameras in bearing space (er_core.reproject): closed-form cases."""

from __future__ import annotations

import math

import cv2
import numpy as np
import pytest

from er_core.camera import CameraModel
from er_core.events import EVENTS_DTYPE
from er_core.pose import PoseTrack
from er_core.reproject import bin_length_us, crop_camera, reproject_events

SRC = CameraModel.pinhole(320, 180, 6.0)


def _events(t, x, y, p=None):
    ev = np.zeros(len(t), EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"] = t, x, y
    ev["p"] = 1 if p is None else p
    return ev


def _still(yaw_rad=0.0, pitch_rad=0.0):
    return PoseTrack.from_gimbal([0, 100_000], [yaw_rad] * 2, [pitch_rad] * 2)


def test_a_crop_at_the_same_attitude_is_a_pixel_offset():
    dst = crop_camera(SRC, 160, 90)
    assert dst.focal_px == SRC.focal_px and dst.hfov_rad < SRC.hfov_rad
    ev = _events([1, 2, 3, 4, 5], [80, 100, 239, 79, 240], [45, 60, 134, 45, 100], [0, 1, 0, 1, 1])
    out = reproject_events(ev, 0, 100_000, SRC, _still(), dst, _still())
    # (79, 45) and (240, 100) lie just outside the centred 160x90 crop [80, 240) x [45, 135)
    np.testing.assert_array_equal(out["t"], [1, 2, 3])
    np.testing.assert_array_equal(out["x"], [0, 20, 159])
    np.testing.assert_array_equal(out["y"], [0, 15, 89])
    np.testing.assert_array_equal(out["p"], [0, 1, 0])


def test_a_yawed_destination_sees_the_source_axis_at_the_pinhole_position():
    dst = crop_camera(SRC, 160, 90)
    yaw = math.radians(0.8)
    out = reproject_events(_events([10], [159], [89]), 0, 100_000, SRC, _still(), dst, _still(yaw))
    ray = SRC.pixel_to_ray(np.array([159.0]), np.array([89.0]))[0]
    c, s = math.cos(yaw), math.sin(yaw)
    x, z = c * ray[0] - s * ray[2], s * ray[0] + c * ray[2]  # R_y(yaw)^T ray
    u = dst.K[0, 0] * x / z + dst.K[0, 2]
    assert out["x"][0] == math.floor(u + 0.5) and out["y"][0] == 44


def test_a_slewing_destination_maps_each_event_with_its_own_time():
    """The destination yaws at 60 deg/s through the window: an event of the fixed source
    axis at time t appears at the pinhole column of yaw(t), within a quarter pixel plus
    rounding, wherever t falls inside its bin."""
    dst = crop_camera(SRC, 320, 180)
    rate = math.radians(60.0)
    t_fb = np.arange(0, 100_001, 1000)
    moving = PoseTrack.from_gimbal(t_fb, rate * t_fb * 1e-6 - 0.05, np.zeros(t_fb.size))
    t = np.arange(0, 100_000, 997)
    out = reproject_events(
        _events(t, [160] * t.size, [90] * t.size), 0, 100_000, SRC, _still(), dst, moving
    )
    yaw = rate * out["t"] * 1e-6 - 0.05
    ray = SRC.pixel_to_ray(np.array([160.0]), np.array([90.0]))[0]
    x = np.cos(yaw) * ray[0] - np.sin(yaw) * ray[2]
    z = np.sin(yaw) * ray[0] + np.cos(yaw) * ray[2]
    u = dst.K[0, 0] * x / z + dst.K[0, 2]
    assert out.size > 50
    assert np.abs(out["x"] - u).max() <= 0.5 + 0.25 + 1e-9
    step = bin_length_us(_still(), moving, 0, 100_000, 0.25 * dst.ifov_rad)
    assert step == math.floor(2 * 0.25 * dst.ifov_rad / (rate * 1e-6))


def test_a_distorted_source_maps_through_its_calibration_not_by_pixels():
    K = CameraModel.pinhole(320, 180, 60.0).K  # a wide lens: the distortion shows
    dist = np.array([-0.3, 0.1, 0.0, 0.0, 0.0])
    src = CameraModel(320, 180, K, dist)
    dst = crop_camera(src, 320, 180)  # the same focal length, undistorted
    px = np.array([[20.0, 15.0], [300.0, 170.0], [160.0, 90.0]])
    out = reproject_events(
        _events([1, 2, 3], px[:, 0], px[:, 1]), 0, 100_000, src, _still(), dst, _still()
    )
    und = cv2.undistortPoints(px.reshape(-1, 1, 2), K, dist, P=K).reshape(-1, 2)
    keep = (np.floor(und + 0.5) >= 0).all(1) & (np.floor(und[:, 0] + 0.5) < 320)
    keep &= np.floor(und[:, 1] + 0.5) < 180
    np.testing.assert_array_equal(out["x"], np.floor(und[keep, 0] + 0.5))
    np.testing.assert_array_equal(out["y"], np.floor(und[keep, 1] + 0.5))
    assert abs(int(out["x"][0]) - 20) + abs(int(out["y"][0]) - 15) > 5  # the corner moved


def test_a_crop_larger_than_the_source_is_refused():
    with pytest.raises(ValueError, match=r"crop 400x90 must fit inside the source's 320x180"):
        crop_camera(SRC, 400, 90)
