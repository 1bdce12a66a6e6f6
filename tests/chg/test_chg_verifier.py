"""HarmonicVerifier behaviour: tones, invariances, octave traps, batching, bad input."""

import numpy as np
import pytest
from chg_signals import (
    N_BINS,
    WINDOW_US,
    edge_rates,
    events_from_rate,
    line_amplitude,
    pulse_rate,
    to_counts,
    tone_rate,
)

from er_core.chg import SCORERS, HarmonicVerifier, make_scorer


@pytest.fixture(scope="module")
def chg():
    return HarmonicVerifier.pretrained()


@pytest.fixture(scope="module")
def fft():
    return HarmonicVerifier.pretrained(scorer="fft")


def _step(v):
    return v.freqs_hz[1] - v.freqs_hz[0]


TONES_HZ = [61.0, 137.0, 252.0, 411.0, 655.0, 781.0]


@pytest.mark.parametrize("f_hz", TONES_HZ)
def test_clean_tone_recovered_within_one_grid_step(chg, f_hz):
    counts = to_counts(tone_rate(f_hz))[None, :]
    res = chg.verify_counts(counts)
    assert abs(res.freq_hz[0] - f_hz) <= _step(chg)
    # well above the 1 %-false-positive threshold (measured 1.5-2.2x with weights v2,
    # whose local ratio is against the recovered spectrum's own bins; v1: 2.2-3.1x)
    assert res.confidence[0] >= 1.4 * chg.threshold


@pytest.mark.parametrize("f_hz", [97.0, 301.0, 640.0])
def test_clean_pulse_train_recovered(chg, f_hz):
    counts = to_counts(pulse_rate(f_hz, duty=0.3, off_amp=0.5))[None, :]
    res = chg.verify_counts(counts)
    assert abs(res.freq_hz[0] - f_hz) <= _step(chg)
    assert res.confidence[0] >= chg.threshold


def test_result_shapes(chg):
    counts = np.stack([to_counts(tone_rate(f)) for f in (100.0, 200.0, 300.0)])
    res = chg.verify_counts(counts)
    f = chg.freqs_hz.size
    assert res.freq_hz.shape == (3,) and res.confidence.shape == (3,)
    assert res.spectrum.shape == (3, f) and res.freqs_hz.shape == (f,)
    assert res.is_rotor.dtype == bool


def test_phase_invariance(chg):
    phases = np.linspace(0.0, 2 * np.pi, 8, endpoint=False)
    counts = np.stack([to_counts(tone_rate(333.0, phase=p)) for p in phases])
    res = chg.verify_counts(counts)
    assert np.all(np.abs(res.freq_hz - 333.0) <= _step(chg))
    assert np.ptp(res.freq_hz) <= 1.0
    assert res.confidence.std() / res.confidence.mean() < 0.15


def test_linear_drift_invariance(chg):
    base = to_counts(pulse_rate(211.0, duty=0.3, off_amp=0.6))
    ramp = np.linspace(-0.4, 0.4, N_BINS) * base.min()  # zero-mean ramp, counts stay >= 0
    res = chg.verify_counts(np.stack([base, base + ramp, base - ramp]))
    np.testing.assert_allclose(res.spectrum[1], res.spectrum[0], rtol=1e-3, atol=1e-4)
    np.testing.assert_allclose(res.spectrum[2], res.spectrum[0], rtol=1e-3, atol=1e-4)
    assert np.ptp(res.freq_hz) < 1e-3


OCTAVE_HZ = [92.0, 150.0, 227.0, 333.0, 505.0]


@pytest.mark.parametrize("f_hz", OCTAVE_HZ)
def test_no_octave_error_when_2f_line_dominates(chg, f_hz):
    counts = to_counts(pulse_rate(f_hz, duty=0.45, off_amp=0.9))
    # precondition: the test signal really puts more power at 2f0 than at f0
    assert line_amplitude(counts, 2 * f_hz) > 2.0 * line_amplitude(counts, f_hz)
    res = chg.verify_counts(counts[None, :])
    assert abs(res.freq_hz[0] - f_hz) <= max(2.0, 0.03 * f_hz)


def test_fft_baseline_falls_into_the_octave_trap(fft):
    # the same signals fool the FFT peak: this is what the CHG test above guards against
    inside = [f for f in OCTAVE_HZ if 2 * f <= fft.freqs_hz[-1]]  # 2f0 must be on the grid
    counts = np.stack([to_counts(pulse_rate(f, duty=0.45, off_amp=0.9)) for f in inside])
    res = fft.verify_counts(counts)
    assert np.all(np.abs(res.freq_hz - 2 * np.asarray(inside)) <= 3.0)


