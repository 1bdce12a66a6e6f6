import math

import numpy as np
import pytest

from er_core.camera import CameraModel
from er_core.config import ConfigError, from_mapping, to_mapping
from er_core.events import make_events
from er_core.pose import PoseTrack
from er_core.sage import SageConfig, SceneMemory
from er_core.sage.anchoring import world_directions, world_directions_numpy
from er_core.sage.cells import OFFSET
from er_core.sage.config import HotPixelConfig
from er_core.sage.grid import PolarGrid, SphereGrid
from er_core.sage.hotpixels import HotPixelMap


def test_sphere_cells_have_equal_solid_angle():
    grid = SphereGrid((-math.pi, math.pi), (math.radians(-10), math.radians(70)), math.radians(0.5))
    sa = grid.solid_angle_sr(np.arange(grid.size))
    full_rows = grid.row_el_rad + 0.5 * grid.cell_rad <= grid.el1
    row = np.searchsorted(grid.row_offset, np.arange(grid.size), side="right") - 1
    sa = sa[full_rows[row]]
    assert sa.max() / sa.min() < 1.05  # within rounding of the per-row cell count
    # azimuth width grows as 1 / cos(el)
    assert grid.row_cells[-1] < 0.4 * grid.row_cells[np.argmin(np.abs(grid.row_el_rad))]
    total = (math.sin(grid.el1) - math.sin(grid.el0)) * 2 * math.pi
    assert grid.solid_angle_sr(np.arange(grid.size)).sum() == pytest.approx(total, rel=1e-9)


def test_sphere_index_centre_round_trip_and_outside():
    grid = SphereGrid(
        (math.radians(-45), math.radians(45)),
        (math.radians(-3), math.radians(15)),
        math.radians(0.03),
    )
    idx = np.arange(0, grid.size, 997)
    az, el = grid.center(idx)
    assert np.array_equal(grid.index(az, el), idx)
    out = grid.index(np.radians([50.0, 0.0, 0.0]), np.radians([0.0, 16.0, -4.0]))
    assert out.tolist() == [-1, -1, -1]


def test_field_across_the_back_wraps():
    grid = SphereGrid((math.radians(150), math.radians(210)), (0.0, 0.1), math.radians(1.0))
    idx = grid.index(np.radians([179.5, -179.5, 0.0]), np.array([0.05, 0.05, 0.05]))
    assert idx[0] >= 0 and idx[1] == idx[0] + 1 and idx[2] == -1
    polar = PolarGrid((math.radians(150), math.radians(210)), (0.0, 0.1), math.radians(1.0))
    assert polar.n_az == 60 and polar.index(np.radians([-179.5]), np.array([0.05]))[0] % 60 == 30


def test_polar_grid_orientation():
    g = PolarGrid((0.0, math.radians(10)), (0.0, math.radians(5)), math.radians(1.0))
    assert g.shape == (5, 10)
    # row 0 is the top (highest elevation), column 0 the lowest azimuth
    assert g.index(np.radians([0.5]), np.radians([4.5]))[0] == 0
    assert g.index(np.radians([9.5]), np.radians([0.5]))[0] == 49


@pytest.mark.parametrize("dist", [None, [-0.3, 0.1, 0.0, 0.0, 0.0]])
def test_compiled_rotation_equals_numpy_reference(dist):
    cam = CameraModel.evk4(dist=dist)
    rng = np.random.default_rng(1)
    n = 4000
    ev = make_events(
        np.sort(rng.integers(0, 10_000, n)),
        rng.integers(0, cam.width, n),
        rng.integers(0, cam.height, n),
        0,
    )
    poses = PoseTrack.from_gimbal([0, 10_000], [0.0, 0.3], [0.0, 0.1])
    edges, R = poses.sub_window_rotations(0, 10_000, 250)
    fast = world_directions(cam, ev, edges, R)
    ref = world_directions_numpy(cam.directions_at(ev["x"], ev["y"]), ev["t"], edges, R)
    assert np.allclose(fast, ref, atol=1e-6)


def test_hot_pixel_map_learns_isolated_spikes_only():
    w, h = 64, 48
    hp = HotPixelMap(w, h, HotPixelConfig.default())
    rng = np.random.default_rng(2)
    for _ in range(10):
        noise = rng.integers(0, w * h, 300)
        spike = np.full(40, 10 * w + 10)  # one pixel firing 40 times
        blob = np.repeat([20 * w + 30, 20 * w + 31, 21 * w + 30, 21 * w + 31], 12)  # 2x2 blob
        hp.update(np.concatenate([noise, spike, blob]))
    assert hp.mask[10 * w + 10]
    assert not hp.mask[20 * w + 30]
    assert hp.n_hot == 1


