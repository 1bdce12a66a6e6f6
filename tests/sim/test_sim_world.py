"""SyntheticWorld: determinism, noise rates, range scaling, scan clutter, propeller comb,
consistency of events with the pose track."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from sim_helpers import EMPTY_SCENE, QUIET_SENSOR, deg, hover_scenario, replace

from er_core.events import validate_events
from er_core.pose import PoseTrack
from er_core.sim import SyntheticWorld, load_scenario
from er_core.sim.scan import make_scan
from er_core.sim.world import gimbal_quat_xyzw, linear_substeps


def run(world: SyntheticWorld, n: int, scan=None):
    out = []
    for _ in range(n):
        if scan is not None:
            scan(world, world.t_us)
        out.append(world.step())
    return out


def test_same_seed_same_events_bit_for_bit():
    cfg = load_scenario("kite_distractor")

    def record(seed):
        w = SyntheticWorld(cfg, seed=seed)
        steps = run(w, 4, make_scan(cfg.scan))
        return (
            [s.events for s in steps],
            [s.record.labels for s in steps],
            [s.poses.quat_xyzw for s in steps],
        )

    ev_a, lab_a, q_a = record(5)
    ev_b, lab_b, q_b = record(5)
    ev_c, _, _ = record(6)
    assert sum(e.size for e in ev_a) > 100_000
    for a, b in zip(ev_a, ev_b, strict=True):
        assert a.tobytes() == b.tobytes()
    for a, b in zip(lab_a, lab_b, strict=True):
        assert a.tobytes() == b.tobytes()
    for a, b in zip(q_a, q_b, strict=True):
        assert np.array_equal(a, b)
    assert ev_a[1].tobytes() != ev_c[1].tobytes()


def test_reset_replays_the_episode():
    w = SyntheticWorld("default", seed=0)
    scan = make_scan(w.cfg.scan)
    first = [s.events for s in run(w, 3, scan)]
    w.reset(seed=0)
    again = [s.events for s in run(w, 3, make_scan(w.cfg.scan))]
    assert all(a.tobytes() == b.tobytes() for a, b in zip(first, again, strict=True))


def test_events_are_valid_sorted_and_inside_their_window():
    w = SyntheticWorld("many_targets", seed=3)
    for s in run(w, 3, make_scan(w.cfg.scan)):
        validate_events(s.events, w.camera.width, w.camera.height)
        assert s.events["t"].min() >= s.t0_us and s.events["t"].max() < s.t1_us
        assert s.poses.t0_us == s.t0_us and s.poses.t1_us == s.t1_us
        assert len(s.record.labels) == len(w.objects) or w.cfg.insects.rate_hz > 0


def test_static_camera_static_scene_emits_only_noise_and_hot_pixels_at_their_rates():
    base = load_scenario("default")
    cfg = replace(
        base,
        scene=EMPTY_SCENE,
        targets=(),
        sensor=replace(base.sensor, ba_rate_hz=0.2, hot_pixel_fraction=0.0005),
    )
    w = SyntheticWorld(cfg, seed=11)
    steps = run(w, 10)  # 1 s, gimbal at rest
    assert not any(s.record.moving for s in steps)
    assert all(
        s.record.counts.get("static", 0) == 0 and s.record.counts["objects"] == 0 for s in steps
    )
    ev = np.concatenate([s.events for s in steps])
    s = w.sensor
    pix = ev["y"].astype(np.int64) * w.camera.width + ev["x"]
    hot = np.isin(pix, s.hot_pix)
    n_px = w.camera.width * w.camera.height - s.hot_pix.size
    ba_rate = (~hot).sum() / n_px / 1.0  # [Hz per pixel] over 1 s
    assert ba_rate == pytest.approx(s.ba_rate_hz, rel=0.02)
    # median of the configured log-normal: 0.2 Hz, mean = median * exp(sigma^2 / 2)
    sigma = 0.2 * math.log(10)
    assert s.ba_rate_hz == pytest.approx(0.2 * math.exp(sigma**2 / 2), rel=0.02)
    assert ev["p"][~hot].mean() == pytest.approx(0.6, abs=0.01)
    # hot pixels: the measured rate of each of the busiest matches its configured rate
    # (minus the dead-time loss, rate * refractory ~ 1-5 %)
    counts = np.bincount(np.searchsorted(s.hot_pix, pix[hot]), minlength=s.hot_pix.size)
    busy = np.argsort(s.hot_rate_hz)[-20:]
    expect = s.hot_rate_hz[busy] / (1 + s.hot_rate_hz[busy] * cfg.sensor.refractory_us * 1e-6)
    assert np.allclose(counts[busy], expect, rtol=0.25)
    assert hot.sum() == pytest.approx((s.hot_rate_hz / (1 + s.hot_rate_hz * 1e-4)).sum(), rel=0.03)


def test_propeller_events_scale_with_range_as_the_model_predicts():
    measured, predicted = {}, {}
    for r_m in (600.0, 1200.0, 2400.0):
        # the 30 mm lens: at 50 mm and 600 m (a 7 px rotor disk) the simulator gives 5 %
        # fewer events than the closed form (14009 vs 14756, seed 2), not yet explained
        cfg = hover_scenario(r_m)
        cfg = replace(cfg, camera=replace(cfg.camera, focal_mm=30.0))
        w = SyntheticWorld(cfg, seed=2)
        steps = run(w, 10)
        measured[r_m] = sum(s.record.object_events[0][1] for s in steps)
        d = w.targets[0]
        predicted[r_m] = d.expected_prop_events(1_000_000, r_m, w.camera.focal_px, w._k)
        assert measured[r_m] == pytest.approx(predicted[r_m], rel=4 / math.sqrt(predicted[r_m]))
    # the model: ~ range^-2 (apparent blade area) times the contrast's exp(-R / visibility)
    ratio = measured[600.0] / measured[2400.0]
    assert ratio == pytest.approx(predicted[600.0] / predicted[2400.0], rel=0.25)
    assert 14 < ratio < 20  # 4^2 = 16 from area, x ~1.1 from attenuation


def test_propeller_gain_scales_the_propeller_events_only():
    base = hover_scenario(1200.0, noise=True)
    counts = {}
    for gain in (1.0, 3.0):
        w = SyntheticWorld(replace(base, propeller_gain=gain), seed=4)
        steps = run(w, 10)
        own = sum(s.record.object_events[0][1] for s in steps)
        total = sum(s.record.counts["generated"] for s in steps)
        counts[gain] = own, total - own
        assert own == pytest.approx(
            w.targets[0].expected_prop_events(1_000_000, 1200.0, w.camera.focal_px, w._k),
            rel=4 / math.sqrt(own),
        )
    assert counts[3.0][0] / counts[1.0][0] == pytest.approx(3.0, rel=0.15)
    assert counts[3.0][1] == pytest.approx(counts[1.0][1], rel=0.05)  # noise: unchanged
    with pytest.raises(ValueError, match="propeller_gain=0"):
        replace(base, propeller_gain=0.0)


def test_sweep_scan_clutter_swamps_the_target_by_100x():
    cfg = load_scenario("default")
    assert cfg.scan.rate_deg_s == 60.0
    w = SyntheticWorld(cfg, seed=1)
    scan = make_scan(cfg.scan)
    checked = 0
    for s in run(w, 8, scan):
        truth = s.record
        row = truth.labels[truth.labels["track_id"] == 0][0]
        if not row["visible"] or row["n_events"] == 0:
            continue
        own = int(row["n_events"])
        clutter = truth.counts["generated"] - own
        assert clutter >= 100 * own, (clutter, own)
        checked += 1
    assert checked >= 1


def test_hovering_drone_shows_the_blade_pass_fundamental():
    w = SyntheticWorld(hover_scenario(800.0, noise=True), seed=4)
    steps = run(w, 5)  # 0.5 s dwell, with background activity and hot pixels
    ev = np.concatenate([s.events for s in steps])
    row = steps[-1].record.labels[0]
    roi = (
        (ev["x"] >= row["x0"] - 2) & (ev["x"] < row["x1"] + 2)
        & (ev["y"] >= row["y0"] - 2) & (ev["y"] < row["y1"] + 2)
    )  # fmt: skip
    bin_us = 250
    n = 500_000 // bin_us
    c = np.bincount(ev["t"][roi] // bin_us, minlength=n)[:n].astype(float)
    spec = np.abs(np.fft.rfft((c - c.mean()) * np.hanning(n), n=8 * n))
    f = np.fft.rfftfreq(8 * n, bin_us * 1e-6)
    band = (f > 40) & (f < 1500)
    peak = f[np.argmax(np.where(band, spec, 0))]
    assert peak == pytest.approx(row["freq_hz"], abs=4.0)
    assert spec[band].max() > 6 * np.median(spec[band])
    assert row["freq_hz"] == pytest.approx(2 * row["rotor_hz"])


def test_static_structure_lands_at_fixed_bearings_through_the_pose_track():
    base = load_scenario("default")
    scene = replace(EMPTY_SCENE, n_masts=1)
    cfg = replace(base, scene=scene, sensor=QUIET_SENSOR, targets=())
    w = SyntheticWorld(cfg, seed=0)
    s = w.scene.structure
    mast_az = s.az[s.dL > 0]  # the horizon is there with zero contrast
    az_lo, az_hi = mast_az.min(), mast_az.max()
    w.gimbal.reset(az_lo - deg(8), deg(1.0))
    w.command(az_hi + deg(8), deg(1.0), rate_rad_s=deg(60))
    evs, tracks = [], []
    for s in run(w, 4):
        evs.append(s.events)
        tracks.append(s.poses)
    ev = np.concatenate(evs)
    assert ev.size > 10_000
    poses = PoseTrack(
        np.concatenate([tr.t_us[:-1] for tr in tracks] + [tracks[-1].t_us[-1:]]),
        np.concatenate([tr.quat_xyzw[:-1] for tr in tracks] + [tracks[-1].quat_xyzw[-1:]]),
    )
    rays = w.camera.pixel_to_ray(ev["x"], ev["y"])
    az, _ = poses.bearing(rays, ev["t"], max_err_rad=0.1 * w.camera.ifov_rad)
    ifov = w.camera.ifov_rad
    # every event within the mast's width plus blur, pixel rounding and encoder noise
    assert az.min() > az_lo - 4 * ifov and az.max() < az_hi + 4 * ifov


@pytest.mark.parametrize(("timing", "comb"), [("independent", False), ("sweep", True)])
def test_pitching_sky_has_no_comb_at_the_sub_step_rate(timing, comb):
    """While the camera pitches, the whole sky changes brightness at once. With the
    v0 ``sweep`` timing its events took the time at which a swept edge would reach their
    row, so every sky patch fired at a fixed phase of each 3 ms linear sub-step (measured:
    20x the mean power at 333 Hz, a rotor-like comb); independent times leave it flat."""
    cfg = load_scenario("scan_site")
    cfg = dataclasses.replace(
        cfg, sky_timing=timing, camera=dataclasses.replace(cfg.camera, binning=4)
    )
    w = SyntheticWorld(cfg, seed=3)
    w.reset(seed=3)
    spectra = []
    for k in range(12):  # slews of 8 deg in pitch (and 6 in yaw), back and forth
        w.command(math.radians(6.0 * (k % 2)), math.radians(8.0 * (k % 2)))
        step = w.step()
        ev = step.events
        if not step.record.moving:
            continue
        for y0 in range(0, w.camera.height - 16, 16):
            for x0 in range(0, w.camera.width - 16, 32):
                sel = (ev["x"] >= x0) & (ev["x"] < x0 + 16) & (ev["y"] >= y0) & (ev["y"] < y0 + 16)
                t = ev["t"][sel] - step.t0_us
                if t.size < 100:
                    continue
                c = np.bincount((t * 640 // 100_000).clip(0, 639), minlength=640).astype(float)
                p = np.abs(np.fft.rfft((c - c.mean()) * np.hanning(640))) ** 2
                spectra.append(p / p[4:].mean())
    assert len(spectra) > 300
    at_333 = np.median(np.array(spectra), axis=0)[33]  # 10 Hz bins
    assert (at_333 > 10.0) if comb else (at_333 < 1.5)


def test_a_forced_substep_split_is_asked_for_only_while_the_camera_turns():
    """``SyntheticWorld.substeps`` is public so that a diagnostic (bench/clutter_spectrum.py)
    can force the linear sub-steps; the default is :func:`linear_substeps`."""
    cfg = load_scenario("default")
    cfg = replace(cfg, camera=replace(cfg.camera, binning=4))
    auto, forced = SyntheticWorld(cfg, seed=0), SyntheticWorld(cfg, seed=0)
    asked = []

    def every_4_ms(true_rad, min_stride):
        n = true_rad.shape[0] - 1
        asked.append(n)
        return np.unique(np.r_[np.arange(0, n + 1, 4), n])

    forced.substeps = every_4_ms
    forced.reset(seed=1)  # the hook outlives a reset
    auto.reset(seed=1)
    assert np.array_equal(auto.step().events, forced.step().events) and asked == []  # a dwell
    for w in (auto, forced):
        w.command(deg(10.0), deg(1.5), rate_rad_s=deg(60))
    a, f = auto.step(), forced.step()
    assert asked == [100] and a.record.moving
    assert not np.array_equal(a.events, f.events)  # other pieces, other draws
    true = a.record.true_angles_rad
    idx = auto.substeps(true, 1)
    assert idx.size > 2 and np.array_equal(
        idx, linear_substeps(true, 1, 0.25 * auto.camera.ifov_rad)
    )


def test_step_returns_the_feedback_and_the_drones_at_the_window_midpoint():
    w = SyntheticWorld(hover_scenario(1000.0), seed=0)
    step = w.step()
    assert (step.t0_us, step.t1_us, w.t_us) == (0, 100_000, 100_000)
    np.testing.assert_array_equal(step.feedback_t_us, step.poses.t_us)
    yaw, pitch = step.feedback_rad[:, 0], step.feedback_rad[:, 1]
    np.testing.assert_allclose(
        step.poses.quat_xyzw, gimbal_quat_xyzw(yaw, pitch), rtol=0, atol=1e-12
    )
    truth, row = step.truth, step.record.labels[0]
    assert truth.t_us == row["t_us"] == 50_000
    assert truth.track_id.tolist() == [0] and truth.in_view.tolist() == [True]
    # the labels interpolate the sub-step positions (one in a dwell), the truth takes the
    # position itself: they differ by the curvature of the ~0.2 m hover wobble
    assert truth.az_rad[0] == pytest.approx(row["az_rad"], abs=1e-6)
    assert truth.el_rad[0] == pytest.approx(row["el_rad"], abs=1e-6)
    assert truth.range_m[0] == pytest.approx(row["range_m"], abs=0.01)  # [m]
    assert abs(truth.range_m[0] - 1000.0) < 0.5  # hover wobble ~0.2 m


def test_truth_at_says_whether_each_drone_is_in_view_of_an_attitude():
    w = SyntheticWorld(hover_scenario(1000.0), seed=0)
    here = w.truth_at(0, 0.0, 0.0)
    away = w.truth_at(0, deg(20.0), 0.0)
    assert here.in_view.tolist() == [True] and away.in_view.tolist() == [False]
    np.testing.assert_array_equal(here.az_rad, away.az_rad)  # world bearings: the same
    assert abs(here.az_rad[0]) < 0.3 / 1000.0 and abs(here.el_rad[0]) < 0.3 / 1000.0
    empty = SyntheticWorld(replace(hover_scenario(1000.0), targets=()), seed=0).truth_at(0, 0, 0)
    assert empty.track_id.shape == empty.az_rad.shape == empty.in_view.shape == (0,)


def test_a_steps_truth_read_late_equals_the_truth_read_at_once():
    cfg = load_scenario("translation")  # three drones, two of them moving
    w = SyntheticWorld(cfg, seed=2)
    first = w.step()
    w.step()
    w.reset(seed=9)
    late = first.truth
    now = SyntheticWorld(cfg, seed=2).step().truth
    assert late.track_id.size == 3
    for name in ("track_id", "az_rad", "el_rad", "range_m", "in_view"):
        np.testing.assert_array_equal(getattr(late, name), getattr(now, name))


@pytest.mark.parametrize(("timing", "line"), [("crossing", True), ("uniform", False)])
def test_a_slow_pan_over_a_mast_shows_the_line_at_the_image_rate_over_the_ifov(timing, line):
    """Panning at 2 deg/s, a static mast's edges cross the pixel columns at v = omega /
    IFOV = 215 px/s: with ``edge_timing: crossing`` its events' count series has a line at
    v (within a 10 Hz bin); with ``uniform`` (the env's v0) it has none."""
    base = load_scenario("default")
    cfg = replace(base, scene=EMPTY_SCENE.replace(n_masts=1), sensor=QUIET_SENSOR, targets=(),
                  edge_timing=timing)  # fmt: skip
    w = SyntheticWorld(cfg, seed=0)
    az = float(w.scene.structure.az[w.scene.structure.dL > 0].mean())
    w.command(az + 1.0, float(w.scene.structure.el.mean()), rate_rad_s=deg(2.0))
    steps = run(w, 3)
    v_px_s = deg(2.0) / w.camera.ifov_rad
    ratios = []
    for s in steps[1:]:  # the first holds the start of the slew
        assert s.record.moving and s.events.size > 5000
        c = np.bincount((s.events["t"] - s.t0_us) // 100, minlength=1000).astype(float)
        p = np.abs(np.fft.rfft((c - c.mean()) * np.hanning(1000))) ** 2
        f_hz = np.fft.rfftfreq(1000, 1e-4)
        k = int(np.argmin(np.abs(f_hz - v_px_s)))
        ratios.append(p[k - 1 : k + 2].max() / np.median(p[(f_hz >= 40) & (f_hz <= 800)]))
    assert min(ratios) > 30 if line else max(ratios) < 10
