"""Real recordings from ../shared/data/real (read in place; skipped when absent).

* LED beacon (ANU, academic use only, never copied here): bit clock 503.83 Hz at 30 m and
  100 m. Every complete 100 ms window with events is verified; the median must be
  503.8 Hz +- 0.5 % and most windows must hit it. Measured with the shipped weights:
  30 m 146 / 182 windows (80 %), 100 m 124 / 171 (73 %); medians 503.8 and 503.7 Hz.
  The misses are sub-harmonics (252 or 168 Hz; all of them at 30 m, 74 % at 100 m):
  the UART bit patterns put real lines at 504 / 2 and 504 / 3 multiples,
  as strong relative to the 504 Hz comb as the odd lines of an octave-trap pulse train,
  and the read-out that keeps those trains at f0 (``octave_ratio``) then flips such
  windows. The bounds below sit a little under the measurement.
* 120 Hz lamp flicker (event_camera_py test bag, ROI x 320-399, y 0-79): the count series
  has more power at 240 Hz than at 120 Hz; the verifier must report 120 Hz. The lamp is
  mains-locked, so its confidence is 0 (non-rotor) by design.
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


@pytest.mark.parametrize(("name", "min_hit"), [("504hz_30m", 0.75), ("504hz_100m", 0.65)])
def test_beacon_504hz(chg, name, min_hit):
    t = load_beacon_us(name)
    trains, t0 = _windows(t)
    assert len(t0) > 150
    res = chg.verify_events(trains, t0, WINDOW_US)
    ok = np.abs(res.freq_hz - BEACON_HZ) <= 0.005 * BEACON_HZ
    assert abs(np.median(res.freq_hz) - BEACON_HZ) <= 0.005 * BEACON_HZ
    assert ok.mean() >= min_hit, f"hit fraction {ok.mean():.2f}"
    # the misses are sub-harmonics of the bit clock, never octaves up or random lines
    sub = np.abs(res.freq_hz[~ok, None] - BEACON_HZ / np.array([2.0, 3.0])) <= 0.01 * BEACON_HZ
    assert sub.any(axis=1).mean() >= 0.7
    assert np.median(res.confidence[ok]) >= 0.8 * chg.threshold


def test_flicker_120hz_not_240(chg):
    t, x, y = load_bag_events(FLICKER_BAG)
    assert t.size == 343_474  # decoder check against the README
    roi = (x >= 320) & (x < 400) & (y < 80)
    t = t[roi]
    trains, t0 = _windows(t)
    assert len(t0) == 20
    counts = bin_events(trains, t0, WINDOW_US, chg.config.n_bins)
    total = counts.sum(axis=0)
    # precondition from the README: the count series carries more power at 240 Hz
    assert line_amplitude(total, 240.0) > 2.0 * line_amplitude(total, 120.0)
    res = chg.verify_events(trains, t0, WINDOW_US)
    at_f = np.abs(res.freq_hz - 120.0) <= 0.03 * 120.0
    at_2f = np.abs(res.freq_hz - 240.0) <= 0.03 * 240.0
    assert at_f.mean() >= 0.75 and at_2f.mean() <= 0.2, res.freq_hz
    assert abs(np.median(res.freq_hz) - 120.0) <= 1.0
    # mains-locked: reported at 120 Hz, rejected as non-rotor
    assert not res.is_rotor[at_f].any()


def test_negative_control_below_threshold(chg):
    t, _, _ = load_bag_events(NEGATIVE_BAG)
    trains, t0 = _windows(t)
    assert len(t0) == 12
    res = chg.verify_events(trains, t0, WINDOW_US)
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
    t = load_beacon_us("3125hz_30m")
    trains, t0 = _windows(t, 20_000, 20)
    res = v.verify_events(trains, t0, 20_000)
    assert abs(np.median(res.freq_hz) - 3123.8) <= 0.005 * 3123.8
