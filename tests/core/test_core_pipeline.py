import dataclasses
import math

import pytest

from er_core.pipeline import Detection, EventRadar
from er_core.pose import angular_distance_rad
from er_core.tracker import Tracker, TrackerConfig


def det(az_deg, el_deg=2.0, conf=10.0, freq=120.0):
    return Detection(
        (0, 0, 4, 4), math.radians(az_deg), math.radians(el_deg), 0, freq, conf, 50, accepted=True
    )


def test_angular_distance_closed_form():
    assert angular_distance_rad(0, 0, math.radians(1), 0) == pytest.approx(math.radians(1))
    # at 60 deg elevation an azimuth step covers half the angle
    d = angular_distance_rad(0, math.radians(60), math.radians(0.1), math.radians(60))
    assert d == pytest.approx(math.radians(0.05), rel=1e-4)


def test_m_of_n_confirmation_time_and_ids():
    tr = Tracker(TrackerConfig.default().replace(confirm_m=3, confirm_n=5, gate_deg=0.15))
    seq = [[det(1.0)], [], [det(1.05)], [det(1.1)], [det(1.12)]]
    confirmed_at = []
    for k, dets in enumerate(seq):
        newly = tr.update(k * 100_000, dets)
        confirmed_at += [(t.track_id, k) for t in newly]
    assert confirmed_at == [(1, 3)]
    (track,) = tr.all_tracks()
    assert track.confirmed_us == 300_000 and track.first_seen_us == 0
    assert track.az_rad == pytest.approx(math.radians(1.12)) and track.n_hits == 4


def test_bearing_jumps_beyond_the_gate_start_new_tracks():
    tr = Tracker(TrackerConfig.default().replace(confirm_m=2, confirm_n=3, gate_deg=0.1))
    for k, az in enumerate([1.0, 1.3, 1.6, 1.9]):
        assert tr.update(k * 100_000, [det(az)]) == []
    assert len(tr.all_tracks()) == 4 and not any(t.confirmed for t in tr.all_tracks())


def test_two_targets_one_window_and_timeout():
    tr = Tracker(
        TrackerConfig.default().replace(confirm_m=2, confirm_n=2, gate_deg=0.15, timeout_us=250_000)
    )
    tr.update(0, [det(1.0), det(3.0)])
    newly = tr.update(100_000, [det(1.01), det(3.02)])
    assert sorted(t.track_id for t in newly) == [1, 2]
    for k in range(2, 6):  # the targets disappear
        tr.update(k * 100_000, [])
    assert tr.tracks == {} and len(tr.ended) == 2


def test_tracker_config_is_checked():
    with pytest.raises(ValueError, match="need 1 <= confirm_m <= confirm_n"):
        TrackerConfig.default().replace(confirm_m=4, confirm_n=3)
    with pytest.raises(ValueError, match=r"freq_tol=1\.5 must be in"):
        TrackerConfig.default().replace(freq_tol=1.5)


def confirm_window(freqs, tol):
    """Window index at which one bearing-consistent hit sequence confirms (None: never)."""
    tr = Tracker(
        TrackerConfig.default().replace(confirm_m=3, confirm_n=5, gate_deg=0.15, freq_tol=tol)
    )
    for k, f in enumerate(freqs):
        if tr.update(k * 100_000, [det(1.0, freq=f)]):
            return k
    return None


def test_frequency_consistency_confirms_on_agreeing_fundamentals_only():
    # a rotor line wandering by < 1 %: confirmed at the third hit, at the median frequency
    assert confirm_window([190.0, 191.5, 189.0], 0.03) == 2
    # clutter: a peak anywhere in the band each window never confirms ...
    assert confirm_window([190.0, 420.0, 77.0, 610.0, 250.0, 333.0], 0.03) is None
    # ... nor does an octave jump (380 is not 190) until three agreeing hits are in the window
    assert confirm_window([190.0, 380.0, 191.0, 380.0, 189.0], 0.03) == 4
    # tol 0 is the bearing-only M-of-N rule
    assert confirm_window([190.0, 420.0, 77.0], 0.0) == 2


def test_confirmed_track_reports_the_agreeing_frequency_and_follows_its_line():
    tr = Tracker(
        TrackerConfig.default().replace(confirm_m=3, confirm_n=5, gate_deg=0.15, freq_tol=0.03)
    )
    for k, f in enumerate([190.0, 560.0, 192.0, 188.0]):
        tr.update(k * 100_000, [det(1.0, freq=f)])
    (track,) = tr.all_tracks()
    assert track.confirmed_us == 300_000 and track.freq_hz == 190.0  # median of 190, 192, 188
    tr.update(400_000, [det(1.0, freq=95.0)])  # a sub-harmonic read-out does not move it
    assert track.freq_hz == 190.0
    tr.update(500_000, [det(1.0, freq=193.0)])
    assert track.freq_hz == 193.0


