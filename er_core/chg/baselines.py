"""Baseline scorers behind the verifier interface: event count, FFT peak, MMV-OMP, comb.

Every scorer maps counts (B, N) float32 to ``(spectrum (B, F), freq_hz (B,), confidence
(B,))`` on the same frequency grid as CHG-LISTA, so spectra and decisions are comparable.

Design notes:
    * ``fft``: the same preparation (polynomial projection + median/MAD), a Hann window,
      a zero-padded real FFT read at the grid frequencies (exact bins when fs / f_step is
      an integer, nearest bin otherwise), magnitude normalised so white unit noise has
      E|Z|^2 = 1. The *peak* is the largest magnitude in the band (that is what an FFT-peak
      verifier does, and why it makes octave errors); its confidence is the local ratio
      against its own (dense) neighbours with the same guard, reference bins and
      noise-relative floor as CHG, so the ablation isolates the recovery.
    * ``cs``: group (MMV) orthogonal matching pursuit over the same sketched comb
      dictionary: ``n_groups`` greedy group selections, least squares on the support;
      the spectrum is each selected group's greedy gain (residual norm it removed), scored
      against the same dense reference d as CHG (an OMP spectrum is sparse,
      so its own neighbours are 0); no octave read-out (it reports its strongest group).
    * ``comb``: classic group ISTA with the analytic dictionary, the initial step 1.9/L
      (< 2/L) and threshold, for the same K iterations: CHG-LISTA before training.
    * ``count``: confidence = number of ROI events; no frequency (NaN), zero spectrum.
    * ``hsum``: the resolved-comb reference: the same Hann periodogram as ``fft`` (white
      noise E = 1), harmonic sum ``S_j = sum_h w_h^2 P(h f_j)`` over H (w_h = 1/h, the
      harmonics h >= 2 the largest of their +-1 DFT bins), peak of S; octave check: f / 2
      is reported when its odd lines f / 2 and 3 f / 2 hold ``P >= 2 ln N`` together (the
      MDL price of two lines' four parameters). Confidence: sqrt(S)'s local ratio as for fft.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import torch

from er_core.chg.config import ChgConfig
from er_core.chg.lista import prepare_torch
from er_core.chg.scoring import Readout, reference_matrix
from er_core.chg.signal import poly_basis

FFT_NOISE_MEDIAN = float(np.sqrt(np.log(2.0)))  # median |Z| of white noise with E|Z|^2 = 1


class CountScorer:
    """Event count: the number of events in the window is the confidence."""

    def __init__(self, cfg: ChgConfig) -> None:
        self.cfg = cfg

    def __call__(self, counts: torch.Tensor, signed: torch.Tensor | None = None):
        b = counts.shape[0]
        conf = counts.sum(dim=1)
        return (
            torch.zeros(b, self.cfg.n_freqs),
            torch.full((b,), float("nan")),
            conf,
        )


class FftScorer:
    """FFT peak of the prepared residual, local-ratio confidence at the peak."""

    def __init__(self, cfg: ChgConfig) -> None:
        self.cfg = cfg
        n = cfg.n_bins
        self.basis = torch.tensor(poly_basis(n, cfg.poly_degree), dtype=torch.float32)
        hann = np.hanning(n)
        self.window = torch.tensor(hann / np.sqrt(np.sum(hann**2)), dtype=torch.float32)
        n_fft = max(n, round(cfg.fs_hz / cfg.f_step_hz))
        self.n_fft = n_fft
        idx = np.rint(cfg.freqs_hz * n_fft / cfg.fs_hz).astype(np.int64)
        self.idx = torch.tensor(idx)
        self.freqs_hz = torch.tensor(cfg.freqs_hz, dtype=torch.float32)
        ref = reference_matrix(cfg.n_freqs, cfg.guard_bins, cfg.reference_bins)
        self.ref_w = torch.tensor(ref, dtype=torch.float32)
        self.floor = cfg.score_eps * FFT_NOISE_MEDIAN
        self.step = float(cfg.f_step_hz)

    def spectrum(self, counts: torch.Tensor) -> torch.Tensor:
        with torch.inference_mode():
            z = prepare_torch(counts, self.basis, self.cfg.mad_eps)
            spec = torch.fft.rfft(z * self.window, n=self.n_fft, dim=1)
            return spec.abs()[:, self.idx]

    def __call__(self, counts: torch.Tensor, signed: torch.Tensor | None = None):
        with torch.inference_mode():
            r = self.spectrum(counts)
            ratio = r / (r @ self.ref_w + self.floor)
            mid, j = r.max(dim=1)
            n_f = r.shape[1]
            left = r.gather(1, (j - 1).clamp(min=0)[:, None]).squeeze(1)
            right = r.gather(1, (j + 1).clamp(max=n_f - 1)[:, None]).squeeze(1)
            denom = left - 2.0 * mid + right
            safe = torch.where(denom < 0, denom, torch.ones_like(denom))
            delta = torch.where(denom < 0, 0.5 * (left - right) / safe, 0.0).clamp(-0.5, 0.5)
            delta = torch.where((j == 0) | (j == n_f - 1), 0.0, delta)
            freq = self.freqs_hz[j] + delta * self.step
            conf = ratio.gather(1, j[:, None]).squeeze(1)
            freq = torch.where(mid > 0, freq, float("nan"))
        return r, freq, conf


class ResolvedCombScorer(FftScorer):
    """Harmonic sum over the dense resolved spectrum with an octave check (``hsum``)."""

    def __init__(self, cfg: ChgConfig) -> None:
        super().__init__(cfg)
        n_half = self.n_fft // 2
        h = np.asarray(cfg.harmonics, dtype=np.float64)
        lines = cfg.freqs_hz[None, :] * h[:, None]  # (H, F)
        k = np.rint(lines * self.n_fft / cfg.fs_hz).astype(np.int64)
        self.bins = torch.tensor(np.clip(k, 1, n_half - 1))  # (H, F)
        self.w_sq = torch.tensor((h**-cfg.harmonic_weight_power) ** 2, dtype=torch.float32)
        self.octave_cost = 2.0 * float(np.log(cfg.n_bins))
        self.f_min = float(cfg.freqs_hz[0])

    def _power(self, counts: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        z = prepare_torch(counts, self.basis, self.cfg.mad_eps)
        p = torch.fft.rfft(z * self.window, n=self.n_fft, dim=1).abs().square()
        # a harmonic of an off-grid f falls up to h / 2 grid steps off its bin: the larger
        # of the bin and its neighbours (the fundamental itself is read at its bin)
        return p, torch.maximum(p, torch.maximum(p.roll(1, dims=1), p.roll(-1, dims=1)))

    def __call__(self, counts: torch.Tensor, signed: torch.Tensor | None = None):
        with torch.inference_mode():
            p, p_wide = self._power(counts)
            b = p.shape[0]
            hs = p[:, self.bins[0]] * self.w_sq[0]
            hs = hs + (p_wide[:, self.bins[1:]] * self.w_sq[1:, None]).sum(dim=1)  # (B, F)
            r = hs.sqrt()
            ratio = r / (r @ self.ref_w + self.floor)
            j = hs.argmax(dim=1)
            freq = self.freqs_hz[j]
            half = freq / 2
            k = torch.round(torch.stack([half, 1.5 * freq], 1) * self.n_fft / self.cfg.fs_hz)
            odd = p.gather(1, k.long().clamp(0, p.shape[1] - 1)).sum(dim=1)
            flip = (odd >= self.octave_cost) & (half >= self.f_min - 1e-6)
            freq = torch.where(flip, half, freq)
            conf = ratio[torch.arange(b), j]
            freq = torch.where(hs.amax(dim=1) > 0, freq, float("nan"))
        return r, freq, conf


class OmpScorer:
    """Group (MMV) OMP over the sketched analytic comb dictionary."""

    def __init__(self, cfg: ChgConfig, n_groups: int = 3) -> None:
        from er_core.chg.lista import ChgLista

        self.cfg = cfg
        model = ChgLista(cfg)
        with torch.no_grad():
            self.a = model.sketched_dictionary().contiguous()  # (M, A)
        # an OMP spectrum is sparse (its own neighbours are 0): always the dense reference
        self.readout = Readout(dataclasses.replace(model.tables, own_reference=False))
        self.phi_t = model.phi_eff.T.contiguous()
        self.basis = model.basis
        self.group = model.group
        self.n_groups = n_groups
        self.a_groups = self.a.T.reshape(cfg.n_freqs, self.group, -1)  # (F, G, M)
        self.w_sq = model.readout.weights_sq.repeat_interleave(2)  # (G,)

    def spectra(self, counts: torch.Tensor, signed: torch.Tensor | None = None):
        """(greedy-gain spectrum (B, F), dense reference d (B, F), as CHG's, and the
        dense channels of the harmonic read-out, or None)."""
        from er_core.chg.lista import harmonic_channels

        cfg = self.cfg
        with torch.inference_mode():
            z = prepare_torch(counts, self.basis, cfg.mad_eps)
            y = z @ self.phi_t  # (B, M)
            dense = None
            if self.readout.tab.harmonic:
                basis = self.basis.numpy().astype(np.float32)
                dense = harmonic_channels(
                    z.numpy(), counts.numpy(), signed, basis, self.readout.tab, cfg.mad_eps
                )
            d = self.readout.reference_spectrum(z)
            b = y.shape[0]
            res = y.clone()
            chosen = torch.zeros(b, cfg.n_freqs, dtype=torch.bool)
            support: list[torch.Tensor] = []
            gains: list[torch.Tensor] = []
            energy = y.square().sum(1)
            for _ in range(self.n_groups):
                # selection weighted by w_h^2 like CHG's group score: with unit atoms a lone
                # line ties its groups f, f/2, f/3 (identical columns); w_h breaks the tie
                corr = (res @ self.a).view(b, cfg.n_freqs, self.group).square() @ self.w_sq
                corr = corr.masked_fill(chosen, -1.0)
                j = corr.argmax(dim=1)
                chosen[torch.arange(b), j] = True
                support.append(j)
                atoms = torch.cat([self.a_groups[s] for s in support], dim=1)  # (B, kG, M)
                gram = atoms @ atoms.transpose(1, 2)
                gram = gram + 1e-6 * torch.eye(gram.shape[1])
                rhs = atoms @ y.unsqueeze(2)
                coef = torch.linalg.solve(gram, rhs).squeeze(2)  # (B, kG)
                res = y - (coef.unsqueeze(1) @ atoms).squeeze(1)
                new_energy = res.square().sum(1)
                gains.append((energy - new_energy).clamp(min=0).sqrt())
                energy = new_energy
            # spectrum: the residual energy each selected group removed (its greedy gain),
            # robust to the ill-conditioned coefficients of near-collinear groups
            spec = torch.zeros(b, cfg.n_freqs)
            spec.scatter_(1, torch.stack(support, dim=1), torch.stack(gains, dim=1))
            return spec, d, dense

    def __call__(self, counts: torch.Tensor, signed: torch.Tensor | None = None):
        with torch.inference_mode():
            r, d, dense = self.spectra(counts, signed)
            # no per-harmonic energies: the read-out reports the strongest group as is
            lines = torch.zeros(r.shape[0], self.readout.tab.n_lines + 2)
            _, freq, conf = self.readout(r, d, lines, dense)
        return r, freq, conf


def comb_scorer(cfg: ChgConfig):
    """Untrained analytic comb: group ISTA, step 1.9/L, the initial threshold, K iterations."""
    from er_core.chg.lista import ChgLista

    return ChgLista(cfg).fast_path()
