"""Hand-built test signals for the CHG tests (expected-rate count series and event trains)."""

from __future__ import annotations

import numpy as np

WINDOW_US = 100_000
N_BINS = 640
SUB = 20  # sub-samples per bin for the midpoint rule (12800 sub-samples)


def _t_sub_s() -> np.ndarray:
    dt = WINDOW_US * 1e-6 / (N_BINS * SUB)
    return (np.arange(N_BINS * SUB) + 0.5) * dt


def to_counts(rate: np.ndarray) -> np.ndarray:
    """Expected counts per bin (N,) from a rate [events/s] sampled on the sub-grid."""
    dt = WINDOW_US * 1e-6 / (N_BINS * SUB)
    return rate.reshape(N_BINS, SUB).sum(axis=1) * dt


def tone_rate(f_hz: float, phase: float = 0.0, mean_hz: float = 20_000.0, depth: float = 0.8):
    """Sinusoidally modulated event rate [events/s] on the sub-grid."""
    t = _t_sub_s()
    return mean_hz * (1.0 + depth * np.cos(2 * np.pi * f_hz * t + phase))


def edge_rates(
    f_hz: float,
    *,
    duty: float = 0.45,
    off_amp: float = 0.9,
    width_cyc: float = 0.05,
    phase_cyc: float = 0.0,
    peak_hz: float = 60_000.0,
    floor_hz: float = 2_000.0,
) -> tuple[np.ndarray, np.ndarray]:
    """(ON, OFF) event rates [events/s]: an ON edge pulse per period at 0, an OFF one at
    ``duty`` (a lamp: duty 0.5, off_amp 1), the floor split evenly."""
    t = _t_sub_s()
    c = f_hz * t + phase_cyc

    def train(offset: float) -> np.ndarray:
        d = (c - offset) % 1.0
        d = np.minimum(d, 1.0 - d)
        return np.exp(-0.5 * (d / width_cyc) ** 2)

    return 0.5 * floor_hz + peak_hz * train(0.0), 0.5 * floor_hz + peak_hz * off_amp * train(duty)


def pulse_rate(f_hz: float, **kwargs) -> np.ndarray:
    """Two edge pulses per period (ON at 0, OFF at ``duty``), all events: 2f0 can exceed
    f0 (keywords of :func:`edge_rates`)."""
    on, off = edge_rates(f_hz, **kwargs)
    return on + off


def line_amplitude(counts: np.ndarray, f_hz: float) -> float:
    """|DFT| of a count series at f_hz (for preconditions on the test signals)."""
    t = (np.arange(counts.size) + 0.5) * WINDOW_US * 1e-6 / counts.size
    x = counts - counts.mean()
    return float(np.abs(np.sum(x * np.exp(-2j * np.pi * f_hz * t))))


def events_from_rate(rng: np.random.Generator, rate: np.ndarray, t0_us: int = 0) -> np.ndarray:
    """Poisson event timestamps [us] (sorted int64) from a sub-grid rate."""
    dt_us = WINDOW_US / rate.size
    lam = rate * dt_us * 1e-6
    k = rng.poisson(lam)
    idx = np.repeat(np.arange(rate.size), k)
    t = t0_us + np.floor((idx + rng.random(idx.size)) * dt_us).astype(np.int64)
    return np.sort(t)