def test_config_errors_name_the_dotted_path():
    data = to_mapping(SageConfig.default())
    data["grid"]["cel_deg"] = 0.1
    with pytest.raises(ConfigError, match=r"sage\.grid\.cel_deg: unknown key"):
        from_mapping(SageConfig, data, "sage")
    data = to_mapping(SageConfig.default())
    del data["proposal"]["min_support"]
    with pytest.raises(ConfigError, match=r"sage\.proposal\.min_support: missing key"):
        from_mapping(SageConfig, data, "sage")
    data = to_mapping(SageConfig.default())
    data["persistence"]["bin_us"] = "10ms"
    with pytest.raises(ConfigError, match=r"sage\.persistence\.bin_us: expected an integer"):
        from_mapping(SageConfig, data, "sage")
    data = to_mapping(SageConfig.default())
    data["persistence"]["n_bins"] = 40
    with pytest.raises(ConfigError, match=r"n_bins=40 must be in \[1, 32\]"):
        from_mapping(SageConfig, data, "sage")


def test_memory_uses_its_config():
    cfg = from_mapping(
        SageConfig,
        {
            **to_mapping(SageConfig.default()),
            "grid": {
                "cell_deg": 0.1,
                "field_az_deg": [-10.0, 10.0],
                "field_el_deg": [0.0, 5.0],
                "coarse_deg": 0.5,
            },
        },
    )
    mem = SceneMemory(CameraModel.default(), cfg)
    assert mem.coarse.shape == (10, 40)
    assert mem.grid.n_rows == 50


def test_compiled_clustering_matches_box_filter_dilate_and_connected_components():
    from er_core.sage.clustering import Scratch, cluster_cells, cluster_cells_numpy

    rng = np.random.default_rng(7)
    cw, ch = 120, 70
    scratch = Scratch()
    for n, box, thr in ((2000, 3, 4.0), (6000, 2, 3.0), (15000, 3, 8.0), (500, 1, 1.0)):
        lin = np.concatenate([rng.integers(0, cw * ch, n), np.full(40, 35 * cw + 60)])
        fast, n_fast, seeds_f, _ = cluster_cells(lin, cw, ch, box, thr, scratch)
        ref, n_ref, seeds_r, _ = cluster_cells_numpy(lin, cw, ch, box, thr)
        assert n_fast == n_ref and np.array_equal(seeds_f, seeds_r)
        assert np.array_equal(fast > 0, ref > 0)
        pairs = np.unique(np.stack([fast[ref > 0], ref[ref > 0]]), axis=1)
        assert pairs.shape[1] == n_ref  # the same partition, numbered differently
        # the scratch buffers are restored for the next window
        assert not scratch.count.any() and not scratch.label.any() and (scratch.slot == -1).all()


def test_cells_near_equals_brute_force():
    for field_az in ((-math.pi, math.pi), (math.radians(-45), math.radians(45))):
        g = PolarGrid(field_az, (math.radians(-10), math.radians(30)), math.radians(0.25))
        for az, el, r in ((0.0, 0.05, 0.12), (math.radians(179), 0.3, 0.1), (0.7, 0.5, 0.2)):
            ray = np.array(
                [math.cos(el) * math.sin(az), -math.sin(el), math.cos(el) * math.cos(az)]
            )
            brute = np.flatnonzero(g.rays_W @ ray >= math.cos(r))
            assert np.array_equal(np.sort(g.cells_near(ray, r)), brute)


def test_compiled_explain_and_absorb_equal_numpy_references():
    from er_core.sage.cells import (
        absorb_events,
        absorb_events_numpy,
        explain_events,
        explain_events_numpy,
    )

    rng = np.random.default_rng(9)
    n_cells, n_coarse, n = 4000, 300, 6000
    b_first, nb = 50, 10
    state = (np.uint64(OFFSET) + rng.integers(30, 50, n_cells).astype(np.uint64)) << np.uint64(32)
    state |= rng.integers(0, 2**32, n_cells).astype(np.uint64)
    state[:500] = 0  # never fired
    obs = (np.uint64(OFFSET) + rng.integers(40, 50, n_coarse).astype(np.uint64)) << np.uint64(32)
    obs |= rng.integers(0, 2**32, n_coarse).astype(np.uint64)
    protect = np.where(rng.random(n_cells) < 0.1, OFFSET + rng.integers(45, 60, n_cells), 0)
    protect = protect.astype(np.int32)
    cells = rng.integers(-50, n_cells, n)
    coarse = np.where(cells >= 0, rng.integers(-5, n_coarse, n), -1)
    bounds = np.concatenate([[0], np.sort(rng.integers(0, n, nb - 1)), [n]])
    moving = rng.random(nb) < 0.7
    hot = rng.random(n) < 0.05
    args = (cells, coarse, bounds, state, obs, protect, moving, hot, b_first, 32, 0.5, 3)
    for a, b in zip(explain_events(*args), explain_events_numpy(*args), strict=True):
        assert np.array_equal(a, b)
    s1, s2 = state.copy(), state.copy()
    c1, c2 = np.zeros(n_cells, np.float32), np.zeros(n_cells, np.float32)
    absorb_events(s1, c1, cells, bounds, protect, hot, b_first, b_first + nb - 1, 2.0)
    absorb_events_numpy(s2, c2, cells, bounds, protect, hot, b_first, b_first + nb - 1, 2.0)
    assert np.array_equal(s1, s2) and np.allclose(c1, c2)


