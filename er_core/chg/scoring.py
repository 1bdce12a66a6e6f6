"""Group score, local-ratio confidence and the fundamental read-out (torch + numpy twins;
the harmonic read-out, a choice among a few candidates per row, is numpy only).

From the K-th layer's coefficients X (B, F, |H|, 2) and the first layer's matched-filter
estimates U (same shape):

* line spectrum: X's (cos, sin) pairs summed per line frequency h f_j of the harmonic
  lattice (identical columns: the h = 2 atom of f_j *is* the h = 1 atom of 2 f_j),
  ``Lambda_l`` (B, lines, 2), energies ``E_l = ||Lambda_l||^2``,
* group score ``r_j = sqrt(sum_h w_h^2 E_{h f_j})`` (w_h = 1/h),
* dense reference spectrum ``d_j = |Z_w(f_j)|``, the Hann-windowed DFT of the prepared
  residual z (all N samples, no sketch) at the fundamental, scaled to X's units,
* confidence ``c_j = r_j / (mean of r over j's reference bins + floor)`` (``reference:
  own``, weights v2); weights v1 used d's reference bins (``reference: dense``),
* frequency: weights v1 / v2 the fundamental of the recovered harmonic explanation by
  hand-set line ratios (``readout: ratios``, *Fundamental* below), v3 the maximum
  harmonic-group likelihood over the count and signed spectra (``readout: harmonic``);
  the weights' config selects it, so v1 / v2 read out as before.

Design notes:
    *Reference.* With a vanishing eps, a ratio of the sparse recovered spectrum to its
    own neighbours explodes for every strong input: group shrinkage sets the neighbours
    of a strong group to exactly 0 (bursts, bird beats, slow swells all scored as rotors
    in our first version). v1 therefore read the reference from a dense spectrum d. That
    fails the other way on SAGE's candidates: a sparse clutter ROI (50-300 events) keeps
    a few recovered groups far above the d level of their neighbourhood, so v1's
    confidence had a heavy clutter tail (p95 ~4 against drones' median 1.4) and ranked
    the simulated candidate pool at chance (AP 0.07 for a base rate of 0.07; FFT 0.29).
    With the floor below (a fixed fraction of the noise level, not an eps), r's own
    reference bins do neither: the floor caps a lone group on an empty neighbourhood,
    and a broadband response raises its own neighbours. Measured with v1's layers:
    simulated pool AP 0.30, and synthetic AP easy/medium/hard 0.92/0.68/0.57 against
    0.85/0.63/0.56 with the dense reference (``python -m er_core.chg.evaluate``).
    d remains the dense line check of the fundamental read-out below and the reference
    of the OMP baseline (an OMP spectrum has 3 non-zero groups).
    d is the Hann-windowed DFT of z read on the harmonic lattice (one zero-padded rfft,
    ~0.1 MFLOP): Hann sidelobes (-31 dB, fast decay) keep a line's own leakage out of
    its reference bins, and reading z directly avoids both the sketch's noise folding and
    the cross-talk of 1000+ sketched atoms in M dimensions. d is scaled so a unit
    coefficient on a unit-norm atom reads 1, the units of r. It is read at the
    fundamental only: a harmonic-pooled dense spectrum has ghost peaks at rational
    multiples f k / h (the group at 2 f / 3 holds 2 f in its h = 3 slot). The reported
    f* is refined by a parabola on d (r is sparse: its neighbours are often exactly 0).
    ``floor = score_eps x d_noise`` where d_noise is the median of d on white unit noise
    (the input is in noise units after median/MAD), so the floor is a fixed fraction of
    the noise level for every input.

    *Line pooling.* Identical columns share a line in any proportion at the same group
    penalty, and ISTA from X = 0 splits it evenly: a pure tone at f sits a third each in
    the groups f, f/2 (h = 2) and f/3 (h = 3) when they are on the grid. Scoring each
    group's own coefficients would report a third of the tone's amplitude and let the
    split (not the signal) decide; summing the coefficient *vectors* per line first
    makes r independent of the split and keeps r in the units of d (least-squares
    amplitude in noise units), so the ratio compares like with like.

    *Reference matrix.* The reference mean is one product with a fixed banded (F, F)
    matrix W whose row j averages bins j +- (g+1 .. g+R) that exist (edges use the bins
    that exist): 2 F^2 FLOPs, exact at the edges, identical in numpy and torch.

    *Fundamental (ratios, v1 / v2).* With H = {1, 2, 3} a pulse train whose odd harmonics
    are weak (two edge pulses per cycle, the 120 Hz lamp) is explained in part by the
    group at 2 f0, whose harmonics 2 f0, 4 f0, 6 f0 carry more energy than f0, 2 f0, 3 f0;
    the strongest group
    is then the octave, even at the exact group-lasso optimum (we checked this
    analytically on the test trains). The recovery still contains the answer: it holds
    energy at the odd multiples f0 and 3 f0 that no group at 2 f0 can produce. The
    reported frequency is the fundamental of the recovered explanation, i.e. the largest
    f whose multiples carry the recovered lines: with f* the strongest group, the line
    energies of X are pooled on the harmonic lattice and f* / m (m = 2, 3) is reported
    when the lines at the non-multiples k f* / m (k < 2 m, m not dividing k) hold at least
    ``octave_ratio`` (m = 2) or ``third_ratio`` (m = 3) of the amplitude of f*'s own
    lines (f*, 2 f*, 3 f*; a complete comb at f* needs more contrary evidence), counting
    only line energy *above the local background* of the recovered line spectrum (a
    data-modulated beacon recovers a broadband floor everywhere, which is not evidence
    of a sub-harmonic), and only when that excess amplitude is at least ``octave_snr``
    times the white-noise reference level (a weak noisy tone at f otherwise finds
    "evidence" for f / 2 in the few noise groups that survive the shrinkage), and only
    when f* / m is itself a line of the dense spectrum (its local ratio d / (d W + floor)
    >= ``octave_line_ratio``): missing cycles and jitter of a single-pulse train spread
    a broadband floor that the recovery partly explains at f / 2, 3 f / 2, but no line.
    m = 3 matters for narrow pulses with rich harmonics: the group at 3 f0 holds 3, 6,
    9 f0, as strong as 1, 2, 3 f0, and wins when f0 is off the grid (its 3rd harmonic
    misses the lattice by up to 1.5 grid steps); its bar is higher because the bit
    patterns of a data-modulated light put real, weaker lines at f / 3 multiples. A pure
    tone or a clean single-pulse train has no recovered energy there, so it stays at f*.
    This is a trade-off, measured and not tuned away: the 504 Hz beacon's bit patterns
    put real lines at 252 / 756 Hz as strong, relative to its comb, as the odd lines of
    an octave trap (ON / OFF pulses 0.45 period apart), so the ``octave_ratio`` that
    keeps those trains at f0 flips 20-40 % of beacon windows to 252 Hz (tests/chg).
    The confidence is c at f* (the detection evidence).

    *Harmonic read-out (v3).* The fundamental is the maximum-likelihood harmonic comb of
    the window's resolved spectra; the recovery proposes, the periodogram decides. Lines
    are read from the whitened Hann periodogram p (Exp(1) on noise: each lattice line
    over its NOISE_BLOCK_HZ block's median) of the count series and, when the ROI's
    polarities are given, of the signed ON - OFF series. A candidate fundamental f
    predicts lines at h f (h = 1 .. len(``harmonic_presence``)); harmonic h of a blade-pass
    train is present with prior pi_h (decaying in h), and a present line has Bayes factor
    exp(p - kappa), kappa = ln N the MDL price of its amplitude and phase. An ON / OFF
    edge train puts harmonic h into the counts, the signed series or both (ON and OFF
    edges half a period apart cancel the odd harmonics of the counts and the even ones of
    the signed series: the octave trap, a lamp), so a line's factor averages the three.
    Candidates are the refined recovered comb f* x {1, 1/2, 1/3, 2, 3} and every grid
    fundamental, equally likely a priori; ties go to f*. A lower candidate pays
    log(1 - pi_h) for each predicted line that is absent; a higher one forgoes the
    lines between its multiples. Nothing is thresholded. The confidence is c at f*.

    *Mains.* 100 / 120 Hz lamp flicker is a periodic pulse train with harmonics, exactly
    what the recovery is built to find, and is non-rotor. ``readout: ratios`` (v1, v2)
    rejects every fundamental within ``mains_tol_hz`` of ``mains_hz``. ``readout:
    harmonic`` weighs evidence instead: two hypotheses, "a site mains line k f_m" (prior
    ``mains_prior``; k = 1, and k = 2 for a counts-only read of a symmetric flicker) and
    "a rotor" (frequency uniform over the band). The line is located by a fine search of
    the whitened harmonic power (3 harmonics, both channels); under mains its offset from
    k f_m is normal with variance sigma_CRB^2 + (k ``mains_width_hz``)^2 (sigma_CRB the
    Cramer-Rao bound of the line's powers; the width: the site line's per-window scatter).
    With polarities, the ON -> OFF delay at the fundamental adds a factor: a lamp's
    brightness rises and falls symmetrically (delay half a period, std
    ``mains_duty_width`` plus phase noise), a rotor's delay is a blade's width (uniform).
    The confidence is multiplied by P(rotor | evidence). A rotor off the line by a few
    sigma keeps its confidence; one on it needs an ON / OFF delay away from half a period.
"""

