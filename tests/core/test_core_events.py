import numpy as np
import pytest

from er_core.events import (
    EVENTS_DTYPE,
    empty_events,
    iter_windows,
    make_events,
    merge_sorted,
    slice_time,
    validate_events,
)


def packet(t, x=None, y=None, p=None):
    n = len(t)
    return make_events(
        t,
        np.zeros(n) if x is None else x,
        np.zeros(n) if y is None else y,
        np.zeros(n) if p is None else p,
    )


def test_dtype_is_exactly_the_contract():
    assert EVENTS_DTYPE.names == ("t", "x", "y", "p")
    assert [EVENTS_DTYPE[n].str for n in EVENTS_DTYPE.names] == ["<i8", "<u2", "<u2", "|u1"]


def test_valid_packet_passes_unchanged():
    ev = packet([0, 5, 5, 9], x=[0, 1279, 3, 4], y=[0, 719, 1, 2], p=[0, 1, 1, 0])
    assert validate_events(ev, 1280, 720) is ev
    assert validate_events(empty_events(), 1, 1).size == 0


def test_unsorted_timestamps_name_the_index():
    ev = packet([0, 7, 5, 9])
    with pytest.raises(ValueError, match=r"rec\.raw: timestamps not sorted: t\[2\]=5 < t\[1\]=7"):
        validate_events(ev, name="rec.raw")


def test_coordinates_outside_the_sensor():
    with pytest.raises(ValueError, match=r"events: x\[1\]=1280 outside the sensor \(width=1280\)"):
        validate_events(packet([0, 1], x=[3, 1280]), 1280, 720)
    with pytest.raises(ValueError, match=r"y\[0\]=720 outside the sensor \(height=720\)"):
        validate_events(packet([0, 1], y=[720, 0]), 1280, 720)


def test_polarity_must_be_0_or_1():
    with pytest.raises(ValueError, match=r"p\[2\]=255 is not a polarity"):
        validate_events(packet([0, 1, 2], p=[0, 1, 255]))


def test_wrong_dtype_and_type():
    wrong = np.zeros(3, dtype=[("t", "<f8"), ("x", "<u2"), ("y", "<u2"), ("p", "u1")])
    with pytest.raises(ValueError, match=r"dtype .* is not EVENTS_DTYPE"):
        validate_events(wrong)
    with pytest.raises(TypeError, match="expected a numpy structured array, got list"):
        validate_events([1, 2, 3])
    with pytest.raises(ValueError, match=r"expected a 1-D packet, got shape \(2, 2\)"):
        validate_events(np.zeros((2, 2), EVENTS_DTYPE))


def test_slice_time_is_a_half_open_view():
    ev = packet([0, 10, 20, 20, 30, 40])
    s = slice_time(ev, 10, 30)
    assert s["t"].tolist() == [10, 20, 20]
    assert np.shares_memory(s, ev)
    assert slice_time(ev, 41, 50).size == 0
    with pytest.raises(ValueError, match="t1_us=5 must be >= t0_us=10"):
        slice_time(ev, 10, 5)


def test_iter_windows_covers_every_event_once_and_keeps_empty_windows():
    ev = packet([3, 4, 25, 26, 27, 51])
    wins = list(iter_windows(ev, 10))
    assert [t0 for t0, _ in wins] == [3, 13, 23, 33, 43]
    assert [w["t"].tolist() for _, w in wins] == [[3, 4], [], [25, 26, 27], [], [51]]
    assert all(np.shares_memory(w, ev) for _, w in wins if w.size)
    assert sum(w.size for _, w in wins) == ev.size
    explicit = list(iter_windows(ev, 25, t0_us=0, t1_us=100))
    assert [w.size for _, w in explicit] == [2, 3, 1, 0]
    with pytest.raises(ValueError, match="window_us=0 must be > 0"):
        list(iter_windows(ev, 0))
    assert list(iter_windows(empty_events(), 10)) == []


def test_merge_sorted_is_sorted_and_stable():
    a = packet([0, 5, 5, 9], x=[1, 1, 1, 1])
    b = packet([5, 6], x=[2, 2])
    m = merge_sorted([a, b, empty_events()])
    assert m["t"].tolist() == [0, 5, 5, 5, 6, 9]
    assert m["x"].tolist() == [1, 1, 1, 2, 2, 1]  # ties keep packet order
    assert merge_sorted([]).size == 0
    with pytest.raises(ValueError, match=r"packets\[1\]: timestamps not sorted"):
        merge_sorted([a, packet([3, 1])])


def test_compiled_scan_finds_a_flaw_in_the_last_event_of_a_large_packet():
    n = 200_000
    base = packet(np.arange(n), x=np.arange(n) % 1280, y=np.arange(n) % 720, p=np.arange(n) % 2)
    assert validate_events(base, 1280, 720) is base
    for field, value, message in (
        ("t", -1, rf"t\[{n - 1}\]=-1 < t\[{n - 2}\]={n - 2}"),
        ("x", 1280, rf"x\[{n - 1}\]=1280 outside"),
        ("y", 720, rf"y\[{n - 1}\]=720 outside"),
        ("p", 2, rf"p\[{n - 1}\]=2 is not a polarity"),
    ):
        ev = base.copy()
        ev[field][-1] = value
        with pytest.raises(ValueError, match=message):
            validate_events(ev, 1280, 720)
    # without a sensor size only order and polarity are checked
    wide = base.copy()
    wide["x"][-1] = 60_000
    assert validate_events(wide) is wide


def test_searchsorted_left_reads_the_strided_time_field_like_numpy():
    from er_core.events import searchsorted_left

    rng = np.random.default_rng(3)
    ev = packet(np.sort(rng.integers(0, 1000, 5000)))
    t = ev["t"]
    assert not t.flags.c_contiguous
    q = np.array([-5, 0, 1, 17, 17, 500, 999, 1000, 5000])
    assert np.array_equal(searchsorted_left(t, q), np.searchsorted(t, q, side="left"))
    assert searchsorted_left(t[:0], [3]).tolist() == [0]
