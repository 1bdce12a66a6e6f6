"""The fixed sparse binary sketch Phi (M x N): y = Phi z, A = Phi D.

Design notes:
    A random sketch folds the noise of all N samples into M measurements: with white z,
    the matched-filter SNR of an atom in y is about ``||Phi d||^2 / ||Phi Phi^T||`` and
    every binary sketch loses at least N / M of it (3 dB at M = N / 2). Random columns
    with ``s > 1`` ones lose more, about ``1 + N / M``, because overlapping rows make
    ``Phi Phi^T`` non-diagonal and its largest eigenvalue grows. The default is therefore
    a *balanced* sketch: ``s`` rounds, each a random permutation that sends exactly
    N / M samples to every row, so ``Phi Phi^T = s (N / M) I`` for ``s = 1`` (orthogonal
    rows, the N / M bound) and stays close to it for small ``s``. Pairs of samples summed
    into one row are far apart in time (random), so the sketched atoms stay incoherent
    (unlike summing neighbours, which is just coarser binning and aliases 3 f_max).
    The dense float32 product of the *fused* matrix ``(Phi P_perp)`` costs 2 N M FLOPs,
    a few percent of the LISTA layers, and is simpler than a gather. Phi is generated
    from a seed but stored with the weights (as row indices), so a shipped model never
    depends on a random stream staying identical across numpy versions.
"""

from __future__ import annotations

import numpy as np


def sparse_binary_sketch(m: int, n: int, ones_per_column: int, seed: int) -> np.ndarray:
    """Balanced Phi with ``ones_per_column`` ones per column in distinct rows, (M, N) float32.

    For ``s = 1`` every row receives N / M ones (+-1 when M does not divide N) and the
    rows are orthogonal; for ``s > 1`` rounds that would repeat a row in a column are
    redrawn (falling back to per-column draws), so rows are only roughly balanced.

    Raises:
        ValueError: ones_per_column outside [1, m].
    """
    if not 1 <= ones_per_column <= m:
        raise ValueError(f"{ones_per_column=} must be in [1, {m=}]")
    rng = np.random.default_rng(seed)
    phi = np.zeros((m, n), dtype=np.float32)
    cols = np.arange(n)
    for _ in range(ones_per_column):
        for _attempt in range(100):
            rows = rng.permutation(n) % m
            if not np.any(phi[rows, cols]):  # distinct rows within each column
                break
        else:  # pragma: no cover - only for s close to m
            free = [np.flatnonzero(phi[:, j] == 0) for j in cols]
            rows = np.array([rng.choice(f) for f in free])
        phi[rows, cols] = 1.0
    return phi