def test_regression_noise_in_the_support_does_not_grow_a_tiny_targets_box():
    """Bug: background events caught in the dilated seed region grew 3x2 px targets' boxes
    by 2-4 px per side, so their IoU with the truth fell below 0.3."""
    from er_core.sage.config import ProposalConfig
    from er_core.sage.proposal import find_components

    rng = np.random.default_rng(10)
    target = np.stack([rng.integers(600, 603, 120), rng.integers(300, 302, 120)])
    noise = np.stack([rng.integers(596, 607, 8), rng.integers(296, 306, 8)])
    far = np.stack([rng.integers(0, 1280, 500), rng.integers(0, 720, 500)])
    uv = np.concatenate([target, noise, far], axis=1).astype(np.float32)
    (comp,) = find_components(uv, 1280, 720, ProposalConfig.default())
    assert comp.bbox == (600, 300, 603, 302)


@pytest.mark.parametrize("field_deg", [(-180.0, 180.0), (150.0, 210.0), (-45.0, 45.0)])
def test_compiled_bearing_cells_equal_the_grids(field_deg):
    from er_core.sage.cells import bearing_cells

    fa = tuple(math.radians(v) for v in field_deg)
    fe = (math.radians(-10), math.radians(30))
    g, p = SphereGrid(fa, fe, math.radians(0.03)), PolarGrid(fa, fe, math.radians(0.25))
    rng = np.random.default_rng(11)
    az = rng.uniform(-math.pi, math.pi, 20000).astype(np.float32)
    el = rng.uniform(-0.3, 0.7, 20000).astype(np.float32)
    cells, coarse = bearing_cells(g, p, az, el)
    assert np.array_equal(cells, g.index(az, el)) and np.array_equal(coarse, p.index(az, el))


def test_compiled_readout_add_equals_numpy_reference():
    from er_core.sage.readout import readout_add, readout_add_numpy

    rng = np.random.default_rng(12)
    n, m = 5000, 300
    coarse = rng.integers(-20, m, n)
    flags = [rng.random(n) < f for f in (0.6, 0.1, 0.05)]
    a = [np.zeros(m, np.float32) for _ in range(3)]
    b = [np.zeros(m, np.float32) for _ in range(3)]
    readout_add(coarse, *flags, 0.5, *a)
    readout_add_numpy(coarse, *flags, 0.5, *b)
    assert all(np.allclose(x, y) for x, y in zip(a, b, strict=True))


def test_compiled_projection_equals_numpy_reference():
    from er_core.sage.canvas import project_pinhole, project_selected

    rng = np.random.default_rng(13)
    dirs = rng.normal(size=(3, 3000)).astype(np.float32)
    dirs[2] += 3.0
    dirs[2, :50] = -1.0  # behind the camera
    idx = np.sort(rng.choice(3000, 1200, replace=False))
    R = PoseTrack.from_gimbal([0, 1], [0.1, 0.1], [0.05, 0.05]).at([0])[0]
    intr = CameraModel.default().intrinsics
    a, b = project_selected(dirs, idx, R, intr), project_pinhole(dirs[:, idx], R, intr)
    assert np.isnan(a[:, idx < 50]).all() and (idx < 50).any()
    assert np.array_equal(a, b, equal_nan=True)  # one formula, one rounding order
    # projection and pixel rounding fused: exactly the two passes composed
    from er_core.sage.canvas import canvas_cells, canvas_cells_projected

    fused = canvas_cells_projected(dirs, idx, R, intr, 1280, 720, 2, 4096)
    apart = canvas_cells(a, 1280, 720, 2, 4096)
    for x, y in zip(fused[:4], apart[:4], strict=True):
        assert np.array_equal(x, y)
    assert fused[4] == apart[4]


def test_trimmed_span_is_the_inverted_cdf_quantile_pair():
    from er_core.sage.proposal import _trimmed_span

    rng = np.random.default_rng(3)
    for n in (1, 5, 19, 20, 21, 99, 100, 101, 1000, 1237):
        v = rng.integers(0, 1280, n)
        for trim in (0.0, 0.05, 0.1, 0.25):
            if trim == 0 or n < 20:
                want = (int(v.min()), int(v.max()) + 1)
            else:
                lo, hi = np.quantile(v, [trim, 1 - trim], method="inverted_cdf")
                want = (int(lo), int(hi) + 1)
            assert _trimmed_span(v, trim) == want, (n, trim)


