"""CHG-LISTA configuration: one frozen dataclass, loaded from the ``chg:`` YAML section.

The defaults below equal ``configs/pipeline/default.yaml`` section ``chg`` (a test checks it).
Units are in the field names; derived quantities (bin width, grid, FLOPs) are properties.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from er_core.config import from_mapping, load_section, packaged

DEFAULT_YAML = packaged("er_core", "configs", "pipeline", "default.yaml")


@dataclass(frozen=True)
class ChgTrainConfig:
    """Training hyper-parameters (synthetic + weak labels, see :mod:`er_core.chg.train`)."""

    seed: int = 0
    steps: int = 300
    batch: int = 96
    validate_every: int = 25
    lr: float = 0.01
    lr_dict: float = 0.0005
    negative_fraction: float = 0.4
    softmax_temperature: float = 0.25
    lambda_det: float = 0.3
    false_positive_rate: float = 0.01  # shipped thresholds: this FP rate on validation
    neutral_harmonics: bool = False
    lambda_data: float = 0.001
    lambda_sparse: float = 0.01
    label_tolerance_bins: int = 1

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch < 1:
            raise ValueError(f"{self.steps=} and {self.batch=} must be >= 1")
        if not 0.0 <= self.negative_fraction < 1.0:
            raise ValueError(f"{self.negative_fraction=} must be in [0, 1)")


REFERENCES = ("own", "dense")  # local-ratio references (ChgConfig.reference)


@dataclass(frozen=True)
class ChgConfig:
    """All CHG-LISTA parameters (signal, dictionary, sketch, LISTA, scoring, decision)."""

    window_us: int = 100_000  # default ROI window [us]
    n_bins: int = 640  # N samples per window (156.25 us bins at 100 ms: Nyquist 3.2 kHz)
    poly_degree: int = 1  # q: nuisance polynomial degree projected out
    mad_eps: float = 1e-6  # added to the robust scale [counts]
    min_events: int = 8  # fewer ROI events -> zero confidence
    f_min_hz: float = 40.0  # lowest searched fundamental [Hz]
    f_max_hz: float = 800.0  # highest searched fundamental [Hz]
    f_step_hz: float = 4.0  # grid spacing [Hz] (100 ms resolves ~10 Hz)
    harmonics: tuple[int, ...] = (1, 2, 3)  # H
    harmonic_weight_power: float = 1.0  # w_h = h ** -power in the group score (1/h)
    m_sketch: int = 400  # M rows of the sparse binary sketch Phi
    sketch_ones_per_column: int = 1  # non-zeros per column of Phi (balanced rows)
    sketch_seed: int = 0
    n_layers: int = 6  # K unfolded LISTA layers
    group_eps: float = 1e-6  # epsilon in the group shrinkage denominator
    guard_bins: int = 5  # guard half-width around j excluded from the reference [bins]
    reference_bins: int = 8  # reference bins on each side beyond the guard [bins]
    score_eps: float = 0.5  # local-ratio floor in units of the white-noise reference level
    # reference bins of the local ratio: "own" = the recovered group spectrum r itself,
    # "dense" = the Hann-DFT spectrum d (v1 weights; see er_core/chg/scoring.py)
    reference: str = "own"
    octave_ratio: float = 0.2  # odd-line evidence needed to report f* / 2 (scoring.py)
    third_ratio: float = 0.4  # non-multiple-line evidence needed to report f* / 3
    octave_snr: float = 2.0  # contrary lines must also exceed this x the noise level
    octave_line_ratio: float = 1.3  # and f* / m must be a dense line (its d local ratio)
    mains_hz: tuple[float, ...] = (100.0, 120.0)  # mains flicker fundamentals (non-rotor)
    mains_tol_hz: float = 2.0  # |f - mains| within this -> confidence x mains_gain [Hz]
    mains_gain: float = 0.0  # confidence factor of a mains-locked fundamental
    threshold: float = 2.0  # uncalibrated decision threshold (rotor-like if >=): ~p97 of
    # white Poisson noise windows under the own reference (shipped weights carry their own)
    train: ChgTrainConfig = field(default_factory=ChgTrainConfig)

    def __post_init__(self) -> None:
        if self.window_us <= 0:
            raise ValueError(f"{self.window_us=} must be > 0")
        if self.n_bins < 16:
            raise ValueError(f"{self.n_bins=} must be >= 16")
        if not 0.0 < self.f_min_hz < self.f_max_hz:
            raise ValueError(f"{self.f_min_hz=} and {self.f_max_hz=} must satisfy 0 < min < max")
        if self.f_step_hz <= 0:
            raise ValueError(f"{self.f_step_hz=} must be > 0")
        if not self.harmonics or min(self.harmonics) < 1:
            raise ValueError(f"{self.harmonics=} must be positive integers")
        nyquist_hz = 0.5 * self.n_bins / (self.window_us * 1e-6)
        top_hz = max(self.harmonics) * self.f_max_hz
        if top_hz >= 0.9 * nyquist_hz:
            raise ValueError(
                f"highest harmonic {top_hz:.0f} Hz must stay below 0.9 x Nyquist "
                f"({nyquist_hz:.0f} Hz at {self.n_bins=}, {self.window_us=}); raise n_bins"
            )
        if not 1 <= self.m_sketch <= self.n_bins:
            raise ValueError(f"{self.m_sketch=} must be in [1, n_bins]")
        if not 1 <= self.sketch_ones_per_column <= self.m_sketch:
            raise ValueError(f"{self.sketch_ones_per_column=} must be in [1, m_sketch]")
        if self.n_layers < 1:
            raise ValueError(f"{self.n_layers=} must be >= 1")
        if self.score_eps <= 0:
            raise ValueError(f"{self.score_eps=} must be > 0")
        if not (self.octave_ratio > 0.0 and self.third_ratio > 0.0):
            raise ValueError(f"{self.octave_ratio=} and {self.third_ratio=} must be > 0")
        if self.mains_tol_hz < 0 or not 0.0 <= self.mains_gain <= 1.0:
            raise ValueError(f"{self.mains_tol_hz=} must be >= 0, {self.mains_gain=} in [0, 1]")
        if self.reference not in REFERENCES:
            raise ValueError(f"{self.reference=} must be one of {REFERENCES}")
        if self.guard_bins < 0 or self.reference_bins < 1:
            raise ValueError(f"{self.guard_bins=} must be >= 0, {self.reference_bins=} >= 1")

    @property
    def fs_hz(self) -> float:
        """Sample rate of the count series [Hz]."""
        return self.n_bins / (self.window_us * 1e-6)

    @property
    def freqs_hz(self) -> np.ndarray:
        """Candidate fundamentals, (F,) float64 [Hz]."""
        n = int(np.floor((self.f_max_hz - self.f_min_hz) / self.f_step_hz + 1e-9)) + 1
        return self.f_min_hz + self.f_step_hz * np.arange(n)

    @property
    def n_freqs(self) -> int:
        """F, the number of candidate fundamentals."""
        return int(self.freqs_hz.shape[0])

    @property
    def n_atoms(self) -> int:
        """Atoms in the dictionary: F x |H| x 2."""
        return self.n_freqs * len(self.harmonics) * 2

    @property
    def n_lines(self) -> int:
        """L, distinct line frequencies h f_j (atoms sharing a line are one column)."""
        from er_core.chg.dictionary import distinct_lines

        return int(distinct_lines(self.freqs_hz, self.harmonics, self.f_step_hz)[0].size)

    @property
    def flops_per_window(self) -> int:
        """FLOPs (2 per multiply-add) of one window's inference.

        Sketch 2 N M (dense fused Phi P_perp), first layer 2 M (2 L), each further layer
        4 M (2 L) (residual y - A_L Lambda and correlation A_L^T r over the L distinct
        lines, see :mod:`er_core.chg.lista`), pooling/spreading and shrinkage ~6 A per
        layer, the reference rfft (~5 n_fft log2 n_fft), group scores, the 2 F^2 product.
        """
        n, m, a, f, k = self.n_bins, self.m_sketch, self.n_atoms, self.n_freqs, self.n_layers
        detrend = 4 * n * (self.poly_degree + 1)
        sketch = 2 * n * m
        cols = 2 * self.n_lines
        lista = 2 * m * cols + (k - 1) * 4 * m * cols
        shrink = k * (6 * a + 3 * f)
        n_fft = max(n, round(self.fs_hz / self.f_step_hz))
        dft = 5 * n_fft * int(np.ceil(np.log2(n_fft))) + 2 * n
        scoring = dft + 2 * (2 * a + 3 * f) + 2 * f * f + 4 * f
        return detrend + sketch + lista + shrink + scoring

    def replace(self, **changes: object) -> ChgConfig:
        """A copy with some fields changed (validated again)."""
        return dataclasses.replace(self, **changes)


def load_config(path: str | Path | None = None, section: str = "chg") -> ChgConfig:
    """Load :class:`ChgConfig` from YAML (default: the packaged pipeline defaults)."""
    return load_section(ChgConfig, DEFAULT_YAML if path is None else path, section)


def config_from_mapping(mapping: dict, path: str = "chg") -> ChgConfig:
    """Build :class:`ChgConfig` from a plain mapping (e.g. a weights sidecar). A mapping
    without ``reference`` predates it (weights v1) and gets that version's ``"dense"``."""
    return from_mapping(ChgConfig, {"reference": "dense", **mapping}, path)
