"""Quadrature harmonic-comb dictionary over a fundamental-frequency grid.

Atom order is ``[frequency j][harmonic h][cos, sin]`` so each group X_j is a contiguous
block of ``2 |H|`` coefficients: a (B, F * 2|H|) coefficient matrix reshapes to
(B, F, |H|, 2) for group and per-harmonic norms without copying.

Design notes:
    Every atom has unit norm over the N samples ("each atom is normalized") and the
    harmonic weights w_h = h ** -p enter the *group score*,
    ``r_j = sqrt(sum_h w_h^2 ||X_{j,h}||^2)``, not the atoms. Scaling the atoms by w_h
    instead (our first version) makes a line at 2 f0 three times dearer in the f0
    group (coefficient a / w_2) than in the 2 f0 group (a / w_1), so the recovery hands
    strong 2 f0 lines to the octave group: octave errors. With unit atoms the same line
    costs the same in both groups and group-lasso sub-additivity
    (``||(a, b)|| <= ||a|| + ||b||``) keeps it with the group whose other harmonics
    carry energy; w_h in the score then ranks a lone line at f above its
    sub-harmonic groups f / 2, f / 3, which can only hold it in a down-weighted h = 2 or
    h = 3 slot (see :mod:`er_core.chg.scoring` for how the fundamental is read out).
"""

from __future__ import annotations

import numpy as np


def harmonic_weights(harmonics: tuple[int, ...], power: float) -> np.ndarray:
    """w_h = h ** -power, (|H|,) float64."""
    return np.asarray(harmonics, dtype=np.float64) ** (-power)


def comb_dictionary(
    freqs_hz: np.ndarray, harmonics: tuple[int, ...], n_bins: int, window_us: int
) -> np.ndarray:
    """Analytic comb dictionary D with unit-norm atoms.

    Args:
        freqs_hz: (F,) candidate fundamentals [Hz].
        harmonics: H, e.g. (1, 2, 3).
        n_bins: N samples per window.
        window_us: window length [us]; sample n sits at the bin centre (n + 0.5) T / N.

    Returns:
        D: (N, F * |H| * 2) float64.
    """
    t_s = (np.arange(n_bins) + 0.5) * (window_us * 1e-6) / n_bins  # (N,)
    h = np.asarray(harmonics, dtype=np.float64)
    phase = 2.0 * np.pi * t_s[:, None, None] * freqs_hz[None, :, None] * h[None, None, :]
    atoms = np.stack([np.cos(phase), np.sin(phase)], axis=-1)  # (N, F, H, 2)
    atoms /= np.linalg.norm(atoms, axis=0, keepdims=True) + 1e-12
    return atoms.reshape(n_bins, -1)


def distinct_lines(
    freqs_hz: np.ndarray, harmonics: tuple[int, ...], step_hz: float
) -> tuple[np.ndarray, np.ndarray]:
    """Distinct line frequencies h f_j and the line of every atom pair (j, h).

    Returns:
        line_hz: (L,) float64 [Hz]; atom_line: (F |H|,) int64 in [0, L).
    """
    lines = (freqs_hz[:, None] * np.asarray(harmonics, dtype=np.float64)[None, :]).ravel()
    key = np.rint(lines / step_hz * 64.0).astype(np.int64)  # exact on the lattice
    _, first, atom_line = np.unique(key, return_index=True, return_inverse=True)
    return lines[first], atom_line.astype(np.int64)
