"""Real recordings from ../shared/data/real (read in place; skipped when absent).

* LED beacon (ANU, academic use only, never copied here): bit clock 503.83 Hz at 30 m and
  100 m. Every complete 100 ms window with events is verified; the median must be
  503.8 Hz +- 0.5 % and at least 90 % of windows must hit it. Weights v2 (ratios
  read-out) hit 80 % / 73 %, the misses on the 252 / 168 Hz sub-harmonics that the UART
  bit patterns put into the data floor. v3 from the timestamps: 100 % / 90 %. With the
  polarities v3 hits 98 % at 30 m but only 67 % at 100 m: the beacon's signed series
  carries real lines of its data (at 126 / 630 Hz, beside the character rate), which the
  two-channel likelihood credits to the sub-harmonic 126 Hz (a strict xfail below).
* 120 Hz lamp flicker (event_camera_py test bag, ROI x 320-399, y 0-79): the count series
  has more power at 240 Hz than at 120 Hz; with the polarities the verifier must report
  120 Hz in >= 90 % of windows (the signed series carries the odd harmonics) and accept
  none as a rotor (the mains posterior, er_core/chg/scoring.py).
* Negative control (event_camera_codecs test bag, full frame): below the threshold.
* 3125 Hz beacon: outside the default 40-800 Hz grid. A verifier built for a custom grid
  (20 ms windows, 2-4 kHz, the shipped layers) does *not* resolve it: measured, the median
  fundamental of its first 20 windows is 3026 Hz and none of them lies within 25 Hz of
  3125 Hz, so that test is a strict xfail (it fails the suite the day it passes).
"""

import numpy as np
import pytest
from chg_real_data import FLICKER_BAG, NEGATIVE_BAG, REAL_DIR, load_bag_events, load_beacon_us
from chg_signals import line_amplitude

from er_core.chg import HarmonicVerifier
from er_core.chg.signal import bin_events

pytestmark = pytest.mark.skipif(not REAL_DIR.is_dir(), reason=f"{REAL_DIR} not present")

WINDOW_US = 100_000
BEACON_HZ = 503.83


@pytest.fixture(scope="module")
def chg():
    return HarmonicVerifier.pretrained()


