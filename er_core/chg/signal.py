"""Signal formation and preparation: ROI events -> N-bin count series -> signed residual z.

Design notes:
    The polynomial projection uses an orthonormal basis Q (N, q+1) of the nuisance
    subspace, so ``P_perp s = s - (s Q) Q^T`` costs 4 N (q+1) FLOPs instead of N^2.
    The robust scale is ``max(1.4826 MAD, sqrt(mean count))``: for sparse ROI trains most
    bins hold the same (zero) count and the MAD collapses to ~0, which would blow a few
    events up to huge z values; the Poisson floor sqrt(mean count) is the shot-noise
    standard deviation of a bin, so z stays in noise units either way. The residual stays
    signed (no rectification), as the paper prescribes.
"""

from __future__ import annotations

from collections.abc import Sequence

import numba
import numpy as np

MAD_TO_SIGMA = 1.4826


def _as_t0_array(t0_us: int | np.ndarray, n_rois: int) -> np.ndarray:
    t0 = np.asarray(t0_us)
    if t0.ndim == 0:
        return np.full(n_rois, int(t0), dtype=np.int64)
    if t0.shape != (n_rois,):
        raise ValueError(f"t0_us must be an int or a ({n_rois},) array, got shape {t0.shape}")
    if not np.issubdtype(t0.dtype, np.integer):
        raise ValueError(f"t0_us must hold integers [us], got dtype {t0.dtype}")
    return t0.astype(np.int64)


def _checked_window(timestamps_us: Sequence[np.ndarray], window_us: int) -> int:
    if isinstance(timestamps_us, np.ndarray) and timestamps_us.dtype != object:
        raise TypeError("timestamps_us must be a list of B int64 arrays, one per ROI")
    window_us = int(window_us)
    if window_us <= 0:
        raise ValueError(f"window_us={window_us} must be > 0")
    return window_us


def bin_events(
    timestamps_us: Sequence[np.ndarray],
    t0_us: int | np.ndarray,
    window_us: int,
    n_bins: int,
) -> np.ndarray:
    """Count each ROI's events in N equal bins of ``[t0, t0 + window)``.

    Args:
        timestamps_us: B int64 arrays [us], each non-decreasing (events of one ROI).
        t0_us: window start [us], an int or a (B,) integer array.
        window_us: window length [us], > 0.
        n_bins: N.

    Returns:
        counts: (B, N) float32. Events outside the window are ignored.

    Raises:
        ValueError: window_us <= 0, a non-integer or non-monotonic timestamp array,
            or a t0_us of the wrong shape.
    """
    window_us = _checked_window(timestamps_us, window_us)
    n_rois = len(timestamps_us)
    t0 = _as_t0_array(t0_us, n_rois)
    arrays = _distinct_integer_arrays(timestamps_us)
    if arrays is not None:
        return _bin_distinct(arrays, t0, window_us, n_bins)
    slices, checked = [], set()
    for b, t in enumerate(timestamps_us):
        t = np.asarray(t)
        if t.ndim != 1:
            raise ValueError(f"timestamps_us[{b}] must be 1-D, got shape {t.shape}")
        if t.size == 0:
            slices.append(t.astype(np.int64))
            continue
        if not np.issubdtype(t.dtype, np.integer):
            raise ValueError(f"timestamps_us[{b}] must hold integers [us], got dtype {t.dtype}")
        if id(t) not in checked:  # one recording shared by many windows is checked once
            bad = np.flatnonzero(t[1:] < t[:-1])
            if bad.size:
                i = int(bad[0]) + 1
                raise ValueError(
                    f"timestamps_us[{b}] is not monotonic: t[{i}]={int(t[i])} < "
                    f"t[{i - 1}]={int(t[i - 1])}"
                )
            checked.add(id(t))
        lo, hi = np.searchsorted(t, [t0[b], t0[b] + window_us])
        slices.append(t[lo:hi].astype(np.int64, copy=False))
    counts = np.zeros(n_rois * n_bins, dtype=np.float32)
    sizes = np.array([t.size for t in slices], dtype=np.int64)
    if sizes.sum() == 0:
        return counts.reshape(n_rois, n_bins)
    # one vectorised binning pass over all ROIs
    roi = np.repeat(np.arange(n_rois), sizes)
    rel = np.concatenate(slices) - t0[roi]
    # integer arithmetic: bin = floor(rel * N / window) exactly, no float rounding
    idx = roi * n_bins + (rel * n_bins) // window_us
    counts += np.bincount(idx, minlength=n_rois * n_bins).astype(np.float32)
    return counts.reshape(n_rois, n_bins)


