"""Signal formation and preparation: binning, bad input, projection, normalisation."""

import numpy as np
import pytest

from er_core.chg import HarmonicVerifier
from er_core.chg.signal import bin_events, bin_signed_events, poly_basis, prepare


def test_bin_events_counts_exact_bins():
    t = np.array([0, 124, 125, 99_999, 100_000, -1], dtype=np.int64)
    t = np.sort(t)
    counts = bin_events([t, np.array([], dtype=np.int64)], 0, 100_000, 800)
    assert counts.shape == (2, 800)
    assert counts[0, 0] == 2  # 0 and 124 us fall in bin 0 (125 us bins)
    assert counts[0, 1] == 1
    assert counts[0, 799] == 1
    assert counts[0].sum() == 4  # -1 and 100000 lie outside [t0, t0 + window)
    assert counts[1].sum() == 0


def test_bin_events_per_roi_t0():
    t = np.array([1000, 1100], dtype=np.int64)
    counts = bin_events([t, t], np.array([1000, 0]), 1000, 10)
    assert counts[0, 0] == 1 and counts[0, 1] == 1
    assert counts[1].sum() == 0  # window [0, 1000) excludes both


def test_non_monotonic_timestamps_raise():
    t = np.array([10, 20, 15, 30], dtype=np.int64)
    with pytest.raises(
        ValueError, match=r"timestamps_us\[1\] is not monotonic: t\[2\]=15 < t\[1\]=20"
    ):
        bin_events([np.array([1], dtype=np.int64), t], 0, 100, 10)


@pytest.mark.parametrize(("window_us", "n_bins"), [(100_000, 640), (99_999, 640), (30_000, 97)])
def test_batched_binning_is_floor_of_rel_n_over_window(window_us, n_bins):
    """The compiled pass over distinct ROIs bins exactly as the integer formula, per-ROI
    t0 included, and equals the per-ROI path (taken when ROIs share one array)."""
    rng = np.random.default_rng(1)
    arrays = [
        np.sort(rng.integers(-5000, window_us + 5000, rng.integers(0, 3000))) for _ in range(9)
    ]
    t0 = rng.integers(-100, 100, 9)
    got = bin_events(arrays, t0, window_us, n_bins)
    ref = np.zeros((9, n_bins), np.float32)
    for b, t in enumerate(arrays):
        rel = t - t0[b]
        rel = rel[(rel >= 0) & (rel < window_us)]
        np.add.at(ref[b], (rel * n_bins) // window_us, 1)
    assert np.array_equal(got, ref)
    shared = bin_events([arrays[3]] * 2, t0[3], window_us, n_bins)
    assert np.array_equal(shared, np.stack([ref[3], ref[3]]))


def test_signed_binning_one_pass_equals_the_per_roi_path():
    """The compiled pass over distinct ROIs gives counts and ON - OFF exactly as binning
    all events and the ON events apart (the path ROIs sharing one array take)."""
    rng = np.random.default_rng(2)
    arrays = [np.sort(rng.integers(-500, 10_500, rng.integers(0, 2000))) for _ in range(7)]
    pols = [rng.integers(0, 2, t.size).astype(np.uint8) for t in arrays]
    t0 = rng.integers(-50, 50, 7)
    counts, signed = bin_signed_events(arrays, pols, t0, 10_000, 97)
    ref_c = bin_events(arrays, t0, 10_000, 97)
    ref_on = bin_events([t[p > 0] for t, p in zip(arrays, pols, strict=True)], t0, 10_000, 97)
    assert np.array_equal(counts, ref_c)
    assert np.array_equal(signed, 2 * ref_on - ref_c)
    shared_c, shared_s = bin_signed_events([arrays[2]] * 2, [pols[2]] * 2, t0[2], 10_000, 97)
    assert np.array_equal(shared_c[1], ref_c[2]) and np.array_equal(shared_s[1], signed[2])
    bad = np.array([10, 20, 15], dtype=np.int64)
    with pytest.raises(ValueError, match=r"timestamps_us\[1\] is not monotonic: t\[2\]=15"):
        bin_signed_events([arrays[0], bad], [pols[0], np.ones(3)], 0, 10_000, 97)
    with pytest.raises(ValueError, match=r"polarities\[0\] has shape \(2,\)"):
        bin_signed_events([arrays[0]], [np.ones(2)], 0, 10_000, 97)


@pytest.mark.parametrize("window_us", [0, -5])
def test_window_not_positive_raises(window_us):
    v = HarmonicVerifier("fft")
    with pytest.raises(ValueError, match=rf"window_us={window_us} must be > 0"):
        v.verify_events([np.array([1, 2], dtype=np.int64)], 0, window_us)


def test_float_timestamps_raise():
    with pytest.raises(ValueError, match=r"timestamps_us\[0\] must hold integers \[us\]"):
        bin_events([np.array([1.5, 2.5])], 0, 100, 10)


def test_t0_shape_checked():
    with pytest.raises(ValueError, match=r"t0_us must be an int or a \(2,\) array"):
        bin_events([np.array([1]), np.array([2])], np.array([0, 0, 0]), 100, 10)


def test_projection_removes_linear_trend_exactly():
    n = 800
    q = poly_basis(n, 1)
    np.testing.assert_allclose(q.T @ q, np.eye(2), atol=1e-12)
    rng = np.random.default_rng(3)
    base = rng.poisson(5.0, size=(1, n)).astype(float)
    ramp = np.linspace(-3.0, 3.0, n)[None, :]
    z0 = prepare(base, q, 1e-6)
    z1 = prepare(base + ramp, q, 1e-6)  # same mean count, so the same Poisson floor
    np.testing.assert_allclose(z0, z1, atol=1e-9)


def test_prepare_is_signed_and_robustly_scaled():
    rng = np.random.default_rng(4)
    s = rng.normal(100.0, 10.0, size=(1, 20_001))
    z = prepare(s, poly_basis(s.shape[1], 1), 1e-6)
    assert z.min() < -2 and z.max() > 2  # signed, not rectified
    assert abs(np.median(z)) < 1e-9
    assert np.std(z) == pytest.approx(1.0, rel=0.03)  # MAD scale = sigma for Gaussian noise