def _windows(t_us: np.ndarray, window_us: int = WINDOW_US, n: int | None = None):
    """Consecutive complete windows from the first event; (trains, t0) of those with events."""
    if n is None:
        n = int((t_us[-1] - t_us[0]) // window_us)
    t0 = t_us[0] + window_us * np.arange(n)
    counts = np.diff(np.searchsorted(t_us, np.append(t0, t0[-1] + window_us)))
    t0 = t0[counts >= 8]
    return [t_us] * t0.size, t0


def _signed_windows(t_us: np.ndarray, p: np.ndarray):
    """(trains, polarities, t0): each window's own events and their polarities."""
    _, t0 = _windows(t_us)
    lo, hi = np.searchsorted(t_us, t0), np.searchsorted(t_us, t0 + WINDOW_US)
    return (
        [t_us[a:b] for a, b in zip(lo, hi, strict=True)],
        [p[a:b] for a, b in zip(lo, hi, strict=True)],
        t0,
    )


def _beacon_hits(res) -> np.ndarray:
    return np.abs(res.freq_hz - BEACON_HZ) <= 0.005 * BEACON_HZ


@pytest.mark.parametrize(("name", "min_hit"), [("504hz_30m", 0.9), ("504hz_100m", 0.9)])
def test_beacon_504hz(chg, name, min_hit):
    t, _ = load_beacon_us(name)
    trains, t0 = _windows(t)
    assert len(t0) > 150
    res = chg.verify_events(trains, t0, WINDOW_US)
    ok = _beacon_hits(res)
    assert abs(np.median(res.freq_hz) - BEACON_HZ) <= 0.005 * BEACON_HZ
    assert ok.mean() >= min_hit, f"hit fraction {ok.mean():.2f}"
    assert np.median(res.confidence[ok]) >= 0.8 * chg.threshold


@pytest.mark.parametrize(
    "name",
    [
        "504hz_30m",
        pytest.param(
            "504hz_100m",
            marks=pytest.mark.xfail(
                reason="measured: 67 % of windows with the polarities (the signed series' "
                "data lines at 126 / 630 Hz make the 126 Hz sub-harmonic the likelier comb)",
                strict=True,
            ),
        ),
    ],
)
def test_beacon_504hz_with_polarities(chg, name):
    trains, pols, t0 = _signed_windows(*load_beacon_us(name))
    ok = _beacon_hits(chg.verify_events(trains, t0, WINDOW_US, polarities=pols))
    assert ok.mean() >= 0.9, f"hit fraction {ok.mean():.2f}"


def test_flicker_120hz_not_240(chg):
    t, x, y, p = load_bag_events(FLICKER_BAG)
    assert t.size == 343_474  # decoder check against the README
    assert int(p.sum()) == 125_183  # ON events, as the source repository's test asserts
    roi = (x >= 320) & (x < 400) & (y < 80)
    trains, pols, t0 = _signed_windows(t[roi], p[roi])
    assert len(t0) == 20
    counts = bin_events(trains, t0, WINDOW_US, chg.config.n_bins)
    total = counts.sum(axis=0)
    # precondition from the README: the count series carries more power at 240 Hz
    assert line_amplitude(total, 240.0) > 2.0 * line_amplitude(total, 120.0)
    res = chg.verify_events(trains, t0, WINDOW_US, polarities=pols)
    at_f = np.abs(res.freq_hz - 120.0) <= 0.03 * 120.0
    assert at_f.mean() >= 0.9, res.freq_hz
    assert abs(np.median(res.freq_hz) - 120.0) <= 1.0
    # a mains line by its evidence: reported at 120 Hz, rejected as non-rotor
    assert not res.is_rotor.any(), res.confidence
    # from the timestamps alone (no polarity) most windows still read 120 Hz
    alone = chg.verify_events(trains, t0, WINDOW_US)
    assert np.mean(np.abs(alone.freq_hz - 120.0) <= 0.03 * 120.0) >= 0.75


def test_negative_control_below_threshold(chg):
    t, _, _, p = load_bag_events(NEGATIVE_BAG)
    trains, pols, t0 = _signed_windows(t, p)
    assert len(t0) == 12
    for res in (
        chg.verify_events(trains, t0, WINDOW_US),
        chg.verify_events(trains, t0, WINDOW_US, polarities=pols),
    ):
        assert np.all(res.confidence < chg.threshold), res.confidence
        assert np.median(res.confidence) < 0.5 * chg.threshold


@pytest.mark.xfail(
    reason="measured: the 3125 Hz clock is not the dominant periodicity of a short window "
    "(a 100 ms Hann FFT peaks at 8565 Hz; over 20 ms windows the CHG median is 3026 Hz, "
    "0 of 20 windows within 25 Hz of 3125); the README's 3123.8 Hz comes from the whole "
    "3.6 s file",
    strict=True,
)
def test_beacon_3125hz_with_custom_grid():
    from er_core.chg.config import ChgConfig

    # 3 x 4 kHz needs fs > 26.7 kHz: 20 ms in 1000 bins gives 50 kHz
    cfg = ChgConfig.default().replace(
        window_us=20_000,
        n_bins=1000,
        m_sketch=500,
        f_min_hz=2000.0,
        f_max_hz=4000.0,
        f_step_hz=25.0,
        mains_hz=(),
    )
    v = HarmonicVerifier.pretrained(config=cfg)
    t, _ = load_beacon_us("3125hz_30m")
    trains, t0 = _windows(t, 20_000, 20)
    res = v.verify_events(trains, t0, 20_000)
    assert abs(np.median(res.freq_hz) - 3123.8) <= 0.005 * 3123.8
