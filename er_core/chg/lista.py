"""Unfolded group LISTA over the sketched harmonic-comb dictionary (torch + numpy reference).

Layer k (X^0 = 0):
    U = X^k + alpha_k A^T (y - A vec X^k),   X^{k+1}_j = max(1 - theta_k / (||U_j|| + eps), 0) U_j
computed in the *line domain* (see the design notes): A = A_L S with A_L the (M, 2 L)
sketched distinct lines and S the 0/1 map of atoms to lines.
with alpha_k = softplus(a_k) / L (L = ||A_0||_2^2 of the analytic comb) and
theta_k = softplus(b_k) * theta_ref (theta_ref: median first-layer group norm of white
noise, so thresholds are in noise units). The group score, the dense reference spectrum
and the read-out are in :mod:`er_core.chg.scoring`.

Design notes:
    * D is learnable as ``D = normalize(D0 + Phi^T B)`` with B (M, A) initialised at zero.
      The loss sees D only through A = Phi D, so a plain gradient step on D moves it
      inside D0 + range(Phi^T) anyway; storing B instead of D cuts the shipped weights from
      N x A to M x A floats with the same reachable set, and the normalisation keeps every
      atom at unit norm (the harmonic weights live in the score, see
      :mod:`er_core.chg.dictionary`).
    * Identical columns: when 2 f_j is on the grid, the h = 2 atom of group j equals the
      h = 1 atom of group 2 f_j (and likewise for h = 3). ISTA is fine with that (the
      iteration only needs ||A||^2 for its step), the group penalty decides who holds the
      line, and the read-out pools identical lines before it reasons about harmonics.
      The duplicates are also what makes the layers cheap: the F |H| = 459 atom pairs of
      the default grid are only L = 313 distinct lines, so each layer pools X onto the
      lines (an index_add), forms the residual y - A_L Lambda and the correlations
      A_L^T res with the thin (M, 2 L) matrix, and gathers them back to the atoms:
      4 M (2 L) FLOPs instead of 4 M A, exactly the same iteration (the numpy reference
      runs the atom form). The learnable perturbation is per line, so duplicates stay
      identical after training.
    * The binary Phi has a large common-mode gain, and the median subtraction leaves a
      constant offset in z that would leak into every atom with a DC component (low
      fundamentals over a non-integer number of cycles). The nuisance projector is
      therefore fused into the sketch: y = (Phi P_perp) z and A = (Phi P_perp) D, one dense
      (M, N) GEMM, blind to the polynomial subspace.
    * Inference never runs autograd: :meth:`ChgLista.fast_path` precomputes A and A^T as
      contiguous float32 and runs the K layers under ``torch.inference_mode``. Between the
      two products of a layer, one compiled pass (:func:`_step_shrink_pool`) gathers the
      line correlations to the atoms, takes the step, group-shrinks and pools the result
      back onto the lines: at a 32-candidate batch the five small torch ops it replaces
      cost more than the products themselves. The Gram
      form (A^T A, (A, A)) would cost 2 A^2 per layer against 4 M A for the two thin
      products (A = 6 F > 2 M here), so it is not used.
"""

from __future__ import annotations

import dataclasses
import json
from dataclasses import dataclass
from pathlib import Path

import numba
import numpy as np
import torch
import torch.nn.functional as tf

from er_core.chg.config import ChgConfig, config_from_mapping, saved_mapping
from er_core.chg.dictionary import comb_dictionary, distinct_lines
from er_core.chg.scoring import (
    DenseChannels,
    Readout,
    ReadoutTables,
    dense_channels,
    line_energies_np,
    line_group_scores_np,
    make_tables,
    readout_np,
    reference_spectrum_np,
)
from er_core.chg.signal import (
    MAD_TO_SIGMA,
    poly_basis,
    prepare,
    prepare_fast_np,
    prepare_signed_np,
)
from er_core.chg.sketch import sparse_binary_sketch

