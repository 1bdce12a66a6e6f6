"""The shipped verifier on event trains from a generator written apart from
``er_core.chg.synth`` (the issue's outside check): blade passes as Poisson event bursts at
a random phase with missing passes, timing jitter and optional ON/OFF double pulses over
background events, against white noise, 3-25 Hz flutter, a single burst and mains
flicker. CHG-LISTA must rank them clearly better than the FFT peak."""

from __future__ import annotations

import numpy as np
import pytest

from er_core.chg import HarmonicVerifier
from er_core.chg.evaluate import average_precision

W_US = 100_000


def _propeller(rng, f0):
    period = 1e6 / f0
    passes = np.arange(rng.uniform(0, period), W_US, period)
    passes = passes[rng.random(passes.size) > rng.uniform(0, 0.5)]  # missing passes
    per_pass, jitter = rng.uniform(0.5, 4), rng.uniform(20, 300)
    double = rng.random() < 0.3
    ev = [rng.uniform(0, W_US, rng.poisson(rng.uniform(200, 3000) * W_US * 1e-6))]
    for p in passes:
        n = rng.poisson(per_pass)
        ev.append(p + rng.uniform(0, 0.15 * period, n) + rng.normal(0, jitter, n))
        if double:  # the blade's trailing edge, opposite polarity, half a pass later
            ev.append(p + 0.5 * period + rng.uniform(0, 0.15 * period, rng.poisson(per_pass)))
    t = np.concatenate(ev)
    return np.sort(t[(t >= 0) & (t < W_US)]).astype(np.int64)


def _modulated(rng, f_mod, rate):
    t = rng.uniform(0, W_US, rng.poisson(2 * rate * W_US * 1e-6))
    gain = 0.5 * (1 + 0.9 * np.sin(2 * np.pi * f_mod * t * 1e-6 + rng.uniform(0, 2 * np.pi)))
    return np.sort(t[rng.random(t.size) < gain]).astype(np.int64)


def _negative(rng):
    kind = rng.integers(4)
    rate = rng.uniform(500, 6000)
    if kind == 0:  # white noise
        return np.sort(rng.uniform(0, W_US, rng.poisson(rate * W_US * 1e-6))).astype(np.int64)
    if kind == 1:  # kite / wing-beat flutter
        return _modulated(rng, rng.uniform(3, 25), rate)
    if kind == 2:  # one burst (a swept edge) over a floor
        c, n = rng.uniform(0, W_US), rng.poisson(rng.uniform(250, 2000))
        t = np.concatenate([rng.normal(c, rng.uniform(500, 5000), n), rng.uniform(0, W_US, n)])
        return np.sort(t[(t >= 0) & (t < W_US)]).astype(np.int64)
    return _modulated(rng, rng.choice([100.0, 120.0]), rate)  # mains flicker


@pytest.mark.parametrize("seed", [0, 1])
def test_chg_beats_the_fft_peak_on_outside_trains(seed):
    rng = np.random.default_rng(seed)
    f0 = rng.uniform(90, 780, 300)
    trains = [_propeller(rng, f) for f in f0] + [_negative(rng) for _ in range(300)]
    label = np.r_[np.ones(300, bool), np.zeros(300, bool)]
    ap, acc = {}, {}
    for name in ("chg", "fft"):
        res = HarmonicVerifier.pretrained(scorer=name).verify_events(trains, 0, W_US)
        ap[name] = average_precision(np.nan_to_num(res.confidence), label)
        acc[name] = np.mean(np.abs(res.freq_hz[:300] - f0) <= np.maximum(2.0, 0.03 * f0))
    # measured (seeds 0/1/2): CHG v2 AP 0.83 / 0.80 / 0.79, FFT 0.52 / 0.50 / 0.53, CHG v1
    # 0.63 / 0.63 / 0.60; fundamental within max(2 Hz, 3 %): v2 0.53 / 0.44 / 0.46, FFT
    # 0.47 / 0.41 / 0.47
    assert ap["chg"] >= ap["fft"] + 0.15
    assert acc["chg"] >= acc["fft"] - 0.03