from __future__ import annotations

import functools
from dataclasses import dataclass, field

import numba
import numpy as np
import torch


def reference_matrix(n_freqs: int, guard_bins: int, reference_bins: int) -> np.ndarray:
    """W (F, F) float64 with ``(r @ W)[j]`` = mean of r over j's reference bins."""
    w = np.zeros((n_freqs, n_freqs))
    for j in range(n_freqs):
        lo = np.arange(j - guard_bins - reference_bins, j - guard_bins)
        hi = np.arange(j + guard_bins + 1, j + guard_bins + reference_bins + 1)
        idx = np.concatenate([lo, hi])
        idx = idx[(idx >= 0) & (idx < n_freqs)]
        w[idx, j] = 1.0 / idx.size
    return w


LINE_BG = 4  # lattice lines per side in the background of a sub-harmonic line
COMB_MEMBERS = (1.0, 1 / 2, 1 / 3, 2.0, 3.0)  # harmonic read-out: the recovered comb's m f*


def subharmonic_offsets(m: int) -> tuple[int, ...]:
    """k of the lines k f* / m that only a fundamental f* / m explains (k < 2m, m not | k)."""
    return tuple(k for k in range(1, 2 * m) if k % m)


def _empty() -> np.ndarray:
    return np.zeros(0)


NOISE_BLOCK_HZ = 164.0  # band of one noise-level median of the periodogram (41 lines) [Hz]


@dataclass(frozen=True)
class ReadoutTables:
    """Fixed tables of the read-out, built once from the grid (float64 / int64 numpy)."""

    freqs_hz: np.ndarray  # (F,) candidate fundamentals [Hz]
    weights: np.ndarray  # (|H|,) w_h of the group score
    harmonics: np.ndarray  # (|H|,) h as float
    ref_w: np.ndarray  # (F, F) reference-mean matrix
    line_idx: np.ndarray  # (F * |H|,) lattice line of atom pair (j, h)
    n_lines: int  # lattice size (lines 0 .. n_lines - 1, spacing = grid step)
    step_hz: float  # grid and lattice spacing [Hz]
    floor: float  # score_eps x d_noise [spectrum units]
    octave_ratio: float  # evidence needed to report f* / 2
    window: np.ndarray  # (N,) Hann taper of the reference DFT
    n_fft: int  # zero-padded DFT length (fs / step when integral)
    dft_idx: np.ndarray  # (F,) rfft bin of f_j
    dft_gain: float  # sqrt(2 N) / sum(window): a unit-norm atom's coefficient reads 1
    third_ratio: float  # evidence needed to report f* / 3
    octave_snr: float  # ... and the contrary lines must exceed this x the noise level
    octave_line_ratio: float  # ... and f* / m must be a dense-spectrum line (local ratio)
    mains_hz: np.ndarray  # (n_mains,) mains flicker fundamentals [Hz]
    mains_tol_hz: float
    mains_gain: float
    own_reference: bool = False  # local ratio against r's own bins (True) or d's (False)
    harmonic: bool = False  # v3's harmonic-group likelihood read-out (False: the ratios)
    log_presence: np.ndarray = field(
        default_factory=_empty
    )  # (H,) log pi_h of the likelihood's harmonics
    log_absence: np.ndarray = field(default_factory=_empty)  # (H,) log (1 - pi_h)
    line_cost: float = 0.0  # kappa = ln N, the MDL price of one line's two parameters
    lattice_bin: np.ndarray = field(default_factory=_empty)  # (P,) rfft bin of likelihood line l
    noise_block: int = 1  # lattice lines per block of the periodogram's noise level
    white_power: float = 1.0  # E|Z|^2 of white unit noise: sum(window^2)
    window_s: float = 0.1  # T, the window the N bins span [s]
    mains_width_hz: float = 1.0  # std of a site mains line [Hz]
    mains_prior: float = 0.0  # prior of the mains hypothesis among periodic windows
    mains_duty_width: float = 1.0  # std of a lamp's ON -> OFF delay around half a period
    grid_lines: np.ndarray = field(default_factory=_empty)  # (F, H') lattice line of h f_j
    grid_inside: np.ndarray = field(default_factory=_empty)  # (F, H') inside the lattice


