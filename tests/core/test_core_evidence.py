"""Harmonic evidence pooled across windows per bearing (er_core.evidence)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from er_core.chg import HarmonicVerifier
from er_core.evidence import (
    EvidenceMemory,
    IntegrationConfig,
    evidence_null,
    polarity_imbalance,
    suffix_lengths,
)

WINDOW = 100_000


@pytest.fixture(scope="module")
def verifier():
    return HarmonicVerifier.pretrained()


def pulse_train(rng, f_hz=200.0, per_pass=3.0, noise=100):
    """A weak blade-pass train (Poisson events per pass over 30 % of the period, random
    phase) plus white background, in one window [us]."""
    period = 1e6 / f_hz
    starts = rng.uniform(0, period) + period * np.arange(int(WINDOW / period))
    k = rng.poisson(per_pass, starts.size)
    t = np.repeat(starts, k) + rng.uniform(0, 0.3 * period, k.sum())
    t = np.concatenate([t, rng.uniform(0, WINDOW, noise)])
    return np.sort(t[t < WINDOW]).astype(np.int64)


def window_of(verifier, trains):
    res = verifier.verify_events(trains, 0, WINDOW)
    return res.spectrum, res.confidence


def test_suffix_lengths_are_dyadic_and_end_at_the_pool_size():
    assert suffix_lengths(1) == ()
    assert suffix_lengths(2) == (2,)
    assert suffix_lengths(16) == (2, 4, 8, 16)
    assert suffix_lengths(6) == (2, 4, 6)


def test_one_window_leaves_the_confidences_unchanged(verifier):
    mem = EvidenceMemory(verifier, IntegrationConfig.default().replace(windows=1), WINDOW)
    assert mem.null is None
    rng = np.random.default_rng(0)
    spec, conf = window_of(verifier, [pulse_train(rng), pulse_train(rng)])
    for t in range(3):
        out, _ = mem.update(t * WINDOW, np.zeros(2), np.zeros(2), spec, conf)
        assert np.array_equal(out, conf)
    assert mem.cells == []


def test_pooled_white_noise_keeps_the_single_window_false_alarm_rate(verifier):
    """The mapping is a calibration: m pooled white-noise windows exceed the single-window
    null's 99th percentile about as often as one window does (1 %)."""
    cfg = IntegrationConfig.default().replace(windows=4)
    null = evidence_null(verifier, WINDOW, cfg)
    p99 = float(np.quantile(null.conf, 0.99))
    rng = np.random.default_rng(123)  # not the calibration's seed
    rois = [np.sort(rng.integers(0, WINDOW, rng.integers(24, 800))) for _ in range(2400)]
    spec = verifier.verify_events(rois, 0, WINDOW).spectrum.astype(float)
    for m in (2, 4):
        groups = spec[: (spec.shape[0] // m) * m].reshape(-1, m, spec.shape[1]).mean(axis=1)
        s, _ = null.statistic(groups)
        eq = np.array([null.equivalent_confidence(float(x), m) for x in s])
        assert 0.002 <= (eq > p99).mean() <= 0.035, m


def test_a_weak_rotor_at_one_bearing_gains_confidence_window_by_window(verifier):
    rng = np.random.default_rng(5)
    mem = EvidenceMemory(verifier, IntegrationConfig.default().replace(windows=8), WINDOW)
    singles, pooled = [], []
    for k in range(8):
        spec, conf = window_of(verifier, [pulse_train(rng)])
        out, freq = mem.update(k * WINDOW, np.array([0.1]), np.array([0.02]), spec, conf)
        assert np.isnan(freq[0]) == (out[0] == conf[0])  # a pooled peak only where it won
        singles.append(conf[0])
        pooled.append(out[0])
        assert out[0] >= conf[0]  # never below the window's own evidence
    assert len(mem.cells) == 1 and len(mem.cells[0].spectra) == 8
    assert max(singles) < verifier.threshold  # no single window is a detection ...
    assert pooled[-1] >= verifier.threshold  # ... eight at one bearing are
    assert pooled[-1] > 1.5 * np.median(singles)
    assert abs(freq[0] - 200.0) <= 4.0  # the pooled peak is the blade-pass line


def test_trains_at_distinct_bearings_are_not_pooled(verifier):
    rng = np.random.default_rng(5)
    mem = EvidenceMemory(
        verifier, IntegrationConfig.default().replace(windows=8, gate_deg=0.1), WINDOW
    )
    for k in range(6):
        spec, conf = window_of(verifier, [pulse_train(rng)])
        az = np.array([math.radians(0.5 * k)])  # a new bearing every window
        out, _ = mem.update(k * WINDOW, az, np.zeros(1), spec, conf)
        assert out[0] == conf[0]
    assert len(mem.cells) == 6


def test_a_second_support_of_one_target_is_not_counted_twice(verifier):
    rng = np.random.default_rng(7)
    mem = EvidenceMemory(verifier, IntegrationConfig.default().replace(windows=8), WINDOW)
    bearing = np.zeros(2)
    for k in range(4):
        spec, conf = window_of(verifier, [pulse_train(rng), pulse_train(rng)])
        out, _ = mem.update(k * WINDOW, bearing, bearing, spec, conf)
        weaker = int(np.argmin(conf))
        assert out[weaker] == conf[weaker]  # the second support keeps its own evidence
    assert len(mem.cells) == 1 and len(mem.cells[0].spectra) == 4


def test_cells_expire_after_the_hold_time(verifier):
    rng = np.random.default_rng(9)
    cfg = IntegrationConfig.default().replace(windows=4, hold_us=300_000)
    mem = EvidenceMemory(verifier, cfg, WINDOW)
    spec, conf = window_of(verifier, [pulse_train(rng)])
    mem.update(0, np.zeros(1), np.zeros(1), spec, conf)
    mem.update(WINDOW, np.zeros(1), np.zeros(1), spec, conf)
    assert len(mem.cells[0].spectra) == 2
    out, _ = mem.update(WINDOW + 400_000, np.zeros(1), np.zeros(1), spec, conf)
    assert out[0] == conf[0] and len(mem.cells) == 1 and len(mem.cells[0].spectra) == 1


def test_a_scorer_without_a_spectrum_cannot_be_pooled():
    with pytest.raises(ValueError, match="'count' has no spectrum to pool"):
        EvidenceMemory(
            HarmonicVerifier.pretrained(scorer="count"), IntegrationConfig.default(), WINDOW
        )
    # a sparse spectrum (OMP: 3 groups, white-noise median 0) pools on its mean level
    cs = EvidenceMemory(
        HarmonicVerifier.pretrained(scorer="cs"), IntegrationConfig.default(), WINDOW
    )
    assert cs.null.floor > 0


def test_integration_config_is_checked():
    with pytest.raises(ValueError, match=r"integration\.windows=0"):
        IntegrationConfig.default().replace(windows=0)
    with pytest.raises(ValueError, match="gate_deg"):
        IntegrationConfig.default().replace(gate_deg=0.0)


def test_polarity_imbalance_is_pooled_per_window_over_a_cells_windows(verifier):
    """Two bearings, three windows: a candidate's pooled imbalance is sum |ON - OFF| / sum
    events over its cell's last ``windows`` windows; a second support keeps its own. An
    edge swept one way then back (all ON, then all OFF) stays one-sided."""
    rng = np.random.default_rng(3)
    mem = EvidenceMemory(verifier, IntegrationConfig.default().replace(windows=2), WINDOW)
    az = np.radians([0.0, 3.0, 3.0])  # the third: a second support of the second bearing
    own = np.array([[[10, 20], [30, 30], [1, 4]], [[7, 10], [0, 40], [2, 2]],
                    [[3, 4], [5, 10], [3, 3]]])  # fmt: skip
    expected = [[0.0, 1.0], [4 / 30, 1.0], [6 / 14, 40 / 50]]
    for k in range(3):
        spec, _ = window_of(verifier, [pulse_train(rng) for _ in range(3)])
        conf = np.array([3.0, 2.0, 1.0])  # the weakest of one bearing is its second support
        mem.update(k * WINDOW, az, np.zeros(3), spec, conf, own[k])
        on, n = own[k][2]
        assert mem.pooled_imbalance.tolist() == pytest.approx([*expected[k], abs(2 * on - n) / n])
    mem.update(3 * WINDOW, az[:1], np.zeros(1), spec[:1], conf[:1])  # no counts passed
    assert mem.pooled_imbalance.tolist() == [1.0]
    assert polarity_imbalance(np.array([0, 3]), np.array([0, 4])).tolist() == [1.0, 0.75]