def test_batched_equals_unbatched(chg):
    rng = np.random.default_rng(7)
    trains = [
        events_from_rate(rng, pulse_rate(f, duty=0.35, peak_hz=8000.0, floor_hz=3000.0), 5_000)
        for f in (120.0, 260.0, 450.0, 700.0)
    ]
    trains.append(np.array([], dtype=np.int64))
    t0 = np.full(len(trains), 5_000)
    batch = chg.verify_events(trains, t0, WINDOW_US)
    for i, tr in enumerate(trains):
        one = chg.verify_events([tr], 5_000, WINDOW_US)
        np.testing.assert_allclose(one.spectrum[0], batch.spectrum[i], rtol=1e-4, atol=1e-5)
        np.testing.assert_allclose(one.confidence[0], batch.confidence[i], rtol=1e-4)
        np.testing.assert_allclose(one.freq_hz[0], batch.freq_hz[i], atol=1e-3, equal_nan=True)


def test_empty_roi_gives_zero_confidence(chg):
    res = chg.verify_events(
        [np.array([], dtype=np.int64), np.array([5], dtype=np.int64)], 0, WINDOW_US
    )
    assert np.all(res.confidence == 0.0)
    assert np.all(np.isnan(res.freq_hz))
    assert np.all(res.spectrum == 0.0)
    assert not res.is_rotor.any()


def test_empty_batch(chg):
    res = chg.verify_events([], 0, WINDOW_US)
    assert res.freq_hz.shape == (0,) and res.spectrum.shape == (0, chg.freqs_hz.size)


def test_bad_counts_shape_raises(chg):
    with pytest.raises(ValueError, match=r"counts must be \(B, 640\), got shape \(2, 639\)"):
        chg.verify_counts(np.zeros((2, 639)))


def test_negative_counts_raise(chg):
    with pytest.raises(ValueError, match=r"counts must be finite and >= 0"):
        chg.verify_counts(-np.ones((1, N_BINS)))


def test_scorer_registry_names_and_error():
    assert set(SCORERS) == {"chg", "comb", "cs", "fft", "count", "hsum"}
    with pytest.raises(
        ValueError, match=r"unknown scorer 'music' \(valid: chg, comb, cs, fft, count, hsum\)"
    ):
        make_scorer("music")


@pytest.mark.parametrize("name", ["chg", "comb", "cs", "fft", "count", "hsum"])
def test_every_scorer_runs_through_the_same_interface(name):
    v = HarmonicVerifier.pretrained(scorer=name)
    counts = np.stack([to_counts(tone_rate(250.0)), np.full(N_BINS, 20.0)])
    res = v.verify_counts(counts)
    assert res.spectrum.shape == (2, v.freqs_hz.size)
    assert np.isfinite(v.threshold)
    if name != "count":
        assert abs(res.freq_hz[0] - 250.0) <= 3.0
        assert res.confidence[0] > res.confidence[1]


def test_other_window_reuses_schedule(chg):
    rate = tone_rate(300.0)
    counts = to_counts(rate)[None, :]
    # the same 640 bins declared as a 50 ms window: the tone is now at 600 Hz
    res = chg.verify_counts(counts, window_us=50_000)
    assert abs(res.freq_hz[0] - 600.0) <= 6.0


def _burst_rate(center_s: float, width_s: float, peak_hz: float, floor_hz: float = 2_000.0):
    from chg_signals import _t_sub_s

    t = _t_sub_s()
    return floor_hz + peak_hz * np.exp(-0.5 * ((t - center_s) / width_s) ** 2)


def test_regression_local_ratio_exploded_on_sparse_spectra(chg):
    # bug: c = r / (mean of recovered neighbours + eps) blew up for any strong input,
    # because group shrinkage sets the neighbours to 0; a burst and a wing beat scored
    # like rotors. The reference is now the dense DFT floor (scoring.py).
    rng = np.random.default_rng(31)
    burst = to_counts(_burst_rate(0.05, 0.002, 400_000.0))
    t = np.linspace(0, 0.1, burst.size * 20, endpoint=False)
    wing = to_counts(2_000.0 + 60_000.0 * np.exp(-0.5 * (((t * 9.0) % 1.0 - 0.5) / 0.05) ** 2))
    rotor = to_counts(pulse_rate(233.0, duty=0.3, off_amp=0.5, peak_hz=30_000.0))
    counts = rng.poisson(np.stack([burst, wing, rotor])).astype(np.float32)
    res = chg.verify_counts(counts)
    assert res.confidence[0] < chg.threshold and res.confidence[1] < chg.threshold
    assert res.confidence[2] >= chg.threshold
    assert abs(res.freq_hz[2] - 233.0) <= 0.03 * 233.0


