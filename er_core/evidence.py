"""Harmonic evidence pooled across windows at one bearing (non-coherent integration).

>>> cfg = IntegrationConfig.default().replace(windows=4)
>>> memory = EvidenceMemory(verifier, cfg, window_us=100_000)
>>> conf, freq = memory.update(t_us, az_rad, el_rad, spectra, window_confidence)  # a window

At 1-1.5 km one 100 ms window holds a few hundred propeller events, and the four rotors'
blade passes add with random relative phases, so the fundamental's depth fades from window
to window (``static_windows``: the ROI periodogram at the true blade-pass frequency is
0.4-160x its median, window to window, at one bearing). A hovering or slow drone stays at
one world bearing, so the detector can pool the verifier's spectra of the candidates SAGE
proposes there: the line adds up, the noise's peaks do not (radar's non-coherent
integration). Each candidate is associated with the nearest evidence *cell* (a bearing
with the spectra of its last ``windows`` candidates) within ``gate_deg``.

Statistic and calibration. For the last m spectra of a cell, the mean spectrum's local
ratio against its own reference bins (the verifier's guard / reference geometry, a floor
at ``score_eps`` x the white-noise level of the spectrum), maximised over the grid: S_m.
Its null is measured, not modelled: the verifier runs once on seeded white Poisson ROIs
(24-2,000 events), and S_m is taken over random m-groups of them. S_m is mapped to the
verifier confidence with the same white-noise survival (empirical quantiles, exponential
tails past the 99th percentile), so one threshold serves every m and AP ranks single
windows and pooled ones on one scale. The pooled confidence is the largest of the
window's own confidence and the mapped S_m of the suffixes m = 2, 4, 8, .. (< ``windows``)
and ``windows`` that the cell holds: a drone that just came into view is judged on the
windows it has, a long-lived cell on its recent ones, and few lengths are tested (each is
one more chance for noise). A pooled fundamental locked to mains (the verifier's
``mains_hz``) gets ``mains_gain``. Where the pooled evidence wins, its peak is the
reported frequency (the window's own fundamental is noise when its line has faded).

A cell also keeps its windows' polarity counts when the caller passes them (ON events,
events): ``pooled_imbalance`` after each update is sum |ON - OFF| / sum (ON + OFF) over the
cell's windows, for the detector's polarity veto, which one window's few dozen events
decide poorly. Each window's imbalance is taken before the sum: an edge swept back over a
bearing flips its polarity, and a signed sum over the turn would look balanced.

This is an addition to the paper's per-window protocol (its detector scores each window
alone): ``windows: 1`` turns it off and gives the per-window confidences unchanged.
"""

from __future__ import annotations

import math
from collections import deque
from dataclasses import dataclass, field

import numpy as np

from er_core.chg.scoring import reference_matrix
from er_core.config import Defaults
from er_core.pose import angular_distances_rad

TAIL_Q = 0.01  # survival beyond which the null's tails are exponential fits


@dataclass(frozen=True)
class IntegrationConfig(Defaults):
    DEFAULTS = ("er_core", "configs/pipeline/default.yaml", "pipeline.integration")

    windows: int  # spectra pooled per bearing cell (1: off, the paper's per-window scores)
    gate_deg: float  # candidate-to-cell association gate [deg]
    hold_us: int  # a cell not updated this long is forgotten [us]
    null_rois: int  # white Poisson ROIs of the null calibration [-]
    null_groups: int  # random m-groups per m in the null [-]
    seed: int  # seed of the null calibration [-]

    def __post_init__(self) -> None:
        if not 1 <= self.windows <= 32:
            raise ValueError(f"integration.windows={self.windows} must be in [1, 32]")
        if self.gate_deg <= 0 or self.hold_us <= 0:
            raise ValueError("integration.gate_deg and integration.hold_us must be > 0")
        if self.null_rois < 200 or self.null_groups < 1000:
            raise ValueError("integration.null_rois >= 200 and null_groups >= 1000 needed")


def suffix_lengths(windows: int) -> tuple[int, ...]:
    """The pooled lengths tested: 2, 4, 8, .. below ``windows``, and ``windows`` (>= 2)."""
    if windows < 2:
        return ()
    return (*(2**k for k in range(1, 6) if 2**k < windows), windows)


def _tail(sorted_x: np.ndarray) -> tuple[float, float]:
    """(the 1 - TAIL_Q quantile, mean excess above it) of a sorted sample."""
    k = int((1.0 - TAIL_Q) * sorted_x.size)
    q = float(sorted_x[k])
    return q, max(float(sorted_x[k:].mean()) - q, 1e-9)