THETA_INIT = 1.5  # initial threshold in units of theta_ref (also the analytic comb's)
# initial step in units of 1 / L (also the comb's): any step < 2 / L converges; 1.9 / L
# gets the unfinished K-layer iteration nearly twice as far as 1 / L (clean-tone scores
# +30 %, the weak odd lines of octave traps recovered well enough to be resolved)
ALPHA_INIT = 1.9
NOISE_SEED = 12345  # white-noise draws that calibrate theta_ref


def _softplus_inv(x: float) -> float:
    return float(np.log(np.expm1(x)))


def prepare_torch(counts: torch.Tensor, basis: torch.Tensor, eps: float) -> torch.Tensor:
    """Torch twin of :func:`er_core.chg.signal.prepare`: (B, N) counts -> (B, N) z."""
    resid = counts - (counts @ basis) @ basis.T
    med = resid.median(dim=1, keepdim=True).values
    mad = (resid - med).abs().median(dim=1).values
    floor = counts.mean(dim=1).clamp(min=0).sqrt()
    scale = torch.maximum(MAD_TO_SIGMA * mad, floor) + eps
    return (resid - med) / scale[:, None]


def group_shrink(u: torch.Tensor, theta: torch.Tensor | float, group: int, eps: float):
    """Group soft threshold of (B, F*group) -> X (B, F*group)."""
    b = u.shape[0]
    ug = u.view(b, -1, group)
    # eps inside the root: d sqrt / dx is infinite at 0 (an all-zero group), NaN in training
    norm = (ug.square().sum(dim=2) + eps * eps).sqrt()
    gain = (1.0 - theta / (norm + eps)).clamp(min=0.0)
    return (ug * gain.unsqueeze(2)).reshape(b, -1)


@numba.njit(cache=True, nogil=True)
def _step_shrink_pool(x, g, atom_line, alpha, theta, eps, pairs, lam):  # pragma: no cover
    """One layer between the products, in place: U = X + alpha S^T g (g: line
    correlations (B, 2 L)), X = group_shrink(U) over groups of ``pairs`` atom pairs, and
    lam = S X (B, 2 L), the pooled line coefficients of the new X."""
    n_groups = x.shape[1] // (2 * pairs)
    u = np.empty(2 * pairs, np.float32)
    eps2 = eps * eps
    one = np.float32(1.0)
    zero = np.float32(0.0)
    for b in range(x.shape[0]):
        for i in range(lam.shape[1]):
            lam[b, i] = zero
        for j in range(n_groups):
            s = zero
            for q in range(pairs):
                a = j * pairs + q
                line = atom_line[a]
                u0 = x[b, 2 * a] + alpha * g[b, 2 * line]
                u1 = x[b, 2 * a + 1] + alpha * g[b, 2 * line + 1]
                u[2 * q] = u0
                u[2 * q + 1] = u1
                s += u0 * u0 + u1 * u1
            gain = max(one - theta / (np.sqrt(s + eps2) + eps), zero)
            for q in range(pairs):
                a = j * pairs + q
                line = atom_line[a]
                v0 = u[2 * q] * gain
                v1 = u[2 * q + 1] * gain
                x[b, 2 * a] = v0
                x[b, 2 * a + 1] = v1
                lam[b, 2 * line] += v0
                lam[b, 2 * line + 1] += v1


@dataclass(frozen=True)
class LayerParams:
    """Resolved numeric parameters of one model (float64 numpy), for the reference path."""

    a: np.ndarray  # (M, A) sketched dictionary
    alpha: np.ndarray  # (K,) step sizes
    theta: np.ndarray  # (K,) thresholds
    phi: np.ndarray  # (M, N) effective sketch Phi P_perp
    basis: np.ndarray  # (N, q+1)
    tables: ReadoutTables


