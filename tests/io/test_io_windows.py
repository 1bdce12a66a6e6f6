"""Consecutive windows of an event file with bounded memory (er_core.io.windows)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from er_core.events import EVENTS_DTYPE
from er_core.io import RecordingError, open_events, write_events
from er_core.io.windows import EventWindows


def _events(t):
    ev = np.zeros(len(t), EVENTS_DTYPE)
    ev["t"] = t
    ev["x"] = np.arange(len(t)) % 7
    ev["y"] = np.arange(len(t)) % 5
    return ev


@pytest.fixture
def npy(tmp_path):
    rng = np.random.default_rng(0)
    t = np.sort(rng.integers(5_000, 1_000_000, 5000))
    path = tmp_path / "ev.npy"
    write_events(path, _events(t), format="npy")
    return path, t


def test_windows_partition_the_stream_across_chunk_borders(npy):
    path, t = npy
    small = functools.partial(open_events, chunk_events=37)
    w = EventWindows(path, 8, 8, opener=small)
    assert w.first_time_us() == t[0]
    got = [w.take(k, k + 100_000) for k in range(10_000, 1_010_000, 100_000)]
    np.testing.assert_array_equal(np.concatenate(got)["t"], t[t >= 10_000])
    for k, chunk in zip(range(10_000, 1_010_000, 100_000), got, strict=True):
        assert chunk.size == ((t >= k) & (t < k + 100_000)).sum()
    assert w.exhausted
    w.restart()
    np.testing.assert_array_equal(w.take(0, 2_000_000)["t"], t)


def test_windows_go_forward_only(npy):
    path, _ = npy
    w = EventWindows(path)
    w.take(0, 100_000)
    with pytest.raises(ValueError, match=r"starts before the previous one ended \(100000 us\)"):
        w.take(50_000, 150_000)


def test_time_going_backwards_across_chunks_is_named(tmp_path):
    ev = np.concatenate([_events([10, 20, 30]), _events([25, 40])])
    path = tmp_path / "bad.npy"
    np.save(path, ev)
    w = EventWindows(path, opener=functools.partial(open_events, chunk_events=3))
    # the stream's own check or the windows' across chunk borders, whichever sees it first
    with pytest.raises(RecordingError, match=r"bad.npy: .*t=25 .*t=30"):
        w.take(0, 100)


def test_events_off_the_sensor_are_named(npy):
    path, _ = npy
    w = EventWindows(path, 4, 4)
    with pytest.raises(RecordingError, match=r"ev.npy"):
        w.take(0, 1_000_000)