def make_tables(
    freqs_hz: np.ndarray,
    harmonics: tuple[int, ...],
    weight_power: float,
    guard_bins: int,
    reference_bins: int,
    floor_eps: float,
    octave_ratio: float,
    third_ratio: float,
    n_bins: int,
    fs_hz: float,
    octave_snr: float = 0.0,
    octave_line_ratio: float = 0.0,
    mains_hz: tuple[float, ...] = (),
    mains_tol_hz: float = 0.0,
    mains_gain: float = 1.0,
    own_reference: bool = False,
    readout: str = "ratios",
    presence: tuple[float, ...] = (),
    mains_width_hz: float = 1.0,
    mains_prior: float = 0.0,
    mains_duty_width: float = 1.0,
) -> ReadoutTables:
    """Build the read-out tables of a grid; the floor is ``floor_eps`` x d_noise."""
    step = float(freqs_hz[1] - freqs_hz[0]) if freqs_hz.size > 1 else 1.0
    h = np.asarray(harmonics, dtype=np.float64)
    lines_hz = (freqs_hz[:, None] * h[None, :]).ravel()
    line_idx = np.rint(lines_hz / step).astype(np.int64)
    window = 0.5 - 0.5 * np.cos(2.0 * np.pi * (np.arange(n_bins) + 0.5) / n_bins)
    n_fft = max(n_bins, round(fs_hz / step))
    dft_idx = np.rint(freqs_hz * n_fft / fs_hz).astype(np.int64)
    gain = float(np.sqrt(2.0 * n_bins) / window.sum())
    weights = h ** (-weight_power)
    # d on white unit noise: |Z| is Rayleigh, median sqrt(ln 2 sum(w^2)) x gain
    d_noise = float(np.sqrt(np.log(2.0) * np.sum(window**2))) * gain
    n_lines = int(line_idx.max()) + 2
    pi = np.asarray(presence, dtype=np.float64)
    # the likelihood reads lines up to 0.9 x Nyquist (harmonics beyond the recovery's H)
    n_power = int(np.floor(0.45 * fs_hz / step))
    lattice_bin = np.rint(np.arange(n_power) * step * n_fft / fs_hz).astype(np.int64)
    grid_lines = np.rint(freqs_hz[:, None] * np.arange(1, pi.size + 1) / step).astype(np.int64)
    grid_inside = (grid_lines >= 1) & (grid_lines < n_power - 1)
    return ReadoutTables(
        freqs_hz=np.asarray(freqs_hz, dtype=np.float64),
        weights=weights,
        harmonics=h,
        ref_w=reference_matrix(freqs_hz.size, guard_bins, reference_bins),
        line_idx=line_idx,
        n_lines=n_lines,
        step_hz=step,
        floor=float(floor_eps) * d_noise,
        octave_ratio=float(octave_ratio),
        third_ratio=float(third_ratio),
        octave_snr=float(octave_snr) * d_noise,
        octave_line_ratio=float(octave_line_ratio),
        mains_hz=np.asarray(mains_hz, dtype=np.float64),
        mains_tol_hz=float(mains_tol_hz),
        mains_gain=float(mains_gain),
        own_reference=bool(own_reference),
        window=window,
        n_fft=n_fft,
        dft_idx=dft_idx,
        dft_gain=gain,
        harmonic=readout == "harmonic",
        log_presence=np.log(pi),
        log_absence=np.log1p(-pi),
        line_cost=float(np.log(n_bins)),
        lattice_bin=np.minimum(lattice_bin, n_fft // 2),
        noise_block=max(1, round(NOISE_BLOCK_HZ / step)),
        white_power=float(np.sum(window**2)),
        window_s=n_bins / fs_hz,
        mains_width_hz=float(mains_width_hz),
        mains_prior=float(mains_prior),
        mains_duty_width=float(mains_duty_width),
        grid_lines=np.clip(grid_lines, 0, n_power - 1),
        grid_inside=grid_inside,
    )


# numpy reference -------------------------------------------------------------------------
def line_energies_np(x: np.ndarray, tab: ReadoutTables) -> np.ndarray:
    """(B, F*|H|*2) coefficients -> pooled line energies (B, n_lines + 2), zero-padded ends."""
    b = x.shape[0]
    lines = np.zeros((b, tab.n_lines + 2, 2))
    np.add.at(lines, (slice(None), tab.line_idx + 1), x.reshape(b, -1, 2))
    return np.square(lines).sum(axis=2)


def group_scores_np(energies: np.ndarray, weights: np.ndarray) -> np.ndarray:
    """Per-harmonic energies (B, F, |H|) -> weighted group score (B, F)."""
    return np.sqrt(energies @ weights**2)


def line_group_scores_np(lines: np.ndarray, tab: ReadoutTables) -> np.ndarray:
    """Pooled line energies (B, n_lines + 2) -> group score r (B, F)."""
    e = lines[:, tab.line_idx + 1].reshape(lines.shape[0], -1, tab.weights.size)
    return group_scores_np(e, tab.weights)


def atom_group_scores_np(u: np.ndarray, tab: ReadoutTables) -> np.ndarray:
    """(B, F*|H|*2) per-atom values -> weighted group norm (B, F) (no pooling)."""
    e = np.square(u.reshape(u.shape[0], -1, tab.weights.size, 2)).sum(axis=3)
    return group_scores_np(e, tab.weights)


def reference_spectrum_np(z: np.ndarray, tab: ReadoutTables) -> np.ndarray:
    """Dense reference d (B, F) of the prepared residual z (B, N)."""
    spec = np.abs(np.fft.rfft(z * tab.window, n=tab.n_fft, axis=1))[:, tab.dft_idx]
    return spec * tab.dft_gain


def local_ratio_np(r: np.ndarray, ref: np.ndarray, ref_w: np.ndarray, floor: float) -> np.ndarray:
    """c = r / (ref @ W + floor), (B, F): ``ref`` is r itself or the dense spectrum d."""
    return r / (ref @ ref_w + floor)


def _line_excess_np(lines: np.ndarray) -> np.ndarray:
    """Line energy over +-1 lattice line minus its local background, (B, n_lines) >= 0.

    Background: 3 x the mean single-line energy at lattice offsets 2 .. 2 + LINE_BG - 1
    on both sides, so a broadband recovered spectrum (data-modulated light, a burst)
    has ~0 excess while a line on an empty neighbourhood keeps all of its energy.
    """
    n = lines.shape[1] - 2
    pad = np.pad(lines, ((0, 0), (LINE_BG + 1, LINE_BG + 1)))
    peak = pad[:, LINE_BG : LINE_BG + n] + pad[:, LINE_BG + 1 : LINE_BG + 1 + n]
    peak = peak + pad[:, LINE_BG + 2 : LINE_BG + 2 + n]
    bg = np.zeros_like(peak)
    for o in range(2, 2 + LINE_BG):
        c = LINE_BG + 1
        bg += pad[:, c - o : c - o + n] + pad[:, c + o : c + o + n]
    return np.maximum(peak - 3.0 * bg / (2 * LINE_BG), 0.0)


def line_power_np(z: np.ndarray, tab: ReadoutTables) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(d (B, F), whitened periodogram p (B, P), noise level (B, P)) of a prepared z (B, N).

    p_l = |Z(l step)|^2 / level_l, level = the median of |Z|^2 over l's NOISE_BLOCK_HZ
    block / ln 2 (never below white unit noise): about Exp(1) on noise, also on a
    data-modulated floor that falls with frequency.
    """
    zw = torch.from_numpy(np.asarray(z, np.float32) * tab.window.astype(np.float32))
    spec = torch.fft.rfft(zw, n=tab.n_fft, dim=1)  # float32 (one fast pass)
    d = (spec.index_select(1, torch.from_numpy(tab.dft_idx)).abs() * tab.dft_gain).numpy()
    b, n = spec.shape[0], tab.lattice_bin.size
    pw = np.empty((b, n), np.float32)
    _lattice_power(spec.numpy(), tab.lattice_bin, pw)
    blk = tab.noise_block
    nb = max(n // blk, 1)
    blocks = pw[:, : nb * blk].reshape(b, nb, -1)
    med = np.partition(blocks, blocks.shape[2] // 2, axis=2)[:, :, blocks.shape[2] // 2]
    # never below white unit noise (z is in noise units): a noise-free series has no floor
    med = np.maximum(med / np.float32(np.log(2.0)), np.float32(tab.white_power))
    p = np.empty((b, n), np.float32)
    level = np.empty((b, n), np.float32)
    _whiten(pw, med, blk, p, level)
    return d, p, level


@numba.njit(cache=True, nogil=True)
def _lattice_power(spec, lattice_bin, pw):  # pragma: no cover
    """|spec|^2 at the lattice bins, per row (pw (B, P) float32)."""
    for b in range(pw.shape[0]):
        for i in range(pw.shape[1]):
            c = spec[b, lattice_bin[i]]
            pw[b, i] = c.real * c.real + c.imag * c.imag


@numba.njit(cache=True, nogil=True)
def _whiten(pw, med, blk, p, level):  # pragma: no cover
    """level = each line's block level med (B, nb) (lines past the last whole block take
    its level), p = pw / level, per row."""
    nb = med.shape[1]
    for b in range(pw.shape[0]):
        for i in range(pw.shape[1]):
            v = med[b, min(i // blk, nb - 1)]
            level[b, i] = v
            p[b, i] = pw[b, i] / v


def _widen(p: np.ndarray) -> np.ndarray:
    """max(p_{l-1}, p_l, p_{l+1}) (B, P) float32: h f of a grid or refined f misses its
    lattice line by up to h / 2 steps."""
    w = p.copy()
    np.maximum(w[:, 1:], p[:, :-1], out=w[:, 1:])
    np.maximum(w[:, :-1], p[:, 1:], out=w[:, :-1])
    return w


@dataclass(frozen=True)
class DenseChannels:
    """The resolved spectra of a window's count channels, read by the harmonic read-out."""

    z: np.ndarray  # (B, N) prepared unsigned residual
    d: np.ndarray  # (B, F) its dense spectrum at the grid (the parabola of f*)
    wide: np.ndarray  # (B, P) float32 whitened periodogram, widened (:func:`_widen`)
    level: np.ndarray  # (B, P) its noise level per lattice line
    z_s: np.ndarray | None = None  # (B, N) prepared signed (ON - OFF) residual, or None
    wide_s: np.ndarray | None = None  # (B, P)
    level_s: np.ndarray | None = None  # (B, P)
    joint: np.ndarray | None = None  # (B, P) whitened line power summed over the channels
    # the raw (B, N) count and ON - OFF series (with a signed series), for the mains
    # polarity test: :meth:`on_off` of the few rows it reads
    counts: np.ndarray | None = None
    signed: np.ndarray | None = None

    def channels(self) -> list[tuple[np.ndarray, np.ndarray]]:
        """(z, level) of each channel present."""
        out = [(self.z, self.level)]
        return out if self.z_s is None else [*out, (self.z_s, self.level_s)]

    def on_off(self, rows: np.ndarray) -> np.ndarray:
        """(2, b, N) float64 raw ON and OFF counts of ``rows`` (with a signed series)."""
        c, s = self.counts[rows], self.signed[rows]
        return 0.5 * np.stack([c + s, c - s]).astype(np.float64)