def poly_basis(n_bins: int, degree: int) -> np.ndarray:
    """Orthonormal basis of polynomials of degree <= q on N samples, (N, q+1) float64."""
    t = np.linspace(-1.0, 1.0, n_bins)
    vander = np.vander(t, degree + 1, increasing=True)
    q, _ = np.linalg.qr(vander)
    return q


def lower_median(x: np.ndarray) -> np.ndarray:
    """Row-wise lower median, the ((N-1)//2)-th order statistic (torch.median's rule).

    Args:
        x: (B, N).

    Returns:
        (B,) median.
    """
    k = (x.shape[1] - 1) // 2
    return np.partition(x, k, axis=1)[:, k]


def robust_normalize(
    resid: np.ndarray, counts: np.ndarray, eps: float
) -> tuple[np.ndarray, np.ndarray]:
    """Median/MAD normalisation with a Poisson floor (numpy reference).

    Args:
        resid: (B, N) detrended residual.
        counts: (B, N) raw counts (for the shot-noise floor).
        eps: added to the scale.

    Returns:
        z: (B, N) signed residual in noise units; scale: (B,) the divisor used.
    """
    med = lower_median(resid)[:, None]
    mad = lower_median(np.abs(resid - med))
    floor = np.sqrt(np.maximum(counts.mean(axis=1), 0.0))
    scale = np.maximum(MAD_TO_SIGMA * mad, floor) + eps
    return (resid - med) / scale[:, None], scale


def prepare(counts: np.ndarray, basis: np.ndarray, eps: float) -> np.ndarray:
    """Project out the polynomial subspace and normalise, numpy reference.

    Args:
        counts: (B, N) count series.
        basis: (N, q+1) orthonormal nuisance basis (:func:`poly_basis`).
        eps: scale epsilon.

    Returns:
        z: (B, N) float64.
    """
    s = np.asarray(counts, dtype=np.float64)
    resid = s - (s @ basis) @ basis.T
    z, _ = robust_normalize(resid, s, eps)
    return z


def prepare_fast_np(counts: np.ndarray, basis: np.ndarray, eps: float) -> np.ndarray:
    """Float32 twin of :func:`prepare` for the inference path, (B, N) -> (B, N) float32."""
    s = np.ascontiguousarray(counts, dtype=np.float32)
    resid = s - (s @ basis) @ basis.T
    med = lower_median(resid)[:, None]
    mad = lower_median(np.abs(resid - med))
    floor = np.sqrt(np.maximum(s.mean(axis=1), 0.0))
    scale = np.maximum(np.float32(MAD_TO_SIGMA) * mad, floor) + np.float32(eps)
    return ((resid - med) / scale[:, None]).astype(np.float32)


def prepare_signed_np(
    signed: np.ndarray, counts: np.ndarray, basis: np.ndarray, eps: float
) -> np.ndarray:
    """The signed (ON - OFF) series prepared like the counts, (B, N) -> (B, N) float32.

    Its shot noise is the unsigned count's (var(ON - OFF) = var(ON + OFF)), so the Poisson
    floor of the scale is taken from ``counts``.
    """
    s = np.ascontiguousarray(signed, dtype=np.float32)
    resid = s - (s @ basis) @ basis.T
    z, _ = robust_normalize(resid, np.asarray(counts, dtype=np.float32), eps)
    return z.astype(np.float32)


