import math

import numpy as np
import pytest
from scenes import scan_scene, sweep_scene, triangle_yaw

from er_core.camera import CameraModel
from er_core.events import EVENTS_DTYPE, iter_windows, make_events
from er_core.pose import PoseTrack
from er_core.sage import READOUT_CHANNELS, SceneMemory

WINDOW_US = 100_000


def run(scene, memory=None):
    """Process a scene window by window; yield (t0, candidates, memory)."""
    memory = memory or SceneMemory(scene.camera)
    for t0, ev in iter_windows(scene.events, WINDOW_US, t0_us=0, t1_us=scene.duration_us):
        poses = scene.poses.slice(t0, t0 + WINDOW_US)
        yield t0, memory.process(ev, poses, t0_us=t0, t1_us=t0 + WINDOW_US), memory


def bearing_error_deg(cand, az, el):
    return math.degrees(math.hypot((cand.az_rad - az) * math.cos(el), cand.el_rad - el))


def target_in_view(scene, t0):
    """The target stays inside the image (1 deg margin) for the whole window."""
    t = np.linspace(t0, t0 + WINDOW_US, 11).astype(np.int64)
    az, _el = scene.target_bearing(t)
    yaw = np.array([math.atan2(R[0, 2], R[2, 2]) for R in scene.poses.at(t)])
    half = 0.5 * scene.camera.hfov_rad - math.radians(1.0)
    return bool(np.all(np.abs(az - yaw) < half))


@pytest.fixture(scope="module")
def sweep():
    return sweep_scene(seed=3, duration_s=2.0, amp_deg=8.0)


@pytest.fixture(scope="module")
def sweep_run(sweep):
    return [(t0, cands) for t0, cands, _ in run(sweep)]