def dense_channels(
    z: np.ndarray,
    z_s: np.ndarray | None,
    tab: ReadoutTables,
    counts: np.ndarray | None = None,
    signed: np.ndarray | None = None,
) -> DenseChannels:
    """The dense spectra of the unsigned residual z (B, N) and, if given, the signed z_s
    (with the raw float32 ``counts`` and ``signed`` series (B, N), for the mains polarity
    test); both channels' spectra in one pass."""
    if z_s is None:
        d, p, level = line_power_np(z, tab)
        return DenseChannels(z, d, _widen(p), level, joint=p)
    b = z.shape[0]
    d, p2, level2 = line_power_np(np.concatenate([z, z_s]), tab)
    p, p_s, level, level_s = p2[:b], p2[b:], level2[:b], level2[b:]
    return DenseChannels(
        z, d[:b], _widen(p), level, z_s, _widen(p_s), level_s, p + p_s, counts, signed
    )


def _comb_loglik(
    wide: np.ndarray, wide_s: np.ndarray | None, in_m: np.ndarray, grid_inside: np.ndarray, tab
) -> np.ndarray:
    """sum_h log(1 - pi_h + pi_h BF_h) (B, C) over the harmonics inside the lattice, from
    the candidates' line powers (B, C, H) of the count channel (and the signed one):
    the first in_m.shape[1] candidates have their own ``in_m`` (B, Cm, H), the rest are
    the grid's (``grid_inside`` (F, H)). Computed as softplus in torch float32 (5x
    numpy's logaddexp)."""
    softplus = torch.nn.functional.softplus
    cost = float(tab.line_cost)
    lbf = torch.from_numpy(wide) - cost  # log BF of a line in the count channel
    if wide_s is not None:
        lbf_s = torch.from_numpy(wide_s) - cost
        # in the counts, in the signed series or in both, equal prior: log of
        # (e^a + e^b + e^(a+b)) / 3 = log(expm1(softplus(a) + softplus(b))) - log 3
        sp = (softplus(lbf) + softplus(lbf_s)).clamp(min=1e-30)
        lbf = sp + torch.log(-torch.expm1(-sp)) - float(np.log(3.0))
    log_abs = torch.from_numpy(tab.log_absence.astype(np.float32))
    odds = torch.from_numpy((tab.log_presence - tab.log_absence).astype(np.float32))
    g = (log_abs + softplus(odds + lbf)).numpy()  # log(1 - pi + pi e^lbf)
    out = np.empty(g.shape[:2])
    _masked_sum(g, in_m, grid_inside, out)
    return out