def bin_signed_events(
    timestamps_us: Sequence[np.ndarray],
    polarities: Sequence[np.ndarray],
    t0_us: int | np.ndarray,
    window_us: int,
    n_bins: int,
) -> tuple[np.ndarray, np.ndarray]:
    """(counts, signed) (B, N) float32: all events and ON minus OFF events per bin.

    Args:
        polarities: B arrays (uint8 / bool / int), one per ROI, aligned with
            ``timestamps_us``; 1 (or True, or > 0) = ON.

    Raises:
        ValueError: a polarity array whose length differs from its timestamps'.
    """
    window_us = _checked_window(timestamps_us, window_us)
    if len(polarities) != len(timestamps_us):
        raise ValueError(f"{len(polarities)=} must equal {len(timestamps_us)=}")
    pols = []
    for b, (t, p) in enumerate(zip(timestamps_us, polarities, strict=True)):
        p = np.asarray(p)
        if p.shape != np.shape(t):
            raise ValueError(f"polarities[{b}] has shape {p.shape}, timestamps {np.shape(t)}")
        pols.append(p)
    arrays = _distinct_integer_arrays(timestamps_us)
    if arrays is not None:  # the detector's case: one compiled pass for both channels
        t0 = _as_t0_array(t0_us, len(arrays))
        return _bin_distinct(arrays, t0, window_us, n_bins, pols)
    on = [np.asarray(t)[p > 0] for t, p in zip(timestamps_us, pols, strict=True)]
    counts = bin_events(timestamps_us, t0_us, window_us, n_bins)
    return counts, 2.0 * bin_events(on, t0_us, window_us, n_bins) - counts


def _distinct_integer_arrays(timestamps_us: Sequence[np.ndarray]) -> list[np.ndarray] | None:
    """The ROIs as arrays when they are B distinct 1-D integer arrays (one per candidate),
    else None (windows over one shared recording take the per-ROI path)."""
    arrays = [np.asarray(t) for t in timestamps_us]
    if len({id(t) for t in arrays}) == len(arrays) and all(
        t.ndim == 1 and np.issubdtype(t.dtype, np.integer) for t in arrays
    ):
        return arrays
    return None


def _bin_distinct(
    arrays: list[np.ndarray],
    t0: np.ndarray,
    window_us: int,
    n_bins: int,
    polarities: list[np.ndarray] | None = None,
):
    """:func:`bin_events` for B distinct 1-D integer arrays (the detector's case: one ROI
    per candidate) in one compiled pass instead of a Python loop over ROIs; with
    ``polarities`` (aligned with the arrays) also the signed series: (counts, signed)."""
    n_rois = len(arrays)
    sizes = np.array([t.size for t in arrays], dtype=np.int64)
    counts = np.zeros((n_rois, n_bins), dtype=np.float32)
    signed = np.zeros((n_rois if polarities is not None else 0, n_bins), dtype=np.float32)
    if sizes.sum() > 0:
        t = np.concatenate(arrays).astype(np.int64, copy=False)
        # 1 / True / > 0 = ON, in the arrays' own dtype (tested in the kernel)
        on = np.zeros(0, np.int64) if polarities is None else np.concatenate(polarities)
        offsets = np.zeros(n_rois + 1, np.int64)
        np.cumsum(sizes, out=offsets[1:])
        j = _bin_rois_jit(t, offsets, t0.astype(np.int64), window_us, n_bins, counts, on, signed)
        if j >= 0:
            b = int(np.searchsorted(offsets, j, side="right")) - 1
            i = j - int(offsets[b])
            raise ValueError(
                f"timestamps_us[{b}] is not monotonic: t[{i}]={int(t[j])} < "
                f"t[{i - 1}]={int(t[j - 1])}"
            )
    return counts if polarities is None else (counts, signed)


@numba.njit(cache=True, nogil=True)
def _bin_rois_jit(t, offsets, t0, window_us, n_bins, counts, on, signed):  # pragma: no cover
    """Add ROI b's events t[offsets[b]:offsets[b+1]] to counts[b] and, when ``signed`` has
    rows, +1 (ON, ``on``) or -1 (OFF) to signed[b]; returns the index of the first
    timestamp smaller than its predecessor in the same ROI, or -1."""
    scale = n_bins / window_us
    with_sign = signed.shape[0] > 0
    for b in range(offsets.shape[0] - 1):
        for i in range(offsets[b], offsets[b + 1]):
            if i > offsets[b] and t[i] < t[i - 1]:
                return i
            rel = t[i] - t0[b]
            if rel < 0 or rel >= window_us:
                continue
            # bin = floor(rel N / window) exactly: a float guess, corrected in integers
            k = np.int64(rel * scale)
            if k * window_us > rel * n_bins:
                k -= 1
            elif (k + 1) * window_us <= rel * n_bins:
                k += 1
            counts[b, k] += 1
            if with_sign:
                signed[b, k] += 1 if on[i] > 0 else -1
    return -1
