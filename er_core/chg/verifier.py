"""HarmonicVerifier: the public CHG-LISTA interface, with baselines selectable by name.

>>> verifier = HarmonicVerifier.pretrained()                 # shipped trained weights
>>> result = verifier.verify_events(timestamps_us, t0_us, window_us=100_000)
>>> result.freq_hz, result.confidence, result.spectrum, result.freqs_hz
>>> HarmonicVerifier.pretrained(scorer="fft")                # a baseline, same grid

``result.confidence >= verifier.threshold`` is the decision the detector uses. The
shipped thresholds (one per scorer, in the weights' meta) sit at 1 % false positives on
held-out synthetic hard negatives; ``ChgConfig.threshold`` is only the fallback of a
verifier built without weights (and the point L_det aims at in training).

Design notes:
    The trained model is tied to (N, M, F, window). A call with another ``window_us``, or
    a verifier built with a custom grid (``config=``), reuses the trained per-layer step
    and threshold schedule on the analytic comb dictionary of that geometry (the learned
    dictionary perturbation only exists for the shipped geometry); such verifiers are
    built once per window and cached.
"""

from __future__ import annotations

import hashlib
import json
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from importlib import resources
from pathlib import Path

import numpy as np
import torch

from er_core.chg.baselines import (
    CountScorer,
    FftScorer,
    OmpScorer,
    ResolvedCombScorer,
    comb_scorer,
)
from er_core.chg.config import ChgConfig
from er_core.chg.lista import ChgLista
from er_core.chg.signal import bin_events, bin_signed_events

WEIGHTS_NAME = "chg_lista_v3.npz"


def default_weights_path() -> Path:
    """Path of the shipped weights inside the package."""
    return Path(str(resources.files("er_core.chg") / "weights" / WEIGHTS_NAME))


# (counts (B, N), signed (B, N) ON - OFF or None) -> (spectrum, freq_hz, confidence); the
# baselines read the unsigned counts only
Scorer = Callable[..., tuple[torch.Tensor, torch.Tensor, torch.Tensor]]


def _chg(cfg: ChgConfig, model: ChgLista | None) -> Scorer:
    if model is None:
        raise ValueError("scorer 'chg' needs trained weights: use HarmonicVerifier.pretrained()")
    if model.cfg != cfg:
        model = model.with_config(cfg)
    return model.fast_path()


SCORERS: dict[str, Callable[[ChgConfig, ChgLista | None], Scorer]] = {
    "chg": _chg,
    "comb": lambda cfg, model: comb_scorer(cfg),
    "cs": lambda cfg, model: OmpScorer(cfg),
    "fft": lambda cfg, model: FftScorer(cfg),
    "count": lambda cfg, model: CountScorer(cfg),
    "hsum": lambda cfg, model: ResolvedCombScorer(cfg),
}


def make_scorer(name: str, cfg: ChgConfig | None = None, model: ChgLista | None = None) -> Scorer:
    """Build a scorer by name ('chg', 'comb', 'cs', 'fft', 'count', 'hsum').

    Raises:
        ValueError: unknown name (the message lists the valid names).
    """
    if name not in SCORERS:
        raise ValueError(f"unknown scorer {name!r} (valid: {', '.join(SCORERS)})")
    return SCORERS[name](cfg or ChgConfig.default(), model)


@dataclass(frozen=True)
class VerifyResult:
    """Verification of B ROI windows."""

    freq_hz: np.ndarray  # (B,) float64 fundamental [Hz]; NaN when there is no evidence
    confidence: np.ndarray  # (B,) float64 local-ratio confidence (0 = no evidence)
    spectrum: np.ndarray  # (B, F) float32 group spectrum r
    freqs_hz: np.ndarray  # (F,) float64 candidate fundamentals [Hz]
    threshold: float  # decision threshold on confidence

    @property
    def is_rotor(self) -> np.ndarray:
        """(B,) bool: confidence >= threshold."""
        return self.confidence >= self.threshold