@numba.njit(cache=True, nogil=True)
def _masked_sum(g, in_m, grid_inside, out):  # pragma: no cover
    """out[b, c] = sum over h of g[b, c, h] where inside, as float64 of a float32 sum in
    the order torch's CPU reduction takes for H <= 5 (four lanes h mod 4, then across;
    measured, the shipped H is 5), so that the argmax over candidates is the one of the
    vectorised formulation this replaced, bit for bit."""
    n_m = in_m.shape[1]
    lanes = np.zeros(4, np.float32)
    for b in range(g.shape[0]):
        for c in range(g.shape[1]):
            lanes[:] = 0.0
            for h in range(g.shape[2]):
                inside = in_m[b, c, h] if c < n_m else grid_inside[c - n_m, h]
                lanes[h % 4] += g[b, c, h] if inside else np.float32(0.0)
            out[b, c] = ((lanes[0] + lanes[1]) + lanes[2]) + lanes[3]


@numba.njit(cache=True, nogil=True)
def _take_lines(p, k_m, grid_lines, out):  # pragma: no cover
    """out[b, c, h] = p[b, line of harmonic h of candidate c]: the members' lines k_m
    (B, Cm, H) first, then the grid's (F, H)."""
    n_m = k_m.shape[1]
    for b in range(p.shape[0]):
        for c in range(n_m):
            for h in range(k_m.shape[2]):
                out[b, c, h] = p[b, k_m[b, c, h]]
        for j in range(grid_lines.shape[0]):
            for h in range(grid_lines.shape[1]):
                out[b, n_m + j, h] = p[b, grid_lines[j, h]]


def _candidate_lines(f_hz: np.ndarray, tab: ReadoutTables) -> tuple[np.ndarray, np.ndarray]:
    """(lattice line (B, C, H) clipped, inside (B, C, H)) of the harmonics of f_hz (B, C)."""
    h = np.arange(1, tab.log_presence.size + 1)
    k = np.rint(f_hz[..., None] * h / tab.step_hz).astype(np.int64)
    n = tab.lattice_bin.size
    return np.clip(k, 0, n - 1), (k >= 1) & (k < n - 1)


def _loglik_of(k_m: np.ndarray, in_m: np.ndarray, ch: DenseChannels, tab, grid: bool) -> np.ndarray:
    """:func:`_comb_loglik` (B, C) of the candidates whose harmonics sit at lattice lines
    k_m (B, Cm, H) (inside the lattice: in_m), followed by every grid fundamental if
    ``grid``."""
    grid_lines = tab.grid_lines if grid else tab.grid_lines[:0]
    grid_inside = tab.grid_inside if grid else tab.grid_inside[:0]
    shape = (k_m.shape[0], k_m.shape[1] + grid_lines.shape[0], k_m.shape[2])
    taken = []
    for wide in (ch.wide, ch.wide_s):
        if wide is not None:
            taken.append(np.empty(shape, np.float32))
            _take_lines(wide, k_m, grid_lines, taken[-1])
    return _comb_loglik(taken[0], taken[1] if len(taken) > 1 else None, in_m, grid_inside, tab)


def harmonic_loglik_np(f_hz: np.ndarray, ch: DenseChannels, tab: ReadoutTables) -> np.ndarray:
    """Harmonic-group log-likelihood ratio of candidate fundamentals f_hz (B, C) -> (B, C).

    ``sum_h log(1 - pi_h + pi_h BF_h)`` over the harmonics h f inside the lattice: harmonic
    h is present with prior pi_h, a present line has Bayes factor BF = exp(p - kappa)
    against noise (p its whitened power, kappa = ln N the MDL price of its amplitude and
    phase); with the signed channel BF averages "in the counts / in the signed series /
    in both" (both: 4 parameters, 2 kappa).
    """
    return _loglik_of(*_candidate_lines(f_hz, tab), ch, tab, grid=False)


def harmonic_fundamental_np(
    f_star: np.ndarray, ch: DenseChannels, tab: ReadoutTables
) -> np.ndarray:
    """The fundamental (B,) of highest harmonic-group log-likelihood among the recovered
    comb's members m f* (m in COMB_MEMBERS, f* refined) and every grid fundamental (ties
    go to the earlier candidate: f* first); a grid winner is moved onto its line."""
    b = f_star.shape[0]
    members = f_star[:, None] * np.asarray(COMB_MEMBERS)[None, :]  # (B, m)
    lam = _loglik_of(*_candidate_lines(members, tab), ch, tab, grid=True)
    n_m = members.shape[1]
    ok = (members >= tab.freqs_hz[0] - 1e-9) & (members <= tab.freqs_hz[-1] + 1e-9)
    ok[:, 0] = True
    lam[:, :n_m] = np.where(ok, lam[:, :n_m], -np.inf)
    best = np.argmax(lam, axis=1)
    grid = best >= n_m
    freq = np.where(
        grid,
        tab.freqs_hz[np.maximum(best - n_m, 0)],
        members[np.arange(b), np.minimum(best, n_m - 1)],
    )
    if grid.any():
        freq[grid] = _refine_on_line(freq[grid], ch.joint[grid], tab)
    return freq