@pytest.mark.parametrize("cell_px", [2, 3])
def test_compiled_canvas_cells_equal_numpy_reference(cell_px):
    from er_core.sage.canvas import canvas_cells, canvas_cells_numpy

    rng = np.random.default_rng(21)
    n = 20_000
    uv = np.stack([rng.uniform(-900, 2200, n), rng.uniform(-300, 1100, n)]).astype(np.float32)
    uv[:, 7::97] = np.nan  # behind the camera
    uv[0, 11::301] = np.inf
    uv[:, 5] = (-0.5, 719.49997)  # rounding at a half pixel, in float32 as the reference
    for cap in (4096, 1500):  # uncapped, and a canvas cap inside the events' extent
        a = canvas_cells(uv, 1280, 720, cell_px, cap)
        b = canvas_cells_numpy(uv, 1280, 720, cell_px, cap)
        for x, y in zip(a[:4], b[:4], strict=True):
            assert np.array_equal(x, y)
        assert a[4] == b[4]
    assert canvas_cells(np.full((2, 4), np.nan, np.float32), 1280, 720, 2, 4096) is None
    far = np.full((2, 4), 9000.0, np.float32)  # every event beyond the canvas cap
    assert canvas_cells(far, 1280, 720, 2, 4096) is None
    assert canvas_cells_numpy(far, 1280, 720, 2, 4096) is None


def test_compiled_spike_pixels_equal_numpy_reference_and_restore_the_scratch():
    from er_core.sage.hotpixels import _spike_pixels_jit, spike_pixels_numpy

    w, h = 64, 48
    rng = np.random.default_rng(5)
    pix = rng.integers(0, w * h, 30_000)  # ~10 events per pixel: background
    spikes = np.array([0, w - 1, w * h - 1, 10 * w + 20])  # corners have 3 neighbours
    pix = np.concatenate([pix, np.repeat(spikes, 200), np.repeat(11 * w + 20, 15)])
    counts = np.zeros(w * h, np.int32)
    got = _spike_pixels_jit(pix, w, h, 8, 6.0, counts)
    assert np.array_equal(got, spike_pixels_numpy(pix, w, h, 8, 6.0))
    assert set(spikes) <= set(got.tolist())
    assert not counts.any()


def test_persistence_ratio_equals_the_explanations_prior():
    """Two formulations of the same ratio: the queries' (aligned uint32 rings) and the
    explain pass's (packed uint64 state)."""
    from er_core.sage.cells import explain_events_numpy, persistence_ratio

    rng = np.random.default_rng(14)
    n_cells, n_coarse, n, b_first = 3000, 200, 4000, 60
    state = (np.uint64(OFFSET) + rng.integers(20, 60, n_cells).astype(np.uint64)) << np.uint64(32)
    state |= rng.integers(0, 2**32, n_cells).astype(np.uint64)
    state[:300] = 0  # never fired
    obs = (np.uint64(OFFSET) + rng.integers(30, 60, n_coarse).astype(np.uint64)) << np.uint64(32)
    obs |= rng.integers(0, 2**32, n_coarse).astype(np.uint64)
    cells, coarse = rng.integers(0, n_cells, n), rng.integers(0, n_coarse, n)
    bounds = np.array([0, n])  # one bin: the prior is read at b_first - 1
    none = np.zeros(n_cells, np.int32)
    for n_bins, min_obs in ((32, 3), (12, 5)):
        p, known, _ = explain_events_numpy(
            cells, coarse, bounds, state, obs, none, np.ones(1, bool), np.zeros(n, bool),
            b_first, n_bins, 0.5, min_obs,
        )  # fmt: skip
        p2, known2 = persistence_ratio(state, obs, cells, coarse, b_first - 1, n_bins, min_obs)
        assert np.array_equal(p, p2) and np.array_equal(known, known2)
        assert 0 < known.mean() < 1 and 0 < p.mean() < 1


def test_coverage_in_view_reaches_half_a_cell_past_the_image():
    from er_core.sage.coverage import in_view

    cam = CameraModel.default()
    pad = 3.0
    cy = cam.intrinsics[4]
    x = np.array([640.0, -pad + 0.01, -pad - 0.01, cam.width - 1 + pad - 0.01, cam.width + pad])
    rays = cam.pixel_to_ray(x, np.full(x.size, cy))
    rays = np.concatenate([rays, -rays[:1]])  # and one behind the camera
    R = PoseTrack.from_gimbal([0, 1], [0.4, 0.4], [0.1, 0.1]).at([0])[0]
    rays_W = rays @ R.T
    assert in_view(rays_W, R, cam, pad).tolist() == [True, True, False, True, False, False]
