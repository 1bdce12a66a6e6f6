"""Group score, local-ratio confidence and the fundamental read-out (torch + numpy twins).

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
* frequency: the fundamental of the recovered harmonic explanation (below).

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

    *Fundamental.* With H = {1, 2, 3} a pulse train whose odd harmonics are weak (two edge
    pulses per cycle, the 120 Hz lamp) is explained in part by the group at 2 f0, whose
    harmonics 2 f0, 4 f0, 6 f0 carry more energy than f0, 2 f0, 3 f0; the strongest group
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

    *Mains.* 100 / 120 Hz lamp flicker is a periodic pulse train with harmonics, exactly
    what the recovery is built to find, and the issue labels it non-rotor; inside one
    100 ms window the only thing that tells it from a rotor is that it is locked to
    twice the grid frequency. A fundamental within ``mains_tol_hz`` of ``mains_hz`` has
    its confidence multiplied by ``mains_gain`` (0: rejected). The frequency is still
    reported (the 120 Hz lamp reads 120 Hz). Cost: a rotor whose blade-pass frequency
    sits within +-2 Hz of 100 or 120 Hz is missed (about 3.5 % of a log-uniform 90-800 Hz
    population). Set ``mains_hz: []`` to disable.
"""

from __future__ import annotations

from dataclasses import dataclass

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


def subharmonic_offsets(m: int) -> tuple[int, ...]:
    """k of the lines k f* / m that only a fundamental f* / m explains (k < 2m, m not | k)."""
    return tuple(k for k in range(1, 2 * m) if k % m)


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
    return ReadoutTables(
        freqs_hz=np.asarray(freqs_hz, dtype=np.float64),
        weights=weights,
        harmonics=h,
        ref_w=reference_matrix(freqs_hz.size, guard_bins, reference_bins),
        line_idx=line_idx,
        n_lines=int(line_idx.max()) + 2,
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


def _parabola(r_left, r_mid, r_right, at_edge):
    denom = r_left - 2.0 * r_mid + r_right
    with np.errstate(divide="ignore", invalid="ignore"):
        delta = np.where(denom < 0, 0.5 * (r_left - r_right) / denom, 0.0)
    delta = np.clip(np.nan_to_num(delta), -0.5, 0.5)
    return np.where(at_edge, 0.0, delta)


def readout_np(
    r: np.ndarray, d: np.ndarray, lines: np.ndarray, tab: ReadoutTables
) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Numpy read-out: (ratio (B, F), freq_hz (B,), confidence (B,)).

    ``lines``: pooled line energies (B, n_lines + 2) from :func:`line_energies_np`.

    A row without evidence (all-zero score) gets freq NaN and confidence 0.
    """
    ratio = local_ratio_np(r, r if tab.own_reference else d, tab.ref_w, tab.floor)
    d_ratio = local_ratio_np(d, d, tab.ref_w, tab.floor)
    b = np.arange(r.shape[0])
    n_freqs = r.shape[1]
    j = np.argmax(ratio, axis=1)
    conf = ratio[b, j]
    left = d[b, np.maximum(j - 1, 0)]
    right = d[b, np.minimum(j + 1, n_freqs - 1)]
    delta = _parabola(left, d[b, j], right, (j == 0) | (j == n_freqs - 1))
    f_star = tab.freqs_hz[j] + delta * tab.step_hz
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
    freq = f_star / best_m
    none = ~(conf > 0)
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

    def forward(self, r: torch.Tensor, d: torch.Tensor, lines: torch.Tensor):
        """(ratio (B, F), freq_hz (B,), confidence (B,)); lines from :meth:`line_energies`."""
        tab = self.tab
        ratio = self.ratio(r, d)
        d_ratio = self.ratio(d, d)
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
        freq = f_star / best_m
        none = ~(conf > 0)
        if tab.mains_hz.size:
            d_mains = (freq[:, None] - self.mains_hz[None, :]).abs()
            locked = (d_mains <= tab.mains_tol_hz).any(dim=1)
            conf = torch.where(locked, tab.mains_gain * conf, conf)
        freq = torch.where(none, torch.full_like(freq, float("nan")), freq)
        conf = torch.where(none, torch.zeros_like(conf), conf)
        return ratio, freq, conf