def _refine_on_line(f_hz: np.ndarray, joint: np.ndarray, tab: ReadoutTables) -> np.ndarray:
    """A grid fundamental moved to its line: the parabolic peak of the joint line power
    among lattice lines k - 1 .. k + 1 (k its own), where a line is present (p > kappa)."""
    b = np.arange(f_hz.shape[0])
    k = np.clip(np.rint(f_hz / tab.step_hz).astype(np.int64), 2, joint.shape[1] - 3)
    near = np.stack([joint[b, k - 1], joint[b, k], joint[b, k + 1]], axis=1)
    peak = k - 1 + np.argmax(near, axis=1)
    mid = joint[b, peak]
    delta = _parabola(joint[b, peak - 1], mid, joint[b, peak + 1], np.zeros(b.size, bool))
    return np.where(mid > tab.line_cost, (peak + delta) * tab.step_hz, f_hz)


MAINS_HARMONICS = (1, 2)  # a mains line k f_m read as the fundamental (k = 2: unsigned only)
MAINS_SEARCH_HZ = 2.0  # half-width of the fine search around k f_m [Hz]
MAINS_STEP_HZ = 0.25  # its step [Hz] (a parabola refines it: the main lobe is 2 / T wide)


@functools.lru_cache(maxsize=16)
def _fine_kernel(line_hz: float, n: int, window_s: float, step_hz: float, n_lattice: int):
    """(E (N, K 3) complex64: the Hann-windowed DFT rows of 3 harmonics at the K fine
    fundamentals around line_hz; lattice line (K, 3) of each), built once per line."""
    nu = line_hz + np.arange(-MAINS_SEARCH_HZ, MAINS_SEARCH_HZ + 1e-9, MAINS_STEP_HZ)
    t_s = (np.arange(n) + 0.5) * window_s / n
    hann = 0.5 - 0.5 * np.cos(2.0 * np.pi * (np.arange(n) + 0.5) / n)
    h = np.arange(1, 4)
    e = np.exp(-2j * np.pi * (nu[:, None, None] * h[None, :, None]) * t_s) * hann  # (K, 3, N)
    k_line = np.clip(np.rint(nu[:, None] * h / step_hz).astype(np.int64), 0, n_lattice - 1)
    return np.ascontiguousarray(e.reshape(-1, n).T.astype(np.complex64)), k_line


def _fine_power(ch: DenseChannels, rows: np.ndarray, line_hz: float, tab: ReadoutTables):
    """Whitened harmonic power of ``rows`` at the fine fundamentals around line_hz:
    (S (b, K), p (b, K, 3)), p summed over the channels (a direct DFT, 3 harmonics)."""
    n = ch.z.shape[1]
    e, k_line = _fine_kernel(float(line_hz), n, tab.window_s, tab.step_hz, tab.lattice_bin.size)
    p = np.zeros((rows.size, *k_line.shape))
    for z, level in ch.channels():
        x = np.asarray(z[rows], np.float32) @ e  # (b, K 3)
        p += (np.abs(x) ** 2).reshape(rows.size, *k_line.shape) / level[rows][:, k_line]
    return p.sum(axis=2), p


def mains_probability_np(freq: np.ndarray, ch: DenseChannels, tab: ReadoutTables) -> np.ndarray:
    """Posterior probability (B,) that a window's fundamental is a site mains line.

    Two hypotheses for the fundamental f: a mains line k f_m (``mains_hz``, k in
    MAINS_HARMONICS) or a rotor (uniform over the searched band). The line is located
    by a fine search of the whitened harmonic power; its offset from k f_m is Gaussian
    under mains with variance sigma_CRB^2 + (k ``mains_width_hz``)^2, sigma_CRB =
    sqrt(3 / sum_h h^2 p_h) / (2 pi T) the Cramer-Rao bound of a line of whitened powers
    p_h. Prior ``mains_prior``. A rotor off the line by a few sigma keeps its confidence.
    """
    out = np.zeros(freq.shape[0])
    if tab.mains_hz.size == 0 or tab.mains_prior <= 0.0:
        return out
    rotor_density = 1.0 / (tab.freqs_hz[-1] - tab.freqs_hz[0])
    f = np.nan_to_num(freq, nan=-1e9)
    offsets = np.arange(-MAINS_SEARCH_HZ, MAINS_SEARCH_HZ + 1e-9, MAINS_STEP_HZ)
    # with polarities a flicker reads at its fundamental: k = 2 only for counts alone
    harmonics = MAINS_HARMONICS if ch.signed is None else MAINS_HARMONICS[:1]
    for f_m in tab.mains_hz:
        for k in harmonics:
            line = k * f_m
            rows = np.flatnonzero(np.abs(f - line) <= MAINS_SEARCH_HZ + tab.step_hz / 2)
            if rows.size == 0:
                continue
            s, p = _fine_power(ch, rows, line, tab)
            i = np.clip(np.argmax(s, axis=1), 1, offsets.size - 2)
            b = np.arange(rows.size)
            delta = _parabola(s[b, i - 1], s[b, i], s[b, i + 1], np.zeros(rows.size, bool))
            nu = line + offsets[i] + delta * MAINS_STEP_HZ
            info = p[b, i] @ (np.arange(1, 4) ** 2.0)
            sigma_crb = np.sqrt(3.0 / np.maximum(info, 1e-9)) / (2 * np.pi * tab.window_s)
            var = sigma_crb**2 + (k * tab.mains_width_hz) ** 2
            lik = np.exp(-0.5 * (nu - line) ** 2 / var) / np.sqrt(2 * np.pi * var)
            if ch.signed is not None:
                lik = lik * _duty_likelihood_ratio(ch.on_off(rows), nu / k, tab)
            odds = tab.mains_prior * lik / ((1.0 - tab.mains_prior) * rotor_density)
            out[rows] = np.maximum(out[rows], odds / (1.0 + odds))
    return out


def _duty_likelihood_ratio(on_off: np.ndarray, f_hz: np.ndarray, tab: ReadoutTables):
    """(b,) p(duty | mains) / p(duty | rotor) of the ON -> OFF delay at f_hz (b,).

    A lamp's brightness rises and falls symmetrically: its OFF edges lag its ON edges by
    half a period (duty 0.5, wrapped normal, std ``mains_duty_width`` plus the phase
    noise of the two lines); a rotor's lag is a blade's width, uniform a priori (density 1).
    """
    n = on_off.shape[2]
    t_s = (np.arange(n) + 0.5) * tab.window_s / n
    e = np.exp(-2j * np.pi * f_hz[:, None] * t_s) * tab.window  # (b, N)
    x = on_off - on_off.mean(axis=2, keepdims=True)
    ph = np.einsum("cbn,bn->cb", x, e)  # (2, b) ON and OFF phasors
    noise = np.maximum(on_off.mean(axis=2), 1e-9) * np.sum(tab.window**2)  # Poisson
    snr = np.maximum(np.abs(ph) ** 2 / noise, 1e-9)
    duty = np.mod(np.angle(ph[0]) - np.angle(ph[1]), 2 * np.pi) / (2 * np.pi)
    var = tab.mains_duty_width**2 + (1.0 / (2 * np.pi)) ** 2 * (0.5 / snr[0] + 0.5 / snr[1])
    var = np.minimum(var, 1.0)  # a phase lost in noise: no evidence either way (~flat)
    return np.exp(-0.5 * (duty - 0.5) ** 2 / var) / np.sqrt(2 * np.pi * var)


