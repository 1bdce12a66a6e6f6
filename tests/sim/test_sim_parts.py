"""Simulator parts: kernels vs their references, gimbal dynamics, sensor, configs, scenarios."""

from __future__ import annotations

import math

import numpy as np
import pytest
from sim_helpers import EMPTY_SCENE, deg, hover_scenario, replace

from er_core.config import ConfigError
from er_core.events import EVENTS_DTYPE, make_events
from er_core.sim import SyntheticWorld, load_scenario
from er_core.sim.config import SCENARIO_DIR, GimbalConfig
from er_core.sim.edges import (
    TRIANGLE,
    edge_events_kernel,
    edge_events_reference,
    edge_jobs,
    edge_jobs_reference,
    silhouette_kernel,
    silhouette_reference,
)
from er_core.sim.gimbal import GimbalModel, track_axis
from er_core.sim.pulses import pulse_kernel, pulse_passes, pulse_reference
from er_core.sim.readout import (
    counting_sort,
    pack,
    refractory_pack_kernel,
    refractory_reference,
    unpack,
)
from er_core.sim.scan import make_scan
from er_core.sim.sensor import noise_kernel, noise_reference, rate_limit


# ----------------------------------------------------------------------------- kernels
def test_edge_kernel_matches_numpy_reference_bit_for_bit():
    rng = np.random.default_rng(0)
    J = 200
    seg = rng.uniform(-20, 120, (J, 8))
    t_a = rng.uniform(0, 900, J)
    dt = np.full(J, 100.0)
    counts = rng.integers(0, 50, J).astype(np.int64)
    pol = rng.integers(0, 2, J).astype(np.uint8)
    blur = rng.uniform(0, 3, J)
    free = (rng.random(J) < 0.3).astype(np.uint8)  # area jobs draw a second word per event
    raw = rng.bit_generator.random_raw(int(counts.sum() + counts[free == 1].sum()))
    acc_on = rng.integers(30000, 65537, (90, 100)).astype(np.uint32)
    acc_off = rng.integers(30000, 65537, (90, 100)).astype(np.uint32)
    out = np.empty(counts.sum(), np.uint64)
    kept = np.zeros(J, np.int64)
    args = (seg, t_a, dt, counts, pol, blur, free, np.zeros(J), raw, acc_on, acc_off, 30.0,
            1000.0)  # fmt: skip
    m = edge_events_kernel(*args, out, kept)
    ref, ref_kept = edge_events_reference(*args)
    assert 0 < m < counts.sum()  # some fell outside the sensor or were thinned
    assert np.array_equal(out[:m], ref) and np.array_equal(kept, ref_kept)