class HarmonicVerifier:
    """Periodicity verifier for ROI event trains (CHG-LISTA or a named baseline).

    Args:
        scorer: 'chg' (trained CHG-LISTA), 'comb' (untrained group ISTA), 'cs' (MMV-OMP),
            'fft' (FFT peak), 'count' (event count) or 'hsum' (resolved-comb harmonic sum).
        config: geometry and scoring parameters (default: the model's or the defaults).
        model: trained CHG-LISTA (required for 'chg').
        threshold: decision threshold on confidence (default: the scorer's calibrated one).
    """

    def __init__(
        self,
        scorer: str = "chg",
        *,
        config: ChgConfig | None = None,
        model: ChgLista | None = None,
        threshold: float | None = None,
        thresholds: dict[str, float] | None = None,
    ) -> None:
        self.scorer_name = scorer
        self.config = config or (model.cfg if model is not None else ChgConfig.default())
        self._model = model
        self._scorers: dict[int, Scorer] = {
            self.config.window_us: make_scorer(scorer, self.config, model)
        }
        if threshold is None:
            threshold = (thresholds or {}).get(scorer, self.config.threshold)
        self.threshold = float(threshold)

    @classmethod
    def pretrained(
        cls,
        scorer: str = "chg",
        *,
        config: ChgConfig | None = None,
        threshold: float | None = None,
        weights: str | Path | None = None,
    ) -> HarmonicVerifier:
        """Verifier from the shipped weights (``er_core/chg/weights``).

        Baselines use the weights' geometry and their calibrated thresholds, so every
        scorer reports on the same grid.
        """
        path = Path(weights) if weights is not None else default_weights_path()
        if not path.exists():
            raise FileNotFoundError(f"{path}: CHG-LISTA weights not found (run er_core.chg.train)")
        model, meta = ChgLista.load(path)
        return cls(
            scorer,
            config=config or model.cfg,
            model=model,
            threshold=threshold,
            thresholds=meta.get("thresholds"),
        )

    def fingerprint(self) -> str | None:
        """sha1 of the trained model's parameters (None without a model): what, besides
        the scorer and config, this verifier's outputs depend on."""
        if self._model is None:
            return None
        h = hashlib.sha1()
        for t in self._model.state_dict().values():
            h.update(t.detach().cpu().numpy().tobytes())
        return h.hexdigest()

    @property
    def freqs_hz(self) -> np.ndarray:
        """(F,) candidate fundamentals [Hz]."""
        return self.config.freqs_hz

    def _scorer_for(self, window_us: int) -> Scorer:
        if window_us not in self._scorers:
            cfg = self.config.replace(window_us=window_us)
            self._scorers[window_us] = make_scorer(self.scorer_name, cfg, self._model)
        return self._scorers[window_us]

    @staticmethod
    def _check_window(window_us: int) -> int:
        if isinstance(window_us, bool) or not isinstance(window_us, int | np.integer):
            raise TypeError(f"window_us must be an integer [us], got {window_us!r}")
        if window_us <= 0:
            raise ValueError(f"window_us={window_us} must be > 0")
        return int(window_us)

    def verify_counts(
        self,
        counts: np.ndarray,
        window_us: int | None = None,
        *,
        n_events: np.ndarray | None = None,
        signed: np.ndarray | None = None,
    ) -> VerifyResult:
        """Verify binned count series.

        Args:
            counts: (B, N) non-negative counts per bin (N = config.n_bins).
            window_us: window length [us] the N bins span (default config.window_us).
            n_events: (B,) events per window, for the min_events rule (default: row sums).
            signed: (B, N) ON minus OFF counts per bin (optional): the harmonic read-out
                (weights v3) reads the fundamental from both channels.
        """
        window_us = self._check_window(self.config.window_us if window_us is None else window_us)
        counts = np.asarray(counts, dtype=np.float32)
        if counts.ndim != 2 or counts.shape[1] != self.config.n_bins:
            raise ValueError(f"counts must be (B, {self.config.n_bins}), got shape {counts.shape}")
        if not np.all(np.isfinite(counts)) or np.any(counts < 0):
            raise ValueError("counts must be finite and >= 0")
        scorer = self._scorer_for(window_us)
        if counts.shape[0] == 0:
            f = self.config.n_freqs
            return VerifyResult(
                np.zeros(0),
                np.zeros(0),
                np.zeros((0, f), np.float32),
                self.freqs_hz,
                self.threshold,
            )
        if signed is not None:
            signed = np.asarray(signed, dtype=np.float32)
            if signed.shape != counts.shape or np.any(np.abs(signed) > counts):
                raise ValueError(
                    f"signed must be (B, N) like counts with |signed| <= counts, got {signed.shape}"
                )
            signed = torch.from_numpy(signed)
        spec, freq, conf = scorer(torch.from_numpy(counts), signed)
        freq = freq.double().numpy().copy()
        conf = conf.double().numpy().copy()
        n_ev = counts.sum(axis=1) if n_events is None else np.asarray(n_events)
        few = n_ev < self.config.min_events
        freq[few] = np.nan
        conf[few] = 0.0
        spec = spec.float().numpy().copy()
        spec[few] = 0.0
        return VerifyResult(freq, conf, spec, self.freqs_hz, self.threshold)

    def verify_events(
        self,
        timestamps_us: Sequence[np.ndarray],
        t0_us: int | np.ndarray,
        window_us: int | None = None,
        *,
        polarities: Sequence[np.ndarray] | None = None,
    ) -> VerifyResult:
        """Verify B ROI event trains over ``[t0, t0 + window)``.

        Args:
            timestamps_us: B int64 arrays [us], each non-decreasing.
            t0_us: window start [us], an int or a (B,) integer array.
            window_us: window length [us] (default config.window_us).
            polarities: B arrays aligned with the timestamps, 1 = ON (optional): the
                signed channel of the harmonic read-out.

        Raises:
            ValueError: window_us <= 0, non-monotonic or non-integer timestamps.
        """
        window_us = self._check_window(self.config.window_us if window_us is None else window_us)
        n = self.config.n_bins
        if polarities is None:
            return self.verify_counts(bin_events(timestamps_us, t0_us, window_us, n), window_us)
        counts, signed = bin_signed_events(timestamps_us, polarities, t0_us, window_us, n)
        return self.verify_counts(counts, window_us, signed=signed)

    def __repr__(self) -> str:
        c = self.config
        return (
            f"HarmonicVerifier(scorer={self.scorer_name!r}, N={c.n_bins}, M={c.m_sketch}, "
            f"F={c.n_freqs}, K={c.n_layers}, threshold={self.threshold:g})"
        )


def read_sidecar(path: str | Path) -> dict:
    """The JSON sidecar written next to the weights (command, seeds, metrics)."""
    return json.loads(Path(path).read_text())