def harmonic_readout_np(
    f_star: np.ndarray, conf: np.ndarray, ch: DenseChannels, tab: ReadoutTables
) -> tuple[np.ndarray, np.ndarray]:
    """(freq_hz (B,), confidence (B,)) of the harmonic read-out (see the design notes)."""
    freq = harmonic_fundamental_np(f_star, ch, tab)
    return freq, conf * (1.0 - mains_probability_np(freq, ch, tab))


def _parabola(r_left, r_mid, r_right, at_edge):
    denom = r_left - 2.0 * r_mid + r_right
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(denom < 0, 0.5 * (r_left - r_right) / denom, 0.0)
    delta = np.clip(np.nan_to_num(delta), -0.5, 0.5)
    return np.where(at_edge, 0.0, delta)


def _ratios_fundamental_np(f_star, r, d, lines, tab):
    """Weights v1 / v2's read-out of f* / m by hand-set line ratios (design notes)."""
    d_ratio = local_ratio_np(d, d, tab.ref_w, tab.floor)
    b = np.arange(r.shape[0])
    window = lines[:, :-2] + lines[:, 1:-1] + lines[:, 2:]
    k_h = np.rint(f_star[:, None] * tab.harmonics[None, :] / tab.step_hz).astype(np.int64)
    inside_h = (k_h >= 0) & (k_h < tab.n_lines)
    base = (window[b[:, None], np.clip(k_h, 0, tab.n_lines - 1)] * inside_h).sum(axis=1)
    lines = _line_excess_np(lines)
    best_m = np.ones(r.shape[0])
    best_ev = np.zeros(r.shape[0])
    for m, need in ((2, tab.octave_ratio), (3, tab.third_ratio)):
        k = np.rint(f_star[:, None] * np.array(subharmonic_offsets(m)) / (m * tab.step_hz))
        k = k.astype(np.int64)
        inside = (k >= 0) & (k < tab.n_lines)
        ev = (lines[b[:, None], np.clip(k, 0, tab.n_lines - 1)] * inside).sum(axis=1)
        strong = ev >= tab.octave_snr**2
        with np.errstate(divide="ignore", invalid="ignore"):
            ev = np.where(strong & (base > 0), np.sqrt(ev / base), 0.0)
        # the candidate fundamental must also be a line of its own in the dense spectrum
        j_m = np.clip(np.rint((f_star / m - tab.freqs_hz[0]) / tab.step_hz), 0, r.shape[1] - 1)
        dense_peak = d_ratio[b, j_m.astype(np.int64)] >= tab.octave_line_ratio
        ok = (ev >= need) & (ev > best_ev) & (f_star / m >= tab.freqs_hz[0] - 1e-9) & dense_peak
        best_m = np.where(ok, m, best_m)
        best_ev = np.where(ok, ev, best_ev)
    return f_star / best_m