def test_crossing_timed_edge_and_outline_kernels_match_their_references_bit_for_bit():
    """Crossing times (levels > 0), with window ends close enough that some events move
    by whole pixels into the window and some keep their sweep time; the same random bits
    keep the same events as the sweep-timed run (only times and, at the ends, pixels move)."""
    rng = np.random.default_rng(1)
    J = 300
    seg = rng.uniform(-20, 120, (J, 8))
    seg[:100, 4:] = seg[:100, :4] + rng.normal(0, 2, (100, 4))  # slow: crossings leave
    t_a = rng.uniform(0, 900, J)
    dt = np.full(J, 100.0)
    counts = rng.integers(0, 50, J).astype(np.int64)
    pol = rng.integers(0, 2, J).astype(np.uint8)
    blur = rng.uniform(0, 3, J)
    free = (rng.random(J) < 0.1).astype(np.uint8)
    levels = np.where(rng.random(J) < 0.8, rng.uniform(0.2, 6.0, J), 0.0)
    raw = rng.bit_generator.random_raw(int(counts.sum() + counts[free == 1].sum()))
    acc_on = rng.integers(30000, 65537, (90, 100)).astype(np.uint32)
    acc_off = rng.integers(30000, 65537, (90, 100)).astype(np.uint32)
    runs = {}
    for name, lv in (("crossing", levels), ("sweep", np.zeros(J))):
        out, kept = np.empty(counts.sum(), np.uint64), np.zeros(J, np.int64)
        args = (seg, t_a, dt, counts, pol, blur, free, lv, raw, acc_on, acc_off, 30.0, 1000.0)
        m = edge_events_kernel(*args, out, kept)
        ref, ref_kept = edge_events_reference(*args)
        assert np.array_equal(out[:m], ref) and np.array_equal(kept, ref_kept)
        runs[name] = ([a.astype(np.int64) for a in unpack(ref)], kept)
    (t, x, y, _), kept = runs["crossing"]
    (t0, x0, y0, _), kept0 = runs["sweep"]
    assert np.array_equal(kept, kept0) and (t >= 0).all() and (t < 1000).all()
    moved = (x != x0) | (y != y0)
    assert 0 < moved.sum() < 0.2 * t.size  # only crossings that left the window moved
    assert (np.abs(x - x0) + np.abs(y - y0))[moved].max() <= 8
    timed = np.repeat((levels > 0) & (free == 0), kept)  # the kept events' jobs
    assert np.array_equal(t[~timed], t0[~timed]) and (t[timed] != t0[timed]).mean() > 0.9
    # outlines: the same time model on ellipses
    job = np.column_stack([
        rng.uniform(10, 90, 64), rng.uniform(10, 80, 64), rng.normal(0, 3, 64),
        rng.normal(0, 3, 64), rng.uniform(0.5, 6, 64), rng.uniform(0.5, 3, 64),
        rng.uniform(0, 900, 64), np.full(64, 100.0),
    ])  # fmt: skip
    side = (np.arange(64) % 2).astype(np.uint8)
    c = rng.integers(0, 80, 64).astype(np.int64)
    raw = rng.bit_generator.random_raw(int(c.sum()))
    args = (job, side, pol[:64], c, blur[:64], levels[:64], raw, acc_on, acc_off, 30.0, 1000.0)
    out, kept = np.empty(c.sum(), np.uint64), np.zeros(64, np.int64)
    m = silhouette_kernel(*args, out, kept)
    ref, ref_kept = silhouette_reference(*args)
    assert m > 1000 and np.array_equal(out[:m], ref) and np.array_equal(kept, ref_kept)