class ChgLista(torch.nn.Module):
    """CHG-LISTA: preparation, sketch, K unfolded group-LISTA layers, local-ratio scoring."""

    def __init__(self, cfg: ChgConfig, phi: np.ndarray | None = None) -> None:
        super().__init__()
        self.cfg = cfg
        n, m, k = cfg.n_bins, cfg.m_sketch, cfg.n_layers
        if phi is None:
            phi = sparse_binary_sketch(m, n, cfg.sketch_ones_per_column, cfg.sketch_seed)
        if phi.shape != (m, n):
            raise ValueError(f"phi shape {phi.shape} != ({m}, {n})")
        self.group = 2 * len(cfg.harmonics)
        freqs = cfg.freqs_hz
        line_hz, atom_line = distinct_lines(freqs, cfg.harmonics, cfg.f_step_hz)
        d0 = comb_dictionary(line_hz, (1,), n, cfg.window_us)  # (N, 2 L) unit lines
        self.n_freqs = freqs.size
        self.n_lines = line_hz.size
        self.register_buffer("atom_line", torch.tensor(atom_line))
        basis = poly_basis(n, cfg.poly_degree)
        phi64 = phi.astype(np.float64)
        phi_eff = phi64 - (phi64 @ basis) @ basis.T
        self.register_buffer("phi", torch.tensor(phi, dtype=torch.float32))
        self.register_buffer("phi_eff", torch.tensor(phi_eff, dtype=torch.float32))
        self.register_buffer("basis", torch.tensor(basis, dtype=torch.float32))
        self.register_buffer("d0", torch.tensor(d0, dtype=torch.float32))
        self.register_buffer("freqs_hz", torch.tensor(freqs, dtype=torch.float32))
        cols = np.stack([2 * atom_line, 2 * atom_line + 1], axis=1).ravel()
        self.register_buffer("atom_cols", torch.tensor(cols))
        a0 = (phi_eff @ d0)[:, cols]  # (M, A) atom form of the analytic comb
        lipschitz = float(np.linalg.norm(a0, 2) ** 2)
        self.register_buffer("lipschitz", torch.tensor(lipschitz, dtype=torch.float32))
        theta_ref = self._noise_theta(a0, phi_eff, lipschitz)
        self.register_buffer("theta_ref", torch.tensor(theta_ref, dtype=torch.float32))
        self.tables = make_tables(
            freqs,
            cfg.harmonics,
            cfg.harmonic_weight_power,
            # the guard must cover the Hann main lobe (+-2 / T) for any window length
            max(cfg.guard_bins, int(np.ceil(2e6 / (cfg.window_us * cfg.f_step_hz) - 1e-9))),
            cfg.reference_bins,
            cfg.score_eps,
            cfg.octave_ratio,
            cfg.third_ratio,
            n,
            cfg.fs_hz,
            cfg.octave_snr,
            cfg.octave_line_ratio,
            cfg.mains_hz,
            cfg.mains_tol_hz,
            cfg.mains_gain,
            own_reference=cfg.reference == "own",
            readout=cfg.readout,
            presence=cfg.harmonic_presence,
            mains_width_hz=cfg.mains_width_hz,
            mains_prior=cfg.mains_prior,
            mains_duty_width=cfg.mains_duty_width,
        )
        self.readout = Readout(self.tables)
        self.dict_delta = torch.nn.Parameter(torch.zeros(m, 2 * self.n_lines))
        self.alpha_raw = torch.nn.Parameter(torch.full((k,), _softplus_inv(ALPHA_INIT)))
        self.theta_raw = torch.nn.Parameter(torch.full((k,), _softplus_inv(THETA_INIT)))

    def _noise_theta(self, a0, phi_eff, lipschitz) -> float:
        """theta_ref: median first-layer group norm on white unit noise (seeded)."""
        rng = np.random.default_rng(NOISE_SEED)
        y = rng.standard_normal((256, phi_eff.shape[1])) @ phi_eff.T
        norms = np.linalg.norm(((y @ a0) / lipschitz).reshape(256, -1, self.group), axis=2)
        return float(np.median(norms))

    # parameters ---------------------------------------------------------------------
    def alphas(self) -> torch.Tensor:
        """Step sizes alpha_k, (K,)."""
        # clamped below 2 / L: beyond it the iteration is no longer a contraction
        return tf.softplus(self.alpha_raw).clamp(max=1.9) / self.lipschitz

    def thetas(self) -> torch.Tensor:
        """Thresholds theta_k, (K,) [coefficient units]."""
        return tf.softplus(self.theta_raw) * self.theta_ref

    def dictionary(self) -> torch.Tensor:
        """D_L (N, 2 L): unit-norm distinct lines of D0 + Phi^T B."""
        d = self.d0 + self.phi.T @ self.dict_delta
        return d / d.norm(dim=0, keepdim=True).clamp(min=1e-12)

    def sketched_lines(self) -> torch.Tensor:
        """A_L = Phi P_perp D_L, (M, 2 L)."""
        return self.phi_eff @ self.dictionary()

    def sketched_dictionary(self) -> torch.Tensor:
        """A = A_L S, the atom form (M, A) (duplicated columns), for references."""
        return self.sketched_lines()[:, self.atom_cols]

    # forward ------------------------------------------------------------------------
    def forward(self, counts: torch.Tensor) -> dict[str, torch.Tensor]:
        """Differentiable pass for training: counts (B, N) -> y, x, a, r, d, e, ratio."""
        cfg = self.cfg
        z = prepare_torch(counts, self.basis, cfg.mad_eps)
        y = z @ self.phi_eff.T  # (B, M)
        a = self.sketched_lines()
        alphas, thetas = self.alphas(), self.thetas()
        d = self.readout.reference_spectrum(z)
        pool, spread = self.pool_lines, self._spread
        x = group_shrink(alphas[0] * spread(y @ a), thetas[0], self.group, cfg.group_eps)
        for k in range(1, cfg.n_layers):
            u = x + alphas[k] * spread((y - pool(x) @ a.T) @ a)
            x = group_shrink(u, thetas[k], self.group, cfg.group_eps)
        lines = self.readout.line_energies(x)
        r = self.readout.line_group_scores(lines)
        ratio = self.readout.ratio(r, d)
        return {"y": y, "x": x, "a": a, "r": r, "d": d, "lines": lines, "ratio": ratio}

    def pool_lines(self, x: torch.Tensor) -> torch.Tensor:
        """Atom coefficients (B, A) -> line coefficients (B, 2 L) (sum of duplicates)."""
        b = x.shape[0]
        lam = torch.zeros(b, self.n_lines, 2, dtype=x.dtype)
        return lam.index_add_(1, self.atom_line, x.view(b, -1, 2)).view(b, -1)

    def _spread(self, g: torch.Tensor) -> torch.Tensor:
        """Line correlations (B, 2 L) -> atom correlations (B, A) (copies to duplicates)."""
        b = g.shape[0]
        return g.view(b, -1, 2).index_select(1, self.atom_line).reshape(b, -1)

    def resolved(self) -> LayerParams:
        """Float64 numpy copies of the resolved parameters (for the reference path)."""
        with torch.no_grad():
            return LayerParams(
                a=self.sketched_dictionary().double().numpy(),
                alpha=self.alphas().double().numpy(),
                theta=self.thetas().double().numpy(),
                phi=self.phi_eff.double().numpy(),
                basis=self.basis.double().numpy(),
                tables=self.tables,
            )

    def fast_path(self) -> FastChg:
        """Frozen float32 inference path with A and A^T precomputed."""
        with torch.no_grad():
            return FastChg(
                cfg=self.cfg,
                basis=self.basis.clone(),
                phi_t=self.phi_eff.T.contiguous(),
                a=self.sketched_lines().contiguous(),
                atom_line=self.atom_line.clone(),
                n_lines=self.n_lines,
                alphas=[float(v) for v in self.alphas()],
                thetas=[float(v) for v in self.thetas()],
                readout=self.readout,
                group=self.group,
            )

    # persistence --------------------------------------------------------------------
    def save(self, path: str | Path, extra: dict | None = None) -> None:
        """Write the model as .npz (B in float32, Phi as row indices, config as JSON)."""
        phi = self.phi.numpy()
        rows = np.stack([np.flatnonzero(phi[:, j]) for j in range(phi.shape[1])])
        meta = {"config": saved_mapping(self.cfg), **(extra or {})}
        np.savez_compressed(
            path,
            dict_delta=self.dict_delta.detach().numpy().astype(np.float32),
            alpha_raw=self.alpha_raw.detach().numpy(),
            theta_raw=self.theta_raw.detach().numpy(),
            phi_rows=rows.astype(np.int16),
            meta=np.array(json.dumps(meta)),
        )

    @classmethod
    def load(cls, path: str | Path) -> tuple[ChgLista, dict]:
        """Read a model written by :meth:`save`; returns (model, meta)."""
        with np.load(path) as f:
            meta = json.loads(str(f["meta"]))
            cfg = config_from_mapping(meta["config"])
            rows = f["phi_rows"].astype(np.int64)
            phi = np.zeros((cfg.m_sketch, cfg.n_bins), dtype=np.float32)
            phi[rows, np.arange(cfg.n_bins)[:, None]] = 1.0
            model = cls(cfg, phi=phi)
            with torch.no_grad():
                model.dict_delta.copy_(torch.from_numpy(f["dict_delta"]))
                model.alpha_raw.copy_(torch.from_numpy(f["alpha_raw"]))
                model.theta_raw.copy_(torch.from_numpy(f["theta_raw"]))
        return model, meta

    def with_config(self, cfg: ChgConfig) -> ChgLista:
        """Same learned layer schedule (alpha_k, theta_k multipliers) on another grid/size.

        The learned dictionary perturbation B is tied to (M, F) and is dropped: the new
        model uses the analytic comb for ``cfg`` with the trained step/threshold schedule.
        """
        if cfg.n_layers != self.cfg.n_layers:
            raise ValueError(f"{cfg.n_layers=} must equal the trained {self.cfg.n_layers}")
        other = ChgLista(cfg)
        with torch.no_grad():
            other.alpha_raw.copy_(self.alpha_raw)
            other.theta_raw.copy_(self.theta_raw)
        return other