def readout_np(
    r: np.ndarray,
    d: np.ndarray,
    lines: np.ndarray,
    tab: ReadoutTables,
    dense: DenseChannels | None = None,
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Numpy read-out: (ratio (B, F), freq_hz (B,), confidence (B,)).

    ``lines``: pooled line energies (B, n_lines + 2) from :func:`line_energies_np`;
    ``dense``: the channels' resolved spectra (:func:`dense_channels`; the harmonic
    read-out only).

    A row without evidence (all-zero score) gets freq NaN and confidence 0.
    """
    ratio = local_ratio_np(r, r if tab.own_reference else d, tab.ref_w, tab.floor)
    b = np.arange(r.shape[0])
    n_freqs = r.shape[1]
    j = np.argmax(ratio, axis=1)
    conf = ratio[b, j]
    left = d[b, np.maximum(j - 1, 0)]
    right = d[b, np.minimum(j + 1, n_freqs - 1)]
    delta = _parabola(left, d[b, j], right, (j == 0) | (j == n_freqs - 1))
    f_star = tab.freqs_hz[j] + delta * tab.step_hz
    none = ~(conf > 0)
    if tab.harmonic:
        if dense is None:
            raise ValueError("the harmonic read-out needs the dense spectra (dense=)")
        freq, conf = harmonic_readout_np(f_star, conf, dense, tab)
        return ratio, np.where(none, np.nan, freq), np.where(none, 0.0, conf)
    freq = _ratios_fundamental_np(f_star, r, d, lines, tab)
    if tab.mains_hz.size:
        locked = np.any(np.abs(freq[:, None] - tab.mains_hz[None, :]) <= tab.mains_tol_hz, axis=1)
        conf = np.where(locked, tab.mains_gain * conf, conf)
    return ratio, np.where(none, np.nan, freq), np.where(none, 0.0, conf)


# torch twins -----------------------------------------------------------------------------
class Readout(torch.nn.Module):
    """Torch read-out with the tables as float32 buffers (twin of :func:`readout_np`)."""

    def __init__(self, tab: ReadoutTables) -> None:
        super().__init__()
        self.tab = tab
        self.register_buffer("freqs_hz", torch.tensor(tab.freqs_hz, dtype=torch.float32))
        self.register_buffer("weights_sq", torch.tensor(tab.weights**2, dtype=torch.float32))
        self.register_buffer("ref_w", torch.tensor(tab.ref_w, dtype=torch.float32))
        self.register_buffer("line_idx", torch.tensor(tab.line_idx + 1))
        self.register_buffer("window", torch.tensor(tab.window, dtype=torch.float32))
        self.register_buffer("dft_idx", torch.tensor(tab.dft_idx))
        self.register_buffer("harmonics", torch.tensor(tab.harmonics, dtype=torch.float32))
        self.register_buffer("mains_hz", torch.tensor(tab.mains_hz, dtype=torch.float32))
        self.subs = [
            (m, need, torch.tensor(subharmonic_offsets(m), dtype=torch.float32) / m)
            for m, need in ((2, tab.octave_ratio), (3, tab.third_ratio))
        ]

    def _weighted(self, e: torch.Tensor) -> torch.Tensor:
        # eps inside the root: d sqrt / dx is infinite at 0 (an all-zero group); the
        # offset is taken off again so an all-zero group scores exactly 0
        return ((e @ self.weights_sq + 1e-12).sqrt() - 1e-6).clamp(min=0.0)

    def line_energies(self, x: torch.Tensor) -> torch.Tensor:
        """(B, F*|H|*2) coefficients -> pooled line energies (B, n_lines + 2)."""
        b = x.shape[0]
        lines = torch.zeros(b, self.tab.n_lines + 2, 2, dtype=x.dtype)
        lines.index_add_(1, self.line_idx, x.reshape(b, -1, 2))
        return lines.square().sum(dim=2)

    def line_group_scores(self, lines: torch.Tensor) -> torch.Tensor:
        """Pooled line energies (B, n_lines + 2) -> group score r (B, F)."""
        n_h = self.weights_sq.numel()
        picked = lines.index_select(1, self.line_idx)
        return self._weighted(picked.view(lines.shape[0], -1, n_h))

    def reference_spectrum(self, z: torch.Tensor) -> torch.Tensor:
        """Dense reference d (B, F) of the prepared residual z (B, N)."""
        spec = torch.fft.rfft(z * self.window, n=self.tab.n_fft, dim=1)
        return spec.index_select(1, self.dft_idx).abs() * self.tab.dft_gain

    def atom_group_scores(self, u: torch.Tensor) -> torch.Tensor:
        """(B, F*|H|*2) per-atom values -> weighted group norm (B, F) (no pooling)."""
        n_h = self.weights_sq.numel()
        return self._weighted(u.view(u.shape[0], -1, n_h, 2).square().sum(dim=3))

    @staticmethod
    def _line_excess(lines: torch.Tensor) -> torch.Tensor:
        """Torch twin of :func:`_line_excess_np`."""
        n = lines.shape[1] - 2
        c = LINE_BG + 1
        pad = torch.nn.functional.pad(lines, (LINE_BG + 1, LINE_BG + 1))
        peak = pad[:, c - 1 : c - 1 + n] + pad[:, c : c + n] + pad[:, c + 1 : c + 1 + n]
        bg = torch.zeros_like(peak)
        for o in range(2, 2 + LINE_BG):
            bg = bg + pad[:, c - o : c - o + n] + pad[:, c + o : c + o + n]
        return (peak - 3.0 * bg / (2 * LINE_BG)).clamp(min=0.0)

    def ratio(self, r: torch.Tensor, d: torch.Tensor) -> torch.Tensor:
        """c = r / (ref @ W + floor), (B, F); ref = r itself (own reference) or d."""
        ref = r if self.tab.own_reference else d
        return r / (ref @ self.ref_w + self.tab.floor)

    def forward(
        self,
        r: torch.Tensor,
        d: torch.Tensor,
        lines: torch.Tensor,
        dense: DenseChannels | None = None,
    ):
        """(ratio (B, F), freq_hz (B,), confidence (B,)); lines from :meth:`line_energies`,
        dense (the harmonic read-out's spectra) from :func:`dense_channels`."""
        tab = self.tab
        ratio = self.ratio(r, d)
        conf, j = ratio.max(dim=1)
        n_freqs = r.shape[1]
        jj = torch.stack([(j - 1).clamp(min=0), j, (j + 1).clamp(max=n_freqs - 1)], dim=1)
        left, mid, right = d.gather(1, jj).unbind(1)
        denom = left - 2.0 * mid + right
        safe = torch.where(denom < 0, denom, torch.ones_like(denom))
        delta = torch.where(denom < 0, 0.5 * (left - right) / safe, torch.zeros_like(denom))
        delta = delta.clamp(-0.5, 0.5)
        delta = torch.where((j == 0) | (j == n_freqs - 1), torch.zeros_like(delta), delta)
        f_star = self.freqs_hz[j] + delta * tab.step_hz
        none = ~(conf > 0)
        if tab.harmonic:
            if dense is None:
                raise ValueError("the harmonic read-out needs the dense spectra (dense=)")
            # a choice among a few candidates per row: one numpy implementation
            f_np, c_np = harmonic_readout_np(
                f_star.double().numpy(), conf.double().numpy(), dense, tab
            )
            freq = torch.from_numpy(f_np).to(f_star.dtype)
            conf = torch.from_numpy(c_np).to(conf.dtype)
        else:
            freq = self._ratios_fundamental(f_star, r, d, lines)
            if tab.mains_hz.size:
                d_mains = (freq[:, None] - self.mains_hz[None, :]).abs()
                locked = (d_mains <= tab.mains_tol_hz).any(dim=1)
                conf = torch.where(locked, tab.mains_gain * conf, conf)
        freq = torch.where(none, torch.full_like(freq, float("nan")), freq)
        conf = torch.where(none, torch.zeros_like(conf), conf)
        return ratio, freq, conf

    def _ratios_fundamental(self, f_star, r, d, lines):
        """Twin of :func:`_ratios_fundamental_np` (weights v1 / v2)."""
        tab = self.tab
        d_ratio = self.ratio(d, d)
        n_freqs = r.shape[1]
        window = lines[:, :-2] + lines[:, 1:-1] + lines[:, 2:]
        k_h = torch.round(f_star[:, None] * self.harmonics[None, :] / tab.step_hz).long()
        inside_h = (k_h >= 0) & (k_h < tab.n_lines)
        base = (window.gather(1, k_h.clamp(0, tab.n_lines - 1)) * inside_h).sum(dim=1)
        lines = self._line_excess(lines)
        best_m = torch.ones_like(f_star)
        best_ev = torch.zeros_like(f_star)
        for m, need, frac in self.subs:
            k = torch.round(f_star[:, None] * frac[None, :] / tab.step_hz).long()
            inside = (k >= 0) & (k < tab.n_lines)
            ev = (lines.gather(1, k.clamp(0, tab.n_lines - 1)) * inside).sum(dim=1)
            strong = ev >= tab.octave_snr**2
            ev = torch.where(base > 0, ev / torch.where(base > 0, base, 1.0), 0.0).sqrt()
            ev = torch.where(strong, ev, 0.0)
            ok = (ev >= need) & (ev > best_ev)
            ok &= f_star / m >= float(tab.freqs_hz[0]) - 1e-6
            j_m = torch.round((f_star / m - float(tab.freqs_hz[0])) / tab.step_hz)
            j_m = j_m.long().clamp(0, n_freqs - 1)
            ok &= d_ratio.gather(1, j_m[:, None]).squeeze(1) >= tab.octave_line_ratio
            best_m = torch.where(ok, float(m), best_m)
            best_ev = torch.where(ok, ev, best_ev)
        return f_star / best_m