def test_regression_split_support_in_one_window_does_not_start_a_duplicate_track():
    tr = Tracker(TrackerConfig.default().replace(confirm_m=2, confirm_n=3, gate_deg=0.15))
    tr.update(0, [det(1.0, conf=9.0), det(1.03, conf=5.0)])
    tr.update(100_000, [det(1.01, conf=9.0), det(1.04, conf=5.0)])
    (track,) = tr.all_tracks()
    assert track.confirmed and track.n_hits == 2


def test_detection_run_selects_all_accepted_or_confirmed_detections():
    from er_core.detect import DetectionRun

    a = det(1.0, conf=5.0)
    b = det(1.0, conf=5.0)
    b.confirmed = True
    c = Detection((0, 0, 4, 4), 0.0, 0.0, 0, 120.0, 0.5, 50)  # verified, not accepted
    run = DetectionRun(detections=[[a, c], [b, c]], labels=[None, None], t_us=[0, 100_000])
    counts = {
        s: [len(w.scores) for w in run.predictions(s)] for s in ("all", "accepted", "confirmed")
    }
    assert counts == {"all": [2, 2], "accepted": [1, 1], "confirmed": [0, 1]}
    b.in_view = False  # a slew carried its box off the image: bearing only, not scored
    counts = {
        s: [len(w.scores) for w in run.predictions(s)] for s in ("all", "accepted", "confirmed")
    }
    assert counts == {"all": [2, 1], "accepted": [1, 0], "confirmed": [0, 0]}
    with pytest.raises(ValueError, match="unknown selection 'tracked'"):
        run.predictions("tracked")


def test_in_view_follows_the_labels_centre_rule():
    from er_core.camera import CameraModel

    radar = EventRadar.__new__(EventRadar)  # only the camera is needed
    radar.camera = CameraModel.default()
    w, h = radar.camera.width, radar.camera.height
    assert radar._in_view((0, 0, 4, 4))
    assert radar._in_view((w - 4, h - 4, w, h))
    assert not radar._in_view((-40, 165, -31, 169))  # centre -36: left of the image
    assert radar._in_view((-3, 10, 3, 14))  # centre at pixel -0.5: the labels' first column
    assert not radar._in_view((-4, 10, 3, 14))
    assert not radar._in_view((w - 2, 10, w + 3, 14))


def test_site_threshold_meets_the_false_detection_budget_exactly():
    import numpy as np

    from er_core.detect import DetectionRun, site_threshold

    confs = [[3.0, 1.0], [2.0], [5.0, 0.5], [], [4.0], [1.5], [], [2.5], [0.2], [1.2]]
    dets = [[Detection((0, 0, 4, 4), 0.0, 0.0, 0, 200.0, c, 40) for c in w] for w in confs]
    dets[3] = [Detection((-40, 0, -30, 4), 0.0, 0.0, 0, 200.0, 9.0, 40, in_view=False)]
    run = DetectionRun(detections=dets, labels=[None] * 10, t_us=list(range(10)))
    thr, info = site_threshold(run, 0.2)  # 2 of 10 windows' worth: 5.0 and 4.0 pass
    assert 3.0 < thr <= np.nextafter(3.0, 4.0) and info["fp_per_window"] == 0.2
    assert site_threshold(run, 0.35)[0] == np.nextafter(2.5, 3.0)  # 3 allowed
    with pytest.raises(ValueError, match="does not bind"):
        site_threshold(run, 1.0)  # 10 allowed, 10 in-view detections
    lab = np.zeros(1, [("t_us", "i8"), ("class", "U8"), ("visible", "u1")])
    lab["class"], lab["visible"] = "drone", 1
    run.labels[0] = lab
    with pytest.raises(ValueError, match="1 visible drone rows: calibrate on a drone-free"):
        site_threshold(run, 0.2)


