import math

import pytest

from er_core.pipeline import Detection, Tracker, TrackerConfig, angular_distance_rad


def det(az_deg, el_deg=2.0, conf=10.0):
    return Detection(
        (0, 0, 4, 4), math.radians(az_deg), math.radians(el_deg), 0, 120.0, conf, 50, accepted=True
    )


def test_angular_distance_closed_form():
    assert angular_distance_rad(0, 0, math.radians(1), 0) == pytest.approx(math.radians(1))
    # at 60 deg elevation an azimuth step covers half the angle
    d = angular_distance_rad(0, math.radians(60), math.radians(0.1), math.radians(60))
    assert d == pytest.approx(math.radians(0.05), rel=1e-4)


def test_m_of_n_confirmation_time_and_ids():
    tr = Tracker(TrackerConfig(confirm_m=3, confirm_n=5, gate_deg=0.15))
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
    tr = Tracker(TrackerConfig(confirm_m=2, confirm_n=3, gate_deg=0.1))
    for k, az in enumerate([1.0, 1.3, 1.6, 1.9]):
        assert tr.update(k * 100_000, [det(az)]) == []
    assert len(tr.all_tracks()) == 4 and not any(t.confirmed for t in tr.all_tracks())


def test_two_targets_one_window_and_timeout():
    tr = Tracker(TrackerConfig(confirm_m=2, confirm_n=2, gate_deg=0.15, timeout_us=250_000))
    tr.update(0, [det(1.0), det(3.0)])
    newly = tr.update(100_000, [det(1.01), det(3.02)])
    assert sorted(t.track_id for t in newly) == [1, 2]
    for k in range(2, 6):  # the targets disappear
        tr.update(k * 100_000, [])
    assert tr.tracks == {} and len(tr.ended) == 2


def test_tracker_config_is_checked():
    with pytest.raises(ValueError, match="need 1 <= confirm_m <= confirm_n"):
        TrackerConfig(confirm_m=4, confirm_n=3)


def test_regression_split_support_in_one_window_does_not_start_a_duplicate_track():
    tr = Tracker(TrackerConfig(confirm_m=2, confirm_n=3, gate_deg=0.15))
    tr.update(0, [det(1.0, conf=9.0), det(1.03, conf=5.0)])
    tr.update(100_000, [det(1.01, conf=9.0), det(1.04, conf=5.0)])
    (track,) = tr.all_tracks()
    assert track.confirmed and track.n_hits == 2