@dataclass
class FastChg:
    """Inference-only CHG-LISTA: float32, precomputed A / A^T, no autograd."""

    cfg: ChgConfig
    basis: torch.Tensor  # (N, q+1)
    phi_t: torch.Tensor  # (N, M)
    a: torch.Tensor  # (M, 2 L) sketched distinct lines
    atom_line: torch.Tensor  # (F |H|,) line of each atom pair
    n_lines: int
    alphas: list[float]
    thetas: list[float]
    readout: Readout
    group: int
    a_t: torch.Tensor = dataclasses.field(init=False)  # (2 L, M)
    basis_np: np.ndarray = dataclasses.field(init=False)  # (N, q+1) float32

    def __post_init__(self) -> None:
        self.a_t = self.a.T.contiguous()
        self.basis_np = self.basis.numpy().astype(np.float32)
        self._atom_line_np = self.atom_line.numpy().astype(np.int64)
        # lattice slot of each distinct line in the read-out's padded line energies
        slot = np.zeros(self.n_lines, np.int64)
        slot[self._atom_line_np] = self.readout.tab.line_idx + 1
        self._line_slot = torch.from_numpy(slot)

    def spectra(self, counts: torch.Tensor):
        """counts (B, N) float32 -> (score r (B, F), reference d (B, F), line energies)."""
        return self._spectra(counts)[:3]

    def _spectra(self, counts: torch.Tensor, signed: torch.Tensor | None = None):
        """(r, d, line energies, the dense channels or None (ratios read-out))."""
        cfg = self.cfg
        with torch.inference_mode():
            # numpy's partition-based median is ~7x faster than torch.median on (B, N)
            z_np = prepare_fast_np(counts.numpy(), self.basis_np, cfg.mad_eps)
            z = torch.from_numpy(z_np)
            y = z @ self.phi_t  # (B, M)
            dense = None
            if self.readout.tab.harmonic:
                tab, eps = self.readout.tab, cfg.mad_eps
                dense = harmonic_channels(z_np, counts.numpy(), signed, self.basis_np, tab, eps)
                d = torch.from_numpy(dense.d.astype(np.float32))
            else:
                d = self.readout.reference_spectrum(z)
            b = y.shape[0]
            x = torch.zeros(b, self._atom_line_np.size * 2)  # (B, A) atom coefficients
            lam = torch.empty(b, 2 * self.n_lines)  # (B, 2 L) the same, pooled on lines
            x_np, lam_np = x.numpy(), lam.numpy()
            f32 = np.float32
            pairs, eps = self.group // 2, f32(cfg.group_eps)
            g = torch.mm(y, self.a)  # A_L^T y: the first layer starts from X = 0
            for k in range(cfg.n_layers):
                if k:
                    res = torch.addmm(y, lam, self.a_t, alpha=-1.0)  # y - A x, (B, M)
                    g = torch.mm(res, self.a)
                _step_shrink_pool(x_np, g.numpy(), self._atom_line_np, f32(self.alphas[k]),
                                  f32(self.thetas[k]), eps, pairs, lam_np)  # fmt: skip
            lines = torch.zeros(b, self.readout.tab.n_lines + 2)
            lines[:, self._line_slot] = lam.view(b, -1, 2).square().sum(dim=2)
            return self.readout.line_group_scores(lines), d, lines, dense

    def spectrum(self, counts: torch.Tensor) -> torch.Tensor:
        """Group score r (B, F) of counts (B, N) float32."""
        return self.spectra(counts)[0]

    def __call__(self, counts: torch.Tensor, signed: torch.Tensor | None = None):
        """counts (B, N) [, signed (B, N): ON - OFF] -> (spectrum (B, F), freq_hz (B,),
        confidence (B,)); the signed channel informs the harmonic read-out only."""
        with torch.inference_mode():
            r, d, e, dense = self._spectra(counts, signed)
            _, freq, conf = self.readout(r, d, e, dense)
        return r, freq, conf