def test_crossing_rates_of_a_yaw_pan_are_omega_over_the_ifov_and_veto_their_multiples():
    """A 2 deg/s yaw pan moves a static point at the image centre (level horizon) by
    omega * f_px px/s in x and not in y: the rate at which a static edge crosses columns.
    A fundamental within the tolerance of v/3, v/2 or k v (k = 1..8) is vetoed, others are
    not."""
    import numpy as np

    from er_core.camera import CameraModel
    from er_core.pipeline import crossing_vetoed, pixel_crossing_rates_hz
    from er_core.pose import PoseTrack
    from er_core.sage import Candidate

    cam = CameraModel.default()
    t = np.arange(0, 100_001, 1000)
    poses = PoseTrack.from_gimbal(t, np.radians(2.0) * t * 1e-6, np.zeros(t.size))
    cand = Candidate((0, 0, 1, 1), math.radians(0.1), 0.0, 50_000, 1, 0.0, np.zeros(1, np.int64),
                     np.zeros(1, np.int64))  # fmt: skip
    v = pixel_crossing_rates_hz(cam, poses, [cand], 0, 100_000)[0]
    assert v[0] == pytest.approx(math.radians(2.0) / cam.ifov_rad, rel=1e-3) and v[1] < 0.5
    halves = pixel_crossing_rates_hz(cam, poses, [cand], 0, 100_000, halves=True)[0]
    assert halves.shape == (2, 3) and np.allclose(halves[0], v[0], rtol=1e-3)
    # at the image edge, the pinhole's rate there (x = f tan(theta): f omega / cos^2(theta))
    theta = -0.5 * cam.hfov_rad + math.radians(0.05)
    edge = dataclasses.replace(cand, az_rad=theta)
    ve = pixel_crossing_rates_hz(cam, poses, [edge], 0, 100_000, halves=True)[0]
    assert ve[0, 0] == pytest.approx(v[0] / math.cos(theta) ** 2, rel=2e-3)
    rates = np.array([v, v, v, v, v, [0.0, 0.0], v, v])
    f = np.array([v[0] - 9.0, 2 * v[0] + 9.0, v[0] / 3, v[0] * 1.5, np.nan, 200.0,
                  4 * v[0] - 5.0, 8.5 * v[0]])  # fmt: skip
    assert crossing_vetoed(f, rates, 10.0).tolist() == [True, True, True, False, False, False,
                                                       True, False]  # fmt: skip


def test_half_integer_crossing_lines_vetoed_only_at_a_steady_rate():
    """f = 1.5 v (the line of a 2 deg/s pan's false tracks) and the other odd multiples of
    v/2 up to 7.5 v are vetoed when the pan's rate is steady over the window (both halves
    within 5 % of the whole), not when it settles; 2/3 v is not (no such family)."""
    import numpy as np

    from er_core.camera import CameraModel
    from er_core.pipeline import crossing_vetoed, pixel_crossing_rates_hz
    from er_core.pose import PoseTrack
    from er_core.sage import Candidate

    cam = CameraModel.default()
    t = np.arange(0, 100_001, 1000)
    cand = Candidate((0, 0, 1, 1), math.radians(0.1), 0.0, 50_000, 1, 0.0, np.zeros(1, np.int64),
                     np.zeros(1, np.int64))  # fmt: skip
    steady = PoseTrack.from_gimbal(t, np.radians(2.0) * t * 1e-6, np.zeros(t.size))
    # the same mean rate, slowing from 2.8 to 1.2 deg/s: the halves read 2.4 and 1.6 deg/s
    yaw = np.radians(2.8 * t * 1e-6 - 8.0 * (t * 1e-6) ** 2)
    settling = PoseTrack.from_gimbal(t, yaw, np.zeros(t.size))
    r_steady = pixel_crossing_rates_hz(cam, steady, [cand], 0, 100_000, halves=True)
    r_settle = pixel_crossing_rates_hz(cam, settling, [cand], 0, 100_000, halves=True)
    v = r_steady[0, 0, 0]
    assert r_settle[0, 0, 0] == pytest.approx(v, rel=1e-2)
    assert r_settle[0, 0, 1] == pytest.approx(1.2 * v, rel=2e-2)
    assert r_settle[0, 0, 2] == pytest.approx(0.8 * v, rel=2e-2)
    f = np.array([1.5 * v + 5.0, 2.5 * v - 5.0, 7.5 * v, 1.5 * v + 20.0, 1.2 * v, 2 * v / 3])
    vetoed = crossing_vetoed(f, np.repeat(r_steady, 6, 0), 10.0)
    assert vetoed.tolist() == [True, True, True, False, False, False]
    # settling: no half-integer line of the whole rate; the base set still rejects the
    # halves' own lines (1.2 v is the first half's rate, 1.6 v twice the second's)
    f = np.array([1.5 * v + 5.0, 2.5 * v - 5.0, 1.2 * v, 1.6 * v])
    vetoed = crossing_vetoed(f, np.repeat(r_settle, 4, 0), 10.0)
    assert vetoed.tolist() == [False, False, True, True]