def test_sweep_target_is_top_candidate_within_a_tenth_of_a_degree(sweep, sweep_run):
    checked = 0
    for t0, cands in sweep_run:
        # after the first full sweep period (8 deg amplitude at 60 deg/s), the memory knows
        # the background
        if t0 < 600_000 or not target_in_view(sweep, t0):
            continue
        checked += 1
        az, el = sweep.target_bearing(t0 + WINDOW_US // 2)
        assert cands, f"no candidate at t0={t0}"
        top = cands[0]
        assert bearing_error_deg(top, az, el) < 0.1, f"t0={t0}: top candidate off target"
        assert top.support == max(c.support for c in cands)
        assert 2 <= top.extent_px <= 14
        assert top.roi_t_us.size == top.support and np.all(np.diff(top.roi_t_us) >= 0)
        assert t0 <= top.roi_t_us[0] and top.roi_t_us[-1] < t0 + WINDOW_US
    assert checked >= 4


def test_sweep_background_bearings_become_persistent(sweep):
    memory = SceneMemory(sweep.camera)
    el_mid = sweep.edge_el_rad.mean(axis=1)
    checked = 0
    for t0, _, mem in run(sweep, memory):
        if t0 < 1_000_000:  # after the first protected proposals have expired
            continue
        # edges that stayed well inside the image during this window
        t = np.linspace(t0, t0 + WINDOW_US, 11).astype(np.int64)
        yaw = np.array([math.atan2(R[0, 2], R[2, 2]) for R in sweep.poses.at(t)])
        half = 0.5 * sweep.camera.hfov_rad - math.radians(0.5)
        seen = np.all(np.abs(sweep.edge_az_rad[:, None] - yaw[None, :]) < half, axis=1)
        if seen.sum() < 3:
            continue
        p = mem.persistence_at(sweep.edge_az_rad[seen], el_mid[seen])
        assert np.mean(p > 0.5) >= 0.9, f"t0={t0}: {np.round(p, 2)}"
        checked += 1
        # the sky around the target is not background
        az, el = sweep.target_bearing(t0)
        assert mem.persistence_at(az + math.radians(0.5), el)[0] < 0.5
    assert checked >= 3


def test_hovering_target_in_a_dwell_is_proposed_and_never_absorbed():
    """Sweep for 1 s (hot pixels are learned), then dwell 2 s on a hovering drone."""
    amp, rate = math.radians(8.0), math.radians(60.0)

    def yaw(t_s):
        return triangle_yaw(np.minimum(t_s, 1.0), amp, rate)

    dwell_az_deg = math.degrees(float(yaw(np.array(1.0))))  # -4 deg
    scene = scan_scene(
        yaw,
        3.0,
        seed=5,
        target_rate_deg_s=0.0,
        target_az_deg=dwell_az_deg + 1.0,
        hot_pixels=3,
        target_flicker_ev_s=2000.0,
    )
    hot = {(int(x), int(y)) for x, y in scene.hot_xy}
    az, el = scene.target_bearing(0)
    dwell_hits = 0
    last = None
    for t0, cands, mem in run(scene):
        if t0 >= 1_100_000:  # dwelling: the camera is still
            assert mem.stats.rate_rad_s == 0.0
            assert cands and bearing_error_deg(cands[0], az, el) < 0.1, f"t0={t0}"
            dwell_hits += 1
            for c in cands:  # hot pixels are never proposed
                x0, y0, x1, y1 = c.bbox
                assert not any(x0 <= x < x1 and y0 <= y < y1 for x, y in hot), c
            last = cands[0]
    assert dwell_hits == 19
    assert mem.hot.mask.reshape(scene.camera.height, -1)[
        scene.hot_xy[:, 1], scene.hot_xy[:, 0]
    ].all()
    assert last.support > 100  # still fully supported after 2 s: not absorbed


def test_empty_window_books_coverage_and_returns_nothing():
    mem = SceneMemory(CameraModel.default())
    poses = PoseTrack.from_gimbal([0, 100_000], [0.0, 0.0], [0.05, 0.05])
    assert mem.process(np.empty(0, EVENTS_DTYPE), poses, t0_us=0, t1_us=100_000) == []
    ro = mem.readout(("observed", "since_observed_s"))
    assert ro.shape == (2, *mem.coarse.shape) and ro.dtype == np.float32
    row = mem.coarse.index(np.array([0.0]), np.array([0.05]))[0]
    assert ro[0].ravel()[row] == 1.0
    assert ro[1].ravel()[row] <= 0.1
    assert ro[0].sum() < ro[0].size  # only the field of view was observed


def test_readout_channels_and_errors(sweep):
    mem = SceneMemory(sweep.camera)
    for _ in run(sweep, mem):
        pass
    ro = mem.readout()
    assert ro.shape == (len(READOUT_CHANNELS), *mem.coarse.shape)
    assert np.isfinite(ro).all()
    pers = ro[READOUT_CHANNELS.index("persistence")]
    assert pers.min() >= 0 and pers.max() <= 1 and pers.max() > 0.5
    assert ro[READOUT_CHANNELS.index("transient")].max() > 0
    with pytest.raises(ValueError, match="unknown readout channel 'heat'"):
        mem.readout(("heat",))


def test_bad_windows_are_rejected(sweep):
    mem = SceneMemory(sweep.camera)
    ev = make_events([10, 20], [5, 6], [5, 1000], [0, 1])
    poses = PoseTrack.from_gimbal([0, 100], [0.0, 0.0], [0.0, 0.0])
    with pytest.raises(ValueError, match=r"y\[1\]=1000 outside the sensor \(height=720\)"):
        mem.process(ev, poses)
    ev = make_events([10, 200], [5, 6], [5, 6], [0, 1])
    with pytest.raises(ValueError, match=r"events span \[10, 200\] us, outside the window"):
        mem.process(ev, poses, t0_us=0, t1_us=100)


def test_same_input_same_candidates(sweep):
    a = [(t0, [(c.bbox, c.support) for c in cs]) for t0, cs, _ in run(sweep)]
    b = [(t0, [(c.bbox, c.support) for c in cs]) for t0, cs, _ in run(sweep)]
    assert a == b