class EvidenceNull:
    """White-noise null of the pooled statistic for one verifier and window length."""

    def __init__(self, verifier, window_us: int, cfg: IntegrationConfig) -> None:
        vc = verifier.config
        rng = np.random.default_rng(cfg.seed)
        sizes = np.exp(rng.uniform(math.log(24), math.log(2000), cfg.null_rois)).astype(int)
        rois = [np.sort(rng.integers(0, window_us, n)) for n in sizes]
        res = verifier.verify_events(rois, 0, window_us)
        spec = res.spectrum.astype(np.float64)
        # the white-noise level of the spectrum: its median, or its mean for a sparse one
        # (an OMP spectrum has 3 non-zero groups: median 0); the count scorer has none
        level = float(np.median(spec)) or float(spec.mean())
        if not level > 0:
            raise ValueError(
                f"scorer {getattr(verifier, 'scorer_name', '?')!r} has no spectrum to pool: "
                "use integration.windows: 1"
            )
        self.ref_w = reference_matrix(vc.n_freqs, vc.guard_bins, vc.reference_bins)
        self.floor = vc.score_eps * level
        self.freqs_hz = np.asarray(vc.freqs_hz, np.float64)
        self.mains_hz = np.asarray(vc.mains_hz, np.float64)
        self.mains_tol_hz, self.mains_gain = float(vc.mains_tol_hz), float(vc.mains_gain)
        self.conf = np.sort(res.confidence.astype(np.float64))  # single-window null
        self.conf_tail = _tail(self.conf)
        self.pooled: dict[int, np.ndarray] = {}
        self.pooled_tail: dict[int, tuple[float, float]] = {}
        total = np.zeros((cfg.null_groups, spec.shape[1]))
        for m in range(1, cfg.windows + 1):  # nested random groups, one more ROI each
            total += spec[rng.integers(0, spec.shape[0], cfg.null_groups)]
            if m in suffix_lengths(cfg.windows):
                s = np.sort(self.statistic(total / m)[0])
                self.pooled[m], self.pooled_tail[m] = s, _tail(s)

    def statistic(self, mean_spectra: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """(S, argmax bin) of mean spectra (B, F): the local ratio's maximum."""
        ratio = mean_spectra / (mean_spectra @ self.ref_w + self.floor)
        return ratio.max(axis=1), ratio.argmax(axis=1)

    def equivalent_confidence(self, s: float, m: int) -> float:
        """The single-window confidence whose white-noise survival equals S_m = s's."""
        null = self.pooled[m]
        q_m, b_m = self.pooled_tail[m]
        q_c, b_c = self.conf_tail
        if s > q_m:
            return q_c + b_c * (s - q_m) / b_m
        p = np.searchsorted(null, s, side="right") / null.size
        return float(self.conf[min(int(p * self.conf.size), self.conf.size - 1)])


_NULLS: dict[tuple, EvidenceNull] = {}


def _verifier_key(verifier) -> tuple:
    """What a verifier's outputs depend on: scorer, config and the model's parameters."""
    fingerprint = getattr(verifier, "fingerprint", None)
    digest = fingerprint() if callable(fingerprint) else None
    key = (type(verifier).__name__, getattr(verifier, "scorer_name", None), digest)
    try:
        return (*key, hash(verifier.config))
    except TypeError:  # an unhashable config: this object only
        return (*key, id(verifier))


def evidence_null(verifier, window_us: int, cfg: IntegrationConfig) -> EvidenceNull:
    """The null of ``verifier`` (built once per process for equal verifiers, window and
    calibration: ~1 s)."""
    key = (*_verifier_key(verifier), int(window_us), cfg.windows, cfg.null_rois,
           cfg.null_groups, cfg.seed)  # fmt: skip
    if key not in _NULLS:
        _NULLS[key] = EvidenceNull(verifier, window_us, cfg)
    return _NULLS[key]


def polarity_imbalance(one_sided: np.ndarray, n: np.ndarray) -> np.ndarray:
    """|ON - OFF| / (ON + OFF) from the counts |ON - OFF| and ON + OFF (0: balanced, 1: one
    polarity only, and where there are no events)."""
    a, n = np.asarray(one_sided, np.float64), np.asarray(n, np.float64)
    with np.errstate(invalid="ignore", divide="ignore"):
        return np.where(n > 0, a / n, 1.0)


@dataclass
class _Cell:
    az_rad: float
    el_rad: float
    t_us: int
    spectra: deque = field(default_factory=deque)
    polarity: deque = field(default_factory=deque)  # (|ON - OFF|, events) per window


class EvidenceMemory:
    """Bearing cells of recent verifier spectra; pooled confidences per window."""

    def __init__(self, verifier, cfg: IntegrationConfig, window_us: int) -> None:
        self.cfg = cfg
        self.null = evidence_null(verifier, window_us, cfg) if cfg.windows > 1 else None
        self.cells: list[_Cell] = []
        # (c,) after each update: each candidate's polarity imbalance over its cell's windows
        # (its own without pooling; 1 without ``polarity``)
        self.pooled_imbalance = np.ones(0)

    def reset(self) -> None:
        self.cells = []

    def update(
        self,
        t_us: int,
        az_rad: np.ndarray,
        el_rad: np.ndarray,
        spectra: np.ndarray,
        confidence: np.ndarray,
        polarity: np.ndarray | None = None,
    ) -> tuple[np.ndarray, np.ndarray]:
        """Pooled confidences (c,) of one window's candidates (bearings, spectra (c, F),
        their own confidences), and the pooled peak frequency [Hz] where the pooled
        evidence beat the window's own (NaN elsewhere); the cells take the spectra and the
        optional ``polarity`` (c, 2) counts (see ``pooled_imbalance``)."""
        out = np.asarray(confidence, np.float64).copy()
        freq = np.full(out.size, np.nan)
        if polarity is None:
            self.pooled_imbalance = np.ones(out.size)
        else:
            own = np.asarray(polarity)
            one_sided = np.stack([np.abs(2 * own[:, 0] - own[:, 1]), own[:, 1]], 1)
            self.pooled_imbalance = polarity_imbalance(*one_sided.T)
        if self.null is None or out.size == 0:
            return out, freq
        cfg = self.cfg
        self.cells = [c for c in self.cells if t_us - c.t_us <= cfg.hold_us]
        gate = math.radians(cfg.gate_deg)
        used: set[int] = set()
        for i in np.argsort(-out, kind="stable"):
            cell = None
            if self.cells:
                d = angular_distances_rad(
                    np.array([c.az_rad for c in self.cells]),
                    np.array([c.el_rad for c in self.cells]),
                    az_rad[i],
                    el_rad[i],
                )
                k = int(np.argmin(d))
                if d[k] <= gate:
                    if k in used:  # a second support of one target: no double counting
                        continue
                    cell = self.cells[k]
                    used.add(k)
            if cell is None:
                n = cfg.windows
                cell = _Cell(
                    float(az_rad[i]), float(el_rad[i]), t_us, deque(maxlen=n), deque(maxlen=n)
                )
                self.cells.append(cell)
                used.add(len(self.cells) - 1)
            cell.az_rad, cell.el_rad, cell.t_us = float(az_rad[i]), float(el_rad[i]), t_us
            cell.spectra.append(np.asarray(spectra[i], np.float64))
            if polarity is not None:
                cell.polarity.append(one_sided[i])
                self.pooled_imbalance[i] = polarity_imbalance(*np.sum(cell.polarity, axis=0))
            c, f = self._pooled(np.array(cell.spectra))
            if c > out[i]:
                out[i], freq[i] = c, f
        return out, freq

    def _pooled(self, spectra: np.ndarray) -> tuple[float, float]:
        """Largest mapped S_m over the dyadic suffixes of a cell's spectra (n, F), and the
        frequency of its peak [Hz]."""
        n = spectra.shape[0]
        lengths = [m for m in suffix_lengths(self.cfg.windows) if m <= n]
        if not lengths:
            return 0.0, float("nan")
        null = self.null
        csum = np.cumsum(spectra[::-1], axis=0)
        suffix = csum[np.array(lengths) - 1] / np.array(lengths, np.float64)[:, None]
        s, j = null.statistic(suffix)
        best, best_f = 0.0, float("nan")
        for m, s_m, j_m in zip(lengths, s, j, strict=True):
            c = null.equivalent_confidence(float(s_m), m)
            f = float(null.freqs_hz[j_m])
            if null.mains_hz.size and np.any(np.abs(f - null.mains_hz) <= null.mains_tol_hz):
                c *= null.mains_gain
            if c > best:
                best, best_f = c, f
        return best, best_f
