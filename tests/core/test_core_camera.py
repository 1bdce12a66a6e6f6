import math

import numpy as np
import pytest

from er_core.camera import CameraModel, pinhole_normalised, pinhole_pixels, pinhole_pixels_jit
from er_core.pose import bearing_of

EPS = np.finfo(np.float64).eps


def all_pixels(cam):
    yy, xx = np.mgrid[0 : cam.height, 0 : cam.width]
    return xx.ravel().astype(float), yy.ravel().astype(float)


@pytest.mark.parametrize(
    "cam",
    [
        CameraModel.default(),
        # the long lens with a real-lens distortion set
        CameraModel.evk4(dist=[-0.35, 0.6, 1e-3, -2e-3, -0.4]),
        # a wide lens where the same model bends the corners by tens of pixels
        CameraModel(
            1280,
            720,
            CameraModel.pinhole(1280, 720, 60.0).K,
            [-0.25, 0.08, 1e-3, -5e-4, -0.01],
        ),
    ],
    ids=["default", "long-distorted", "wide-distorted"],
)
def test_pixel_ray_pixel_round_trip_at_every_pixel(cam):
    x, y = all_pixels(cam)
    rays = cam.pixel_to_ray(x, y)
    assert np.allclose(np.linalg.norm(rays, axis=1), 1.0, atol=10 * EPS)
    u, v, valid = cam.ray_to_pixel(rays)
    assert valid.all()
    assert np.abs(u - x).max() < 1e-3
    assert np.abs(v - y).max() < 1e-3


def test_wide_distortion_is_not_trivial():
    cam = CameraModel(1280, 720, CameraModel.pinhole(1280, 720, 60.0).K, [-0.25, 0.08, 0, 0, 0])
    ideal = CameraModel(1280, 720, cam.K)
    r_d = cam.pixel_to_ray([0.0], [0.0])
    u, v, _ = ideal.ray_to_pixel(r_d)
    assert math.hypot(u[0] - 0, v[0] - 0) > 20  # the corner moves by tens of pixels


def test_default_camera_resolves_drones_at_2_to_8_px():
    cam = CameraModel.default()
    assert (cam.width, cam.height) == (1280, 720)
    assert cam.ifov_rad == pytest.approx(4.86e-6 / 30e-3, rel=1e-6)
    span = lambda size_m, range_m: size_m / range_m / cam.ifov_rad  # noqa: E731
    assert 1.4 < span(0.35, 1500) < 2.0
    assert 7.0 < span(0.9, 700) < 8.0
    assert math.degrees(cam.hfov_rad) == pytest.approx(11.84, abs=0.01)


def test_pinhole_fov_is_what_was_asked():
    cam = CameraModel.pinhole(640, 480, 40.0)
    assert math.degrees(cam.hfov_rad) == pytest.approx(40.0, abs=1e-9)
    assert cam.focal_px == pytest.approx(320 / math.tan(math.radians(20)))
    with pytest.raises(ValueError, match="hfov_deg=180 must be in"):
        CameraModel.pinhole(640, 480, 180)


def test_ray_table_and_directions_match_exact_rays():
    for cam in (CameraModel.default(), CameraModel.evk4(dist=[-0.3, 0.1, 0, 0, 0])):
        rng = np.random.default_rng(0)
        x = rng.integers(0, cam.width, 500).astype(np.uint16)
        y = rng.integers(0, cam.height, 500).astype(np.uint16)
        exact = cam.pixel_to_ray(x, y)
        assert np.abs(cam.rays_at(x, y) - exact).max() < 1e-6
        az_d, el_d = bearing_of(cam.directions_at(x, y).astype(np.float64))
        az_e, el_e = bearing_of(exact)
        assert np.abs(az_d - az_e).max() < 1e-6 and np.abs(el_d - el_e).max() < 1e-6


def skewed_camera():
    K = CameraModel.default().K.copy()
    K[0, 1] = 3.5  # a non-zero skew, so that every term of the projection is exercised
    return CameraModel(1280, 720, K)


def test_pinhole_projection_is_K_times_the_point_and_inverts():
    for cam in (CameraModel.default(), skewed_camera()):
        rng = np.random.default_rng(4)
        pts = np.stack([rng.uniform(-0.1, 0.1, 400), rng.uniform(-0.06, 0.06, 400)], 1)
        pts = np.concatenate([pts, np.ones((400, 1))], 1) * rng.uniform(0.5, 9.0, (400, 1))
        hom = pts @ cam.K.T
        u, v = pinhole_pixels(pts[:, 0], pts[:, 1], 1.0 / pts[:, 2], *cam.intrinsics)
        assert np.allclose(u, hom[:, 0] / hom[:, 2], rtol=0, atol=1e-9)
        assert np.allclose(v, hom[:, 1] / hom[:, 2], rtol=0, atol=1e-9)
        xn, yn = pinhole_normalised(u, v, *cam.intrinsics)
        assert np.allclose(xn, pts[:, 0] / pts[:, 2], rtol=0, atol=1e3 * EPS)
        assert np.allclose(yn, pts[:, 1] / pts[:, 2], rtol=0, atol=1e3 * EPS)
    cam = CameraModel.default()  # and OpenCV's projection (which has no skew term)
    x, y, _ = cam.ray_to_pixel(pts)
    u, v = pinhole_pixels(pts[:, 0], pts[:, 1], 1.0 / pts[:, 2], *cam.intrinsics)
    assert np.allclose(u, x, rtol=0, atol=1e-9) and np.allclose(v, y, rtol=0, atol=1e-9)