def test_mains_line_from_counts_alone_is_reported_but_rejected(chg):
    lamp = to_counts(pulse_rate(120.0, duty=0.45, off_amp=0.9))  # 2f line > f line
    rotor = to_counts(pulse_rate(137.0, duty=0.45, off_amp=0.9))
    res = chg.verify_counts(np.stack([lamp, rotor]))
    assert abs(res.freq_hz[0] - 120.0) <= 2.0  # the fundamental, not 240 Hz
    assert not res.is_rotor[0] and res.confidence[0] < 0.1 * res.confidence[1]
    assert abs(res.freq_hz[1] - 137.0) <= 0.03 * 137.0 and res.is_rotor[1]


@pytest.mark.parametrize("mains_hz", [100.0, 120.0])
def test_rotor_on_a_mains_line_stays_detectable_by_its_polarity(chg, mains_hz):
    # a lamp's OFF edges lag its ON edges by half a period, a rotor's by a blade's width
    lamp = [to_counts(r) for r in edge_rates(mains_hz, duty=0.5, off_amp=1.0, width_cyc=0.1)]
    rotor = [to_counts(r) for r in edge_rates(mains_hz, duty=0.2, off_amp=0.7)]
    on, off = (np.stack(c) for c in zip(lamp, rotor, strict=True))
    res = chg.verify_counts(on + off, signed=on - off)
    assert np.all(np.abs(res.freq_hz - mains_hz) <= 2.0), res.freq_hz
    assert not res.is_rotor[0] and res.is_rotor[1], res.confidence
    # without the polarities the same rotor is taken for the lamp
    assert not chg.verify_counts(on + off).is_rotor[1]


def test_ratios_readout_reports_the_fundamental_of_the_recovered_lines():
    import torch

    from er_core.chg import ChgConfig
    from er_core.chg.lista import ChgLista

    model = ChgLista(ChgConfig.default().replace(readout="ratios"))  # weights v1 / v2
    tab, ro = model.tables, model.readout
    n_f = tab.freqs_hz.size

    def lines_at(amps: dict[float, float]) -> torch.Tensor:
        e = torch.zeros(1, tab.n_lines + 2)
        for f_hz, a in amps.items():
            e[0, round(f_hz / tab.step_hz) + 1] = a**2
        return e

    def bin_of(f_hz: float) -> int:
        return int(np.argmin(np.abs(tab.freqs_hz - f_hz)))

    r = torch.zeros(1, n_f)
    r[0, bin_of(300.0)] = 10.0
    d = torch.full((1, n_f), 0.5)
    d[0, bin_of(300.0)] = 10.0
    flat_at_150 = d.clone()
    d[0, bin_of(148.0) : bin_of(152.0) + 1] = 3.0  # the dense spectrum has a line at 150 Hz
    # strong 300, 600, 900 Hz comb alone: the fundamental is 300 Hz
    _, f, _ = ro(r, d, lines_at({300.0: 10.0, 600.0: 5.0, 900.0: 3.0}))
    assert abs(float(f[0]) - 300.0) < 1e-3
    # plus real lines at 150 and 450 Hz (odd multiples of 150): the fundamental is 150 Hz
    _, f, _ = ro(r, d, lines_at({300.0: 10.0, 600.0: 5.0, 900.0: 3.0, 150.0: 3.0, 450.0: 3.0}))
    assert abs(float(f[0]) - 150.0) < 1e-3
    # the same odd lines below the noise gate are not evidence
    weak = 0.5 * tab.octave_snr / np.sqrt(2.0)
    _, f, _ = ro(r, d, lines_at({300.0: 10.0, 600.0: 5.0, 150.0: weak, 450.0: weak}))
    assert abs(float(f[0]) - 300.0) < 1e-3
    # nor are recovered odd lines where the dense spectrum shows no line at 150 Hz
    strong = {300.0: 10.0, 600.0: 5.0, 900.0: 3.0, 150.0: 3.0, 450.0: 3.0}
    _, f, _ = ro(r, flat_at_150, lines_at(strong))
    assert abs(float(f[0]) - 300.0) < 1e-3