def test_a_swept_edge_fires_at_the_pixel_crossing_rate():
    """A vertical edge (60 px, dL 0.8, the default PSF) crossing columns at v = 215 px/s
    (2 deg/s through the 30 mm lens): with crossing timing every column fires its levels
    at the same ramp positions, so the event count series has its line at v (and its
    harmonics); with sweep timing its spectrum is flat. Kept events are the same."""
    v_px_s, window_us = 2.0 * math.pi / 180 / 0.162e-3, 100_000
    seg = np.array([[100.0, 20.0, 100.0, 80.0, 0, 20.0, 0, 80.0]])
    seg[0, [4, 6]] = 100.0 + v_px_s * window_us * 1e-6
    c_lo, dL = 0.19, 0.8
    counts = np.array([round(60 * v_px_s * 0.1 * dL / c_lo)], np.int64)  # the expected count
    acc = np.full((100, 200), int(65536 * c_lo / 0.25), np.uint32)
    raw = np.random.default_rng(2).bit_generator.random_raw(int(counts[0]))
    lines = {}
    for name, lv in (("crossing", dL / c_lo), ("sweep", 0.0)):
        args = (seg, np.zeros(1), np.array([1.0 * window_us]), counts, np.zeros(1, np.uint8),
                np.array([TRIANGLE * 0.6]), np.zeros(1, np.uint8), np.array([lv]), raw, acc,
                acc, 30.0, 1.0 * window_us)  # fmt: skip
        t, _, _, _ = unpack(edge_events_reference(*args)[0])
        series = np.bincount(t.astype(np.int64) // 100, minlength=1000).astype(float)  # 10 kHz
        p = np.abs(np.fft.rfft((series - series.mean()) * np.hanning(1000))) ** 2
        f_hz = np.fft.rfftfreq(1000, 1e-4)
        band = (f_hz >= 40) & (f_hz <= 800)
        k = np.argmin(np.abs(f_hz - v_px_s))
        lines[name] = (p[k - 1 : k + 2].max() / np.median(p[band]), f_hz, p, band)
    ratio, f_hz, p, band = lines["crossing"]
    assert ratio > 50 and lines["sweep"][0] < 10
    # the band's strongest line is a harmonic of v, within a 10 Hz bin
    top = f_hz[band][np.argmax(p[band])]
    assert abs(top - v_px_s * round(top / v_px_s)) <= 10.0


def test_edge_jobs_match_numpy_reference_bit_for_bit():
    """Swept segments over 7 sub-steps: some leave the image, some are behind the camera,
    one has zero length (NaN normal) and one does not move (no events)."""
    rng = np.random.default_rng(4)
    k, n = 7, 300
    P = rng.uniform(-200, 1500, (k + 1, n, 2, 2))
    P[:, :, :, 1] *= 0.6
    P[:, 5, 1] = P[:, 5, 0]  # zero length
    P[:, 6] = P[0, 6]  # still
    front = rng.random((k + 1, n, 2)) > 0.05
    dL = rng.uniform(0.0, 0.5, n)
    dL[7] = 0.0
    bright = rng.choice([-1.0, 1.0], n)
    t_rel = np.sort(rng.integers(0, 100_000, k + 1))
    for blur in (rng.uniform(0, 2, n), 0.7):
        args = (P, front, dL, bright, blur, t_rel, 1280, 720, 0.18, 0.21, 0.6)
        got, ref = edge_jobs(*args), edge_jobs_reference(*args)
        assert ref[0].shape[0] > 100  # a real mix of kept and dropped jobs
        for a, b in zip(got, ref, strict=True):
            assert a.dtype == b.dtype and np.array_equal(a, b)


def test_silhouette_kernel_matches_reference_and_polarity_follows_the_motion():
    rng = np.random.default_rng(3)
    J = 64
    job = np.column_stack([
        rng.uniform(10, 90, J), rng.uniform(10, 80, J), rng.normal(0, 3, J), rng.normal(0, 3, J),
        rng.uniform(0.5, 6, J), rng.uniform(0.5, 3, J), rng.uniform(0, 900, J), np.full(J, 100.0),
    ])  # fmt: skip
    side = (np.arange(J) % 2).astype(np.uint8)
    pol = rng.integers(0, 2, J).astype(np.uint8)
    counts = rng.integers(0, 80, J).astype(np.int64)
    blur = np.full(J, 1.4)
    raw = rng.bit_generator.random_raw(int(counts.sum()))
    acc = np.full((90, 100), 65536, np.uint32)
    out, kept = np.empty(counts.sum(), np.uint64), np.zeros(J, np.int64)
    args = (job, side, pol, counts, blur, np.zeros(J), raw, acc, acc, 30.0, 1000.0)
    m = silhouette_kernel(*args, out, kept)
    ref, ref_kept = silhouette_reference(*args)
    assert m == counts.sum() and np.array_equal(out[:m], ref) and np.array_equal(kept, ref_kept)
    # a dark disc moving right: OFF events ahead of the centre, ON behind it (times uniform
    # over the sub-step: at 60 px/ms the crossing model's 30 us jitter alone is ~2 px)
    w = SyntheticWorld(replace(hover_scenario(1000.0), edge_timing="uniform"), seed=0)
    from er_core.sim.world import _Buffer

    buf = _Buffer(1024)
    centre = np.array([[[100.0, 100.0], [160.0, 100.0]]])  # (1, K+1, 2): 60 px in 1 ms
    n = w._silhouettes(centre, np.array([[3.0, 3.0]]), np.array([0.5]), np.array([True]),
                       np.array([True]), np.array([0, 1000]), buf)[0]  # fmt: skip
    t, x, _, p = unpack(buf.keys[: buf.n])
    # expected: 2 halves x |d| 60 px x width 6 px x dL 0.5 / C (0.19 drawn, thinned to ~0.25)
    assert n == buf.n and n == pytest.approx(2 * 60 * 6 * 0.5 / 0.25, rel=0.1)
    ahead = x > 100 + 60 * t / 1000
    assert (p[ahead] == 0).mean() > 0.95 and (p[~ahead] == 1).mean() > 0.95


def test_pulse_kernel_matches_reference():
    w = SyntheticWorld(hover_scenario(900.0), seed=5)
    d = w.targets[0]
    tr = d.trains(0, 100_000, 900.0, w.camera.focal_px, w._k)
    t_pass, pc, tid, par, first_off, owner = pulse_passes([(0, tr)], 100_000, w.rng)
    assert t_pass.size == pytest.approx(4 * 2 * 95 * 0.1, abs=8)  # 4 rotors x 2 blades
    centre = np.array([[[300.0, 200.0], [340.0, 205.0], [420.0, 210.0]]])
    t_sub = np.array([0.0, 40_000.0, 100_000.0])
    total = int(pc.sum())
    raw = w.rng.bit_generator.random_raw(4 * total).reshape(total, 4)
    args = (t_pass, pc, tid, par, first_off, owner, centre, t_sub, 30.0, 0.6, 0, 100_000,
            1280, 720, raw)  # fmt: skip
    out, kept = np.empty(total, np.uint64), np.zeros(1, np.int64)
    m = pulse_kernel(*args, out, kept)
    ref, ref_kept = pulse_reference(*args)
    assert m > 0 and np.array_equal(out[:m], ref) and np.array_equal(kept, ref_kept)


def test_noise_kernel_matches_reference_and_pack_round_trips():
    w = SyntheticWorld(hover_scenario(1000.0, noise=True), seed=0)
    rng = np.random.default_rng(1)
    n = 5000
    raw = rng.bit_generator.random_raw(2 * n).reshape(n, 2)
    out = np.empty(n, np.uint64)
    noise_kernel(raw, *w.sensor.noise_arrays(), 100_000, out)
    assert np.array_equal(out, noise_reference(raw, *w.sensor.noise_arrays(), 100_000))
    t, x, y, p = unpack(out)
    assert t.max() < 100_000 and x.max() < 1280 and y.max() < 720
    bypass = (out >> np.uint64(24)) & np.uint64(1)  # background activity skips the dead time
    assert 0.5 < bypass.mean() < 1.0  # hot pixels do not
    assert np.array_equal(pack(t, x, y, p, bypass), out)


def test_counting_sort_and_dead_time_match_references():
    rng = np.random.default_rng(2)
    n, width = 20_000, 16
    t = rng.integers(0, 5000, n)
    x, y, p = rng.integers(0, width, n), rng.integers(0, 8, n), rng.integers(0, 2, n)
    keys = pack(t, x, y, p)
    srt = counting_sort(keys, 5000, np.full(6000, 7, np.int32))
    order = np.argsort(t, kind="stable")
    assert np.array_equal(srt, keys[order])
    last = np.full(width * 8, -(2**62), np.int64)
    last[5] = 40  # pixel (5, 0) fired just before the window
    out = np.empty(n, EVENTS_DTYPE)
    m = refractory_pack_kernel(
        srt, 1000, 100, width, last.copy(), out["t"], out["x"], out["y"], out["p"]
    )
    keep = refractory_reference(t[order] + 1000, x[order], y[order], width, 100, last)
    ref = make_events(t[order][keep] + 1000, x[order][keep], y[order][keep], p[order][keep])
    assert 0 < m < n and np.array_equal(out[:m], ref)


# ----------------------------------------------------------------------------- gimbal
def test_gimbal_respects_rate_and_acceleration_and_settles():
    cfg = GimbalConfig.default().replace(
        initial_yaw_deg=0.0, initial_pitch_deg=0.0, encoder_noise_urad=0.0
    )
    g = GimbalModel(cfg, np.random.default_rng(0))
    g.command(deg(60.0), deg(-5.0))
    ang = g.advance(1000)  # 1 s at 1 kHz
    rate = np.diff(ang[:, 0]) / 1e-3
    acc = np.diff(rate) / 1e-3
    assert np.abs(rate).max() <= deg(cfg.max_rate_deg_s) * 1.06  # small settling overshoot
    assert np.abs(rate).max() >= deg(cfg.max_rate_deg_s) * 0.95  # it does reach the cap
    assert np.percentile(np.abs(acc), 99) <= deg(cfg.max_accel_deg_s2) * 1.5
    assert ang[-1, 0] == pytest.approx(deg(60.0), abs=1e-5)
    assert ang[-1, 1] == pytest.approx(deg(-5.0), abs=1e-5)
    g.command(deg(500.0), deg(90.0))  # beyond the joint limits: clipped
    assert tuple(np.degrees(g.target)) == pytest.approx((170.0, 60.0))
    with pytest.raises(ValueError, match="gimbal command must be finite"):
        g.command(float("nan"), 0.0)


def test_gimbal_kernel_matches_its_python_reference():
    a, b = np.array([0.0, 0.0, 0.0, 0.0]), np.array([0.0, 0.0, 0.0, 0.0])
    oa, ob = np.empty(300), np.empty(300)
    args = (1.0, math.pi, 4 * math.pi, 2 * math.pi * 25, 0.7, 1e-3, 300)
    track_axis(a, *args, oa)
    track_axis.py_func(b, *args, ob)
    assert np.allclose(oa, ob, rtol=0, atol=1e-12) and np.allclose(a, b, atol=1e-12)


def test_encoder_noise_and_feedback_rate():
    cfg = GimbalConfig.default().replace(
        encoder_noise_urad=50.0, encoder_bits=24, initial_yaw_deg=0.0, initial_pitch_deg=1.0
    )
    w = SyntheticWorld(replace(load_scenario("default"), gimbal=cfg, scene=EMPTY_SCENE), seed=0)
    step = w.step()
    assert np.all(np.diff(step.poses.t_us) == 1000) and len(step.poses) == 101
    assert np.array_equal(step.feedback_t_us, step.poses.t_us)
    err = step.feedback_rad[1:] - step.record.true_angles_rad[1:]
    assert err.std() == pytest.approx(50e-6, rel=0.2)


def test_dwell_has_no_scene_events_but_a_sweep_does():
    w = SyntheticWorld("default", seed=0)
    still = w.step().record
    w.command(deg(10.0), deg(1.5), rate_rad_s=deg(60))
    moving = w.step().record
    assert not still.moving and "scene" not in still.counts
    assert moving.moving and moving.counts["scene"] > 10_000


# ----------------------------------------------------------------------------- scene
def test_a_mast_is_two_dark_vertical_edges_and_braces_standing_on_the_horizon():
    from er_core.sim.scene import Site, mast

    edges, braces = mast(Site(EMPTY_SCENE, lambda az: 0.01, 1.0), np.random.default_rng(0))
    assert edges.size >= 2 and np.all(edges.az[:, 0] == edges.az[:, 1])  # vertical
    assert edges.el.min() == 0.01 and np.all(edges.bright == -1.0) and np.all(edges.dL == 0.8)
    width = edges.az.max() - edges.az.min()
    assert deg(0.02) <= width <= deg(0.04)  # half-width 0.01..0.02 deg each side
    height = edges.el.max() - 0.01
    assert braces.size == int(height / deg(0.1)) and np.all(braces.dL == 0.3)


def test_scene_builders_draw_from_their_own_streams():
    from er_core.sim.scene import Scene

    base = Scene(replace(load_scenario("default").scene, n_clouds=2))
    more = Scene(replace(base.cfg, n_buildings=base.cfg.n_buildings + 3))
    assert more.structure.size > base.structure.size
    np.testing.assert_array_equal(more.clouds.az, base.clouds.az)  # clouds unmoved
    np.testing.assert_array_equal(more.horizon_el(0.1), base.horizon_el(0.1))


# ----------------------------------------------------------------------------- sensor
def test_rate_limiter_caps_every_slice():
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(0, 10_000, 50_000))
    ev = make_events(t, rng.integers(0, 100, t.size), rng.integers(0, 100, t.size), 1)
    out = rate_limit(ev, rng, max_ev_s=1e6, slice_us=1000)  # 1000 per ms, 5000 offered
    per_slice = np.bincount(out["t"] // 1000)
    assert np.all(per_slice <= 1000 * 1.1) and per_slice.mean() == pytest.approx(1000, rel=0.05)
    assert rate_limit(ev, rng, 0.0, 1000) is ev


def test_night_is_noisier_and_dims_the_propellers():
    day = SyntheticWorld(hover_scenario(800.0, noise=True), seed=0)
    night = SyntheticWorld(replace(hover_scenario(800.0, noise=True), lighting="night"), seed=0)
    assert night.sensor.total_noise_rate_hz > 2 * day.sensor.total_noise_rate_hz
    k_day = day.targets[0].prop_mean_count(800.0, day.camera.focal_px, day._k)
    k_night = night.targets[0].prop_mean_count(800.0, night.camera.focal_px, night._k)
    assert k_night < 0.3 * k_day


# ----------------------------------------------------------------------------- configs
@pytest.mark.parametrize("name", sorted(p.stem for p in SCENARIO_DIR.glob("*.yaml")))
def test_every_scenario_loads_and_steps(name):
    cfg = load_scenario(name)
    assert cfg.name == name
    w = SyntheticWorld(replace(cfg, camera=replace(cfg.camera, binning=2)), seed=0)
    scan = make_scan(cfg.scan)
    scan(w, 0)
    step = w.step()
    assert step.events.size > 0 and len(step.poses) == 101
    assert {"default", "static_windows", "translation", "night", "kite_distractor"} <= {
        p.stem for p in SCENARIO_DIR.glob("*.yaml")
    }


def test_distractor_classes_appear_in_the_labels():
    w = SyntheticWorld("kite_distractor", seed=0)
    truth = w.step().record
    classes = set(truth.labels["class"])
    assert {"drone", "kite", "bird", "aircraft"} <= classes
    kite = truth.labels[truth.labels["class"] == "kite"][0]
    drone = truth.labels[truth.labels["class"] == "drone"][0]
    assert kite["freq_hz"] == 12.0 and kite["range_m"] == pytest.approx(250, rel=0.01)
    assert drone["freq_hz"] > 150


def test_static_windows_targets_are_range_balanced_hovers():
    cfg = load_scenario("static_windows")
    ranges = sorted(t.range_m for t in cfg.targets)
    assert ranges == [700.0, 900.0, 1100.0, 1300.0, 1500.0]
    assert {t.state for t in cfg.targets} == {"hover"} and cfg.scan.pattern == "raster"


def test_unknown_and_missing_keys_fail_with_their_dotted_path(tmp_path):
    (tmp_path / "base.yaml").write_text((SCENARIO_DIR / "default.yaml").read_text())
    bad = tmp_path / "bad.yaml"
    bad.write_text("inherit: base\nsensor:\n  ba_rate_hzz: 1.0\n")
    with pytest.raises(ConfigError, match=r"bad\.sensor\.ba_rate_hzz: unknown key"):
        load_scenario(bad)
    text = (SCENARIO_DIR / "default.yaml").read_text().replace("  refractory_us: 100", "")
    missing = tmp_path / "missing.yaml"
    missing.write_text(text)
    with pytest.raises(ConfigError, match=r"missing\.sensor\.refractory_us: missing key"):
        load_scenario(missing)
    nobase = tmp_path / "nobase.yaml"
    nobase.write_text("inherit: nowhere\n")
    with pytest.raises(ConfigError, match="inherit: no scenario 'nowhere'"):
        load_scenario(nobase)
    with pytest.raises(ConfigError, match="no such scenario"):
        load_scenario("no_such_scenario")


def test_reduced_resolution_keeps_the_field_of_view():
    full = SyntheticWorld("default", seed=0).camera
    cfg = load_scenario("default")
    half = SyntheticWorld(replace(cfg, camera=replace(cfg.camera, binning=2)), seed=0).camera
    assert (half.width, half.height) == (640, 360)
    assert half.hfov_rad == pytest.approx(full.hfov_rad, rel=1e-3)
    assert half.ifov_rad == pytest.approx(2 * full.ifov_rad, rel=1e-3)


def test_custom_camera_and_bad_inputs():
    from er_core.camera import CameraModel

    cam = CameraModel.pinhole(320, 180, 11.84)
    w = SyntheticWorld(hover_scenario(800.0), cam, np.random.default_rng(0))
    step = w.step()
    assert step.events["x"].max() < 320 and step.record.labels[0]["visible"] == 1
    with pytest.raises(ValueError, match="pinhole model: no distortion"):
        SyntheticWorld("default", CameraModel(320, 180, cam.K, [0.1, 0, 0, 0]))
    with pytest.raises(ValueError, match="gimbal command must be finite"):
        w.command(0.0, float("inf"))
    with pytest.raises(ValueError, match="window_us=1500 must be a positive multiple of 1000"):
        w.step(1500)
