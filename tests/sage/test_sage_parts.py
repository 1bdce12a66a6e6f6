import math

import numpy as np
import pytest

from er_core.camera import CameraModel
from er_core.config import ConfigError, from_mapping, to_mapping
from er_core.events import make_events
from er_core.pose import PoseTrack
from er_core.sage import SageConfig, SceneMemory
from er_core.sage.anchoring import (
    anchor_events,
    bearings_of_directions,
    world_directions,
    world_directions_numpy,
)
from er_core.sage.cells import NEVER, OFFSET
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
    fast, pix, az, el = anchor_events(cam, ev, edges, R)
    ref = world_directions_numpy(cam.directions_at(ev["x"], ev["y"]), ev["t"], edges, R)
    assert np.allclose(fast, ref, atol=1e-6)
    assert np.array_equal(world_directions(cam, ev, edges, R), fast)
    # the fused pixel index and bearings: bit for bit numpy's
    assert pix.dtype == np.int32 and np.array_equal(pix, ev["y"].astype(np.int32) * 1280 + ev["x"])
    ref_az, ref_el = bearings_of_directions(fast)
    assert np.array_equal(az, ref_az) and np.array_equal(el, ref_el)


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


def _random_observed_rings(rng, n_cells, n_coarse):
    """Packed observed rings (newest slots 30-39) and coarse slot counts (40-59)."""

    def ring(n):
        s = (np.uint64(OFFSET) + rng.integers(30, 40, n).astype(np.uint64)) << np.uint64(32)
        s |= rng.integers(0, 2**32, n).astype(np.uint64)
        s[: n // 8] = 0  # never fired
        return s

    return (
        ring(n_cells),
        ring(n_cells),
        rng.integers(40, 60, n_coarse),
        rng.integers(0, 60, n_coarse),
    )


def test_compiled_observed_explain_and_absorb_equal_numpy_references():
    from er_core.sage.cells import (
        absorb_observed,
        absorb_observed_numpy,
        explain_observed,
        explain_observed_numpy,
        grid_args,
        neighbour_cells,
        observed_cells,
    )

    rng = np.random.default_rng(11)
    g = SphereGrid((-0.05, 0.05), (0.0, 0.02), math.radians(0.03))  # ~1,900 fine cells
    pg = PolarGrid((-0.05, 0.05), (0.0, 0.02), math.radians(0.25))
    n, b_first, nb = 6000, 50, 10
    az = rng.uniform(-0.051, 0.051, n).astype(np.float32)
    el = rng.uniform(-0.001, 0.021, n).astype(np.float32)
    cells, coarse = observed_cells(g, pg, az, el)
    state, still, n_moving, n_still = _random_observed_rings(rng, g.size, pg.size)
    protect = np.where(rng.random(g.size) < 0.1, OFFSET + rng.integers(45, 60, g.size), 0)
    protect = protect.astype(np.int32)
    bounds = np.concatenate([[0], np.sort(rng.integers(0, n, nb - 1)), [n]])
    moving = rng.random(nb) < 0.6
    still_bins = ~moving & (rng.random(nb) < 0.7)
    hot = rng.random(n) < 0.05
    rest = (bounds, state, still, n_moving, n_still, protect, moving, hot, b_first, 32, 0.5, 3,
            0.25)  # fmt: skip
    got = explain_observed(cells, coarse, az, el, grid_args(g, pg, 0.3), *rest)
    want = explain_observed_numpy(cells, coarse, *neighbour_cells(g, pg, az, el, 0.3), *rest)
    for a, b in zip(got, want, strict=True):
        assert np.array_equal(a, b)
    # without the prior only the explanation, the same (the neighbour read where it may help)
    lean = explain_observed(cells, coarse, az, el, grid_args(g, pg, 0.3), *rest, prior=False)
    assert lean[0] is None and lean[1] is None and np.array_equal(lean[2], got[2])
    # a subset of the events (sorted indices, the bins' bounds within it) gets its values
    sub = np.flatnonzero(rng.random(n) < 0.3)
    part = explain_observed(cells[sub], coarse[sub], az[sub], el[sub], grid_args(g, pg, 0.3),
                            np.searchsorted(sub, bounds), *rest[1:7], hot[sub],
                            *rest[8:])  # fmt: skip
    for a, b in zip(part, got, strict=True):
        assert np.array_equal(a, b[sub])
    assert got[2].any() and not got[2].all()
    no_alt = explain_observed(cells, coarse, az, el, grid_args(g, pg, 0.0), *rest)
    assert (got[2] & ~no_alt[2]).any() and not (no_alt[2] & ~got[2]).any()  # it only adds
    n_cells, n_coarse = g.size, pg.size
    # absorb: a booked chunk (bit k of win_* = the coarse cell observed in bin k)
    win_moving = rng.integers(0, 2**nb, n_coarse).astype(np.uint64)
    win_still = rng.integers(0, 2**nb, n_coarse).astype(np.uint64)
    out = []
    for fn in (absorb_observed, absorb_observed_numpy):
        s1, s2, lb = state.copy(), still.copy(), np.zeros(n_cells, np.int32)
        cnt = np.zeros(n_cells, np.float32)
        fn(s1, s2, lb, cnt, cells, coarse, bounds, hot, n_moving, n_still, win_moving, win_still,
           moving, still_bins, b_first, 2.0)  # fmt: skip
        out.append((s1, s2, lb, cnt))
    for a, b in zip(*out, strict=True):
        assert np.array_equal(a, b)
    assert not np.array_equal(out[0][0], state) and not np.array_equal(out[0][1], still)


def test_observed_slots_count_the_coarse_cells_observed_bins():
    """Closed form: a cell firing in bins 0 and 2 of a chunk in which its coarse cell was
    observed in bins 0, 2 and 3 (4 observed bins before) sits at slots 5 and 6, newest 6."""
    from er_core.sage.cells import absorb_observed, ring_ratio, unpack_state

    state, still = np.zeros(1, np.uint64), np.zeros(1, np.uint64)
    lb, cnt = np.zeros(1, np.int32), np.zeros(1, np.float32)
    n_moving = np.array([4 + 3])  # after booking the chunk
    win = np.array([0b1101], np.uint64)
    cells, coarse = np.array([0, 0]), np.array([0, 0])
    bounds = np.array([0, 1, 1, 2, 2])  # one event in bin 0, one in bin 2
    moving = np.ones(4, bool)
    absorb_observed(state, still, lb, cnt, cells, coarse, bounds, np.zeros(2, bool), n_moving,
                    np.zeros(1, np.int64), win, np.zeros(1, np.uint64), moving, ~moving, 100,
                    1.0)  # fmt: skip
    last, bits = unpack_state(state)
    assert last[0] == 6 and bits[0] == 0b11  # slots 6 and 5
    assert ring_ratio(state, n_moving, 32)[0] == pytest.approx(2 / 7)
    assert lb[0] + NEVER == 102 and cnt[0] == 2.0


def test_neighbour_cells_are_across_the_nearer_edge_within_the_margin():
    from er_core.sage.cells import bearing_cells, neighbour_cells, observed_cells

    g = SphereGrid((-math.pi, math.pi), (math.radians(-10), math.radians(30)), math.radians(0.03))
    p = PolarGrid((-math.pi, math.pi), (math.radians(-10), math.radians(30)), math.radians(1.0))
    rng = np.random.default_rng(3)
    az = rng.uniform(-math.pi, math.pi, 20000).astype(np.float32)
    el = rng.uniform(math.radians(-9.9), math.radians(29.9), 20000).astype(np.float32)
    alt, alt_coarse = neighbour_cells(g, p, az, el, 0.3)
    cells, _ = observed_cells(g, p, az, el)
    assert np.array_equal(cells, g.index(az, el))
    own = g.index(az, el)
    # distance to the nearer row / column edge, in cells
    rf = (el - np.float32(g.el0)) / np.float32(g.cell_rad)
    row = rf.astype(np.int64)
    cf = ((az - np.float32(g.az0)) * g.row_scale32[row]).astype(np.float64)
    fr, fc = rf - row, cf - np.floor(cf)
    d_row, d_col = np.minimum(fr, 1 - fr), np.minimum(fc, 1 - fc)
    near = np.minimum(d_row, d_col) < 0.3
    assert np.array_equal(alt >= 0, near)
    # alt is the cell a bearing just across that edge falls in
    eps = 0.05  # of a cell: well past float32 rounding, far from the other edge
    by_row = near & (d_row <= d_col)
    el2 = el + np.where(fr < 0.5, -(fr + eps), 1 - fr + eps) * g.cell_rad
    az2 = az + np.where(fc < 0.5, -(fc + eps), 1 - fc + eps) / g.row_scale32[row]
    want = np.where(by_row, g.index(az, el2), g.index(az2, el))
    assert np.array_equal(alt[near], want[near])
    assert np.all(alt[near] != own[near])
    # ... and its coarse cell is the one the cell's own events are booked in
    c_az, c_el = g.center(alt[near])
    assert np.array_equal(alt_coarse[near], bearing_cells(g, p, c_az, c_el, of_cell=True)[1])


def test_still_bins_start_once_the_camera_has_settled():
    """A slew that ends at 100 ms: bins count as still from the one whose closing edge is
    ``still_settle_us`` (50 ms) past the slew's end, i.e. from bin 14 (140-150 ms)."""
    cam = CameraModel.default()
    t = np.arange(0, 200_001, 1000)
    yaw = np.where(t < 100_000, np.radians(5.0) * (t - 100_000) / 100_000, 0.0)
    poses = PoseTrack.from_gimbal(t, yaw, np.zeros(t.size))
    mem = SceneMemory(cam)
    none = make_events([], [], [], [])
    first = mem.anchor(none, poses.slice(0, 100_000), 0, 100_000)
    second = mem.anchor(none, poses.slice(100_000, 200_000), 100_000, 200_000)
    assert not first.still_bins.any() and first.moving_bins.all()
    assert second.still_bins.tolist() == [False] * 4 + [True] * 6


def test_a_lone_event_in_a_still_bin_does_not_fire_the_still_ring():
    from er_core.sage.cells import absorb_observed

    def still_ring_after(n_events):
        state, still = np.zeros(1, np.uint64), np.zeros(1, np.uint64)
        lb, cnt = np.zeros(1, np.int32), np.zeros(1, np.float32)
        cells = np.zeros(n_events, np.int64)
        absorb_observed(state, still, lb, cnt, cells, cells.copy(), np.array([0, n_events]),
                        np.zeros(n_events, bool), np.zeros(1, np.int64), np.array([5]),
                        np.zeros(1, np.uint64), np.array([1], np.uint64), np.array([False]),
                        np.array([True]), 7, 1.0)  # fmt: skip
        assert state[0] == 0  # nothing in the moving ring
        return still[0]

    assert still_ring_after(1) == 0
    assert still_ring_after(2) != 0 and still_ring_after(3) == still_ring_after(2)


def test_compiled_component_grouping_equals_numpy():
    """The proposal's labelling and counting sort: ev_label[inside] = cell_label, its
    bincount, and the kept components' events stably sorted by label."""
    from er_core.sage.proposal import _label_events_jit, _members_jit

    rng = np.random.default_rng(21)
    inside = rng.random(3000) < 0.7
    cell_label = rng.integers(0, 9, int(inside.sum()))
    ev_label, support = _label_events_jit(inside, cell_label, 9)
    want = np.zeros(inside.size, np.int64)
    want[inside] = cell_label
    assert np.array_equal(ev_label, want)
    assert np.array_equal(support, np.bincount(want, minlength=9))
    keep = np.zeros(9, bool)
    keep[[2, 5, 6]] = True
    order, starts = _members_jit(ev_label, keep, support)
    idx = np.flatnonzero(keep[ev_label])
    assert np.array_equal(order, idx[np.argsort(ev_label[idx], kind="stable")])
    for lab in (2, 5, 6):
        assert np.array_equal(order[starts[lab] : starts[lab] + support[lab]],
                              np.flatnonzero(ev_label == lab))  # fmt: skip
