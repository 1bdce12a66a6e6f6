"""CHG-LISTA configuration: one frozen dataclass, loaded from the ``chg:`` YAML section.

The defaults are section ``chg`` of ``er_core/configs/pipeline/default.yaml``
(``ChgConfig.default()``; the dataclasses carry none).
Units are in the field names; derived quantities (bin width, grid, FLOPs) are properties.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from er_core.config import Defaults, from_mapping, load_section, packaged

DEFAULT_YAML = packaged("er_core", "configs", "pipeline", "default.yaml")


@dataclass(frozen=True)
class ChgTrainConfig(Defaults):
    """Training hyper-parameters (synthetic + weak labels, see :mod:`er_core.chg.train`)."""

    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "chg.train")

    seed: int
    steps: int
    batch: int
    validate_every: int
    lr: float
    lr_dict: float
    negative_fraction: float
    softmax_temperature: float
    lambda_det: float
    false_positive_rate: float  # shipped thresholds: this FP rate on validation
    neutral_harmonics: bool
    lambda_data: float
    lambda_sparse: float
    label_tolerance_bins: int

    def __post_init__(self) -> None:
        if self.steps < 1 or self.batch < 1:
            raise ValueError(f"{self.steps=} and {self.batch=} must be >= 1")
        if not 0.0 <= self.negative_fraction < 1.0:
            raise ValueError(f"{self.negative_fraction=} must be in [0, 1)")


REFERENCES = ("own", "dense")  # local-ratio references (ChgConfig.reference)
# fundamental read-outs (ChgConfig.readout): "ratios" = weights v1 / v2's hand-set octave
# ratios, "harmonic" = v3's two-channel harmonic-group likelihood (er_core/chg/scoring.py)
READOUTS = ("ratios", "harmonic")


@dataclass(frozen=True)
class ChgConfig(Defaults):
    """All CHG-LISTA parameters (signal, dictionary, sketch, LISTA, scoring, decision)."""

    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "chg")

    window_us: int  # default ROI window [us]
    n_bins: int  # N samples per window (156.25 us bins at 100 ms: Nyquist 3.2 kHz)
    poly_degree: int  # q: nuisance polynomial degree projected out
    mad_eps: float  # added to the robust scale [counts]
    min_events: int  # fewer ROI events -> zero confidence
    f_min_hz: float  # lowest searched fundamental [Hz]
    f_max_hz: float  # highest searched fundamental [Hz]
    f_step_hz: float  # grid spacing [Hz] (100 ms resolves ~10 Hz)
    harmonics: tuple[int, ...]  # H
    harmonic_weight_power: float  # w_h = h ** -power in the group score (1/h)
    m_sketch: int  # M rows of the sparse binary sketch Phi
    sketch_ones_per_column: int  # non-zeros per column of Phi (balanced rows)
    sketch_seed: int
    n_layers: int  # K unfolded LISTA layers
    group_eps: float  # epsilon in the group shrinkage denominator
    guard_bins: int  # guard half-width around j excluded from the reference [bins]
    reference_bins: int  # reference bins on each side beyond the guard [bins]
    score_eps: float  # local-ratio floor in units of the white-noise reference level
    # reference bins of the local ratio: "own" = the recovered group spectrum r itself,
    # "dense" = the Hann-DFT spectrum d (v1 weights; see er_core/chg/scoring.py)
    reference: str
    readout: str  # fundamental read-out, one of READOUTS (v1 / v2: "ratios")
    # harmonic read-out: prior probability pi_h that harmonic h = 1, 2, .. of a blade-pass
    # train shows a line (its length is the number of harmonics the likelihood reads)
    harmonic_presence: tuple[float, ...]
    octave_ratio: float  # "ratios": odd-line evidence needed to report f* / 2 (scoring.py)
    third_ratio: float  # non-multiple-line evidence needed to report f* / 3
    octave_snr: float  # contrary lines must also exceed this x the noise level
    octave_line_ratio: float  # and f* / m must be a dense line (its d local ratio)
    mains_hz: tuple[float, ...]  # mains flicker fundamentals (non-rotor)
    mains_tol_hz: float  # |f - mains| within this -> confidence x mains_gain [Hz]
    mains_gain: float  # confidence factor of a mains-locked fundamental ("ratios")
    # "harmonic": the site's mains lines are hypotheses, not a veto band: a line's width
    # (std of the site's measured line, e.g. grid wander) and its prior among periodic ROIs
    mains_width_hz: float
    mains_prior: float
    mains_duty_width: float  # std of a lamp's ON -> OFF delay around half a period [periods]
    threshold: float  # uncalibrated decision threshold (rotor-like if >=): ~p97 of
    # white Poisson noise windows under the own reference (shipped weights carry their own)
    train: ChgTrainConfig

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
        if self.mains_duty_width <= 0:
            raise ValueError(f"{self.mains_duty_width=} must be > 0")
        if self.mains_width_hz <= 0 or not 0.0 <= self.mains_prior < 1.0:
            raise ValueError(f"{self.mains_width_hz=} must be > 0, {self.mains_prior=} in [0, 1)")
        if self.readout not in READOUTS:
            raise ValueError(f"{self.readout=} must be one of {READOUTS}")
        if not self.harmonic_presence or not all(0.0 < p < 1.0 for p in self.harmonic_presence):
            raise ValueError(f"{self.harmonic_presence=} must be non-empty, each in (0, 1)")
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
    without ``reference`` predates it (weights v1) and gets that version's ``"dense"``;
    one without ``readout`` (weights v1, v2) gets their ``"ratios"`` read-out (and an unused
    ``harmonic_presence``)."""
    return from_mapping(ChgConfig, {"reference": "dense", **RATIOS_KEYS, **mapping}, path)


# keys of the harmonic read-out, at the placeholders a "ratios" config (weights v1 / v2,
# which predate them and ignore them) is given; a "ratios" model is saved without them
RATIOS_KEYS = {
    "readout": "ratios",
    "harmonic_presence": (0.5,),
    "mains_width_hz": 1.0,
    "mains_prior": 0.0,
    "mains_duty_width": 1.0,
}


def saved_mapping(cfg: ChgConfig) -> dict:
    """The config as saved with weights: a "ratios" read-out without the harmonic keys,
    so v1 / v2 files rebuild byte for byte."""
    from er_core.config import to_mapping

    mapping = to_mapping(cfg)
    if cfg.readout == "ratios":
        for key in RATIOS_KEYS:
            mapping.pop(key)
    return mapping