def test_compiled_pinhole_rounds_as_the_numpy_one_in_float32():
    rng = np.random.default_rng(5)
    x, y = rng.uniform(-0.1, 0.1, (2, 20_000)).astype(np.float32)
    w = rng.uniform(0.2, 2.0, 20_000).astype(np.float32)
    intr = tuple(np.float32(v) for v in skewed_camera().intrinsics)
    u, v = pinhole_pixels(x, y, w, *intr)
    assert u.dtype == v.dtype == np.float32
    u_jit, v_jit = pinhole_pixels_jit(x, y, w, *intr)
    assert np.array_equal(u, u_jit) and np.array_equal(v, v_jit)
    # the contract's order: (fx * x) * w differs from fx * (x * w) somewhere in float32
    fx = intr[0]
    assert np.any(fx * x * w != fx * (x * w))


def test_separable_tables_are_the_normalised_pixel_grid():
    cam = CameraModel.default()
    xn, yn = cam.separable
    fx, _, cx, fy, cy = cam.intrinsics
    assert np.array_equal(xn, ((np.arange(cam.width) - cx) / fx).astype(np.float32))
    assert np.array_equal(yn, ((np.arange(cam.height) - cy) / fy).astype(np.float32))
    assert skewed_camera().separable is None
    assert CameraModel.evk4(dist=[-0.3, 0.1, 0, 0, 0]).separable is None


def test_ray_to_pixel_flags_rays_behind_or_off_the_sensor():
    cam = CameraModel.default()
    x, _y, valid = cam.ray_to_pixel([[0, 0, 1], [0, 0, -1], [1, 0, 1]])
    assert valid.tolist() == [True, False, False]
    assert x[0] == pytest.approx(cam.K[0, 2]) and np.isnan(x[1])


def test_yaml_layouts(tmp_path):
    cam = CameraModel.evk4(dist=[-0.1, 0.02, 0, 0, 0])
    ours = tmp_path / "meta.yaml"
    import yaml

    ours.write_text(yaml.safe_dump({"camera": cam.to_dict()}))
    back = CameraModel.from_yaml(ours)
    assert np.array_equal(back.K, cam.K) and np.array_equal(back.dist, cam.dist)

    ros = tmp_path / "ros.yaml"
    ros.write_text(
        yaml.safe_dump(
            {
                "image_width": 1280,
                "image_height": 720,
                "camera_matrix": {"rows": 3, "cols": 3, "data": cam.K.ravel().tolist()},
                "distortion_coefficients": {"data": cam.dist.tolist()},
            }
        )
    )
    assert np.array_equal(CameraModel.from_yaml(ros).K, cam.K)

    import cv2

    ocv = tmp_path / "opencv.yaml"
    fs = cv2.FileStorage(str(ocv), cv2.FILE_STORAGE_WRITE)
    fs.write("image_width", 1280)
    fs.write("image_height", 720)
    fs.write("camera_matrix", cam.K)
    fs.write("distortion_coefficients", cam.dist.reshape(1, -1))
    fs.release()
    got = CameraModel.from_yaml(ocv)
    assert np.allclose(got.K, cam.K) and np.allclose(got.dist, cam.dist)


def test_bad_calibrations_name_the_field(tmp_path):
    with pytest.raises(ValueError, match=r"K: expected a 3x3 camera matrix, got shape \(2, 2\)"):
        CameraModel(10, 10, np.eye(2))
    with pytest.raises(
        ValueError, match="dist: OpenCV takes 4, 5, 8, 12 or 14 coefficients, got 3"
    ):
        CameraModel(10, 10, np.eye(3), [0, 0, 0])
    with pytest.raises(ValueError, match=r"focal lengths must be finite and > 0"):
        CameraModel(10, 10, [[0, 0, 5], [0, 1, 5], [0, 0, 1]])
    bad = tmp_path / "cam.yaml"
    bad.write_text("camera:\n  width: 1280\n  K: [[1, 0, 0], [0, 1, 0], [0, 0, 1]]\n")
    with pytest.raises(ValueError, match=r"cam.yaml.height: missing key"):
        CameraModel.from_yaml(bad)
    with pytest.raises(ValueError, match="cannot read calibration"):
        CameraModel.from_yaml(tmp_path / "absent.yaml")