def harmonic_channels(z, counts, signed, basis, tab: ReadoutTables, eps: float) -> DenseChannels:
    """The harmonic read-out's spectra: of the prepared unsigned z (B, N) and, with a
    signed series (B, N), of its prepared twin (:func:`prepare_signed_np`)."""
    if signed is None:
        return dense_channels(z, None, tab)
    signed = np.asarray(signed, np.float32)
    z_s = prepare_signed_np(signed, counts, basis, eps)
    return dense_channels(z, z_s, tab, np.asarray(counts, np.float32), signed)


def lista_reference_np(counts: np.ndarray, p: LayerParams, cfg: ChgConfig):
    """Numpy float64 reference of CHG-LISTA: counts (B, N) -> (r, d, lines, freq, conf)."""
    z = prepare(counts, p.basis, cfg.mad_eps)
    y = z @ p.phi.T
    group = 2 * len(cfg.harmonics)
    d = reference_spectrum_np(z, p.tables)
    dense = dense_channels(z, None, p.tables) if p.tables.harmonic else None
    x = np.zeros((counts.shape[0], p.a.shape[1]))
    for k in range(cfg.n_layers):
        u = x + p.alpha[k] * ((y - x @ p.a.T) @ p.a)
        ug = u.reshape(u.shape[0], -1, group)
        norm = np.sqrt(np.sum(ug**2, axis=2) + cfg.group_eps**2)
        gain = np.maximum(1.0 - p.theta[k] / (norm + cfg.group_eps), 0.0)
        x = (ug * gain[:, :, None]).reshape(u.shape[0], -1)
    lines = line_energies_np(x, p.tables)
    r = line_group_scores_np(lines, p.tables)
    _, freq, conf = readout_np(r, d, lines, p.tables, dense)
    return r, d, lines, freq, conf
