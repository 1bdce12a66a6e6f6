"""Issue 22, point 4: long jobs show progress against a known total."""

from __future__ import annotations

import numpy as np

from er_core.detect import window_count
from er_core.events import EVENTS_DTYPE, iter_windows
from er_core.pipeline import progress_iter


def test_window_count_is_the_number_of_windows_a_recording_yields():
    empty = np.zeros(0, EVENTS_DTYPE)
    for t0, t1 in ((0, 1_000_000), (5, 1_000_006), (0, 1)):
        n = len(list(iter_windows(empty, 100_000, t0_us=t0, t1_us=t1)))
        assert window_count(t0, t1, 100_000) == n
    assert window_count(0, 1_000_000, 100_000) == 10
    assert window_count(0, 1_000_001, 100_000) == 11


def test_the_bar_shows_the_total_and_what_it_counts(capsys):
    assert list(progress_iter(range(3), 3, unit="step", desc="expert greedy")) == [0, 1, 2]
    err = capsys.readouterr().err
    assert "expert greedy" in err and "3/3" in err and "step" in err


def test_a_tty_only_bar_is_silent_in_a_log(capsys):
    assert list(progress_iter(range(3), 3, tty_only=True)) == [0, 1, 2]
    assert capsys.readouterr().err == ""
