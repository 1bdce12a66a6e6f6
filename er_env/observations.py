"""Observation types: the SAGE bearing memory, the candidate table and the gimbal state.

``dict`` is ``Dict(memory, candidates, gimbal)``; ``flat`` concatenates the same three into
one ``Box`` for plain MLP policies. Every value is float32, clipped to the declared bounds
and returned in fresh arrays (the persistent grids here are updated in place and copied
once per step).

Memory channels (``MEMORY_CHANNELS``), each in [0, 1], on SAGE's coarse polar grid over the
field of regard (row 0 = highest elevation, column 0 = lowest azimuth):

====================  =================================================================
``activity``          decayed event rate r, as r / (r + rate_scale)
``persistence``       fraction of the cell's recent events explained as background
``transient``         decayed candidate (transient) support rate, as r / (r + rate_scale)
``since_observed``    time since the cell was last in view / since_cap_s (1: never)
``confidence``        best CHG-LISTA confidence c of a candidate in the cell, as
                      c / (c + threshold) (0.5 = the verifier's threshold), decayed
``confirmed``         1 where a live confirmed track points
``dwell``             how long the cell has been in view without a break (in view at the
                      end of every window since) / max_age_s, saturating at 1; 0 out of
                      view. What a memoryless policy needs to leave a tile after a
                      while (the other channels look the same in the 1st and the 20th
                      window of a stare)
====================  =================================================================

Candidate table (``top_k`` rows by confidence, ``CANDIDATE_COLUMNS``): valid (0/1), az and
el over the field of regard in [-1, 1], confidence as above, frequency / max_freq_hz,
log1p(support) / log1p(10^4), age of its track / max_age_s, confirmed (0/1).
Gimbal: yaw and pitch over the field of regard in [-1, 1], rates / max slew rate.
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np
from gymnasium import spaces

from er_core.pipeline import DetectorSnapshot
from er_env.config import ObservationConfig
from er_env.types import GimbalLimits, GimbalState

MEMORY_CHANNELS = (
    "activity",
    "persistence",
    "transient",
    "since_observed",
    "confidence",
    "confirmed",
    "dwell",
)
CANDIDATE_COLUMNS = ("valid", "az", "el", "confidence", "freq", "support", "age", "confirmed")
_CAND_LOW = np.array([0, -1, -1, 0, 0, 0, 0, 0], np.float32)
_LOG_SUPPORT = math.log1p(1e4)


class DictObservation:
    """``Dict(memory (C, H, W), candidates (K, 8), gimbal (4,))``, float32."""

    def __init__(
        self, cfg: ObservationConfig, view: DetectorSnapshot, limits: GimbalLimits
    ) -> None:
        if cfg.top_k < 1:
            raise ValueError(f"observation.top_k={cfg.top_k} must be >= 1")
        self.cfg = cfg
        self.grid = view.grid
        self.threshold = view.threshold
        self.max_rate = limits.max_rate_rad_s
        h, w = self.grid.shape
        c, k = len(MEMORY_CHANNELS), cfg.top_k
        self.space = spaces.Dict(
            {
                "memory": spaces.Box(0.0, 1.0, (c, h, w), np.float32),
                "candidates": spaces.Box(
                    np.tile(_CAND_LOW, (k, 1)), np.ones((k, 8), np.float32), dtype=np.float32
                ),
                "gimbal": spaces.Box(-1.0, 1.0, (4,), np.float32),
            }
        )
        self.memory = np.zeros((c, h, w), np.float32)  # persistent, updated in place
        self._cand = np.zeros((k, 8), np.float32)
        self._conf = np.zeros(h * w, np.float32)  # decayed confidence channel
        self._dwell_s = np.zeros((h, w), np.float32)  # time in view without a break [s]
        self._az_mid = 0.5 * (self.grid.az0 + self.grid.az1)
        self.az_half_rad = 0.5 * self.grid.span_az  # half-spans of the field of regard
        self._el_mid = 0.5 * (self.grid.el0 + self.grid.el1)
        self.el_half_rad = 0.5 * (self.grid.el1 - self.grid.el0)

    def reset(self) -> None:
        self._conf[:] = 0.0
        self._dwell_s[:] = 0.0

    def unit_az(self, az: float) -> float:
        """Azimuth [rad] in the observation's [-1, 1] over the field of regard (as ``az``
        of the candidate table and the gimbal vector); ``unit_el`` likewise."""
        d = math.remainder(az - self._az_mid, 2 * math.pi)
        return d / self.az_half_rad

    def unit_el(self, el: float) -> float:
        return (el - self._el_mid) / self.el_half_rad

    def _conf_norm(self, c: float) -> float:
        return c / (c + self.threshold) if c > 0 else 0.0

    def observe(
        self, view: DetectorSnapshot, gimbal: GimbalState, window_s: float
    ) -> dict[str, np.ndarray]:
        """The observation of the detector's state ``view`` after a window of ``window_s``
        [s] ending at the attitude ``gimbal``; the memory channels keep their state."""
        self._update_memory(view, window_s)
        return {
            "memory": self.memory.copy(),
            "candidates": self._candidate_table(view).copy(),
            "gimbal": self._gimbal_vector(gimbal),
        }

    def _update_memory(self, view: DetectorSnapshot, window_s: float) -> None:
        cfg, m = self.cfg, self.memory
        events, transient = view.channel("events"), view.channel("transient")
        since_s = np.minimum(view.channel("since_observed_s"), np.float32(cfg.since_cap_s))
        s = np.float32(cfg.rate_scale)
        np.divide(events, events + s, out=m[0])
        m[1] = view.channel("persistence")
        np.divide(transient, transient + s, out=m[2])
        np.multiply(since_s, np.float32(1.0 / cfg.since_cap_s), out=m[3])
        in_view = since_s <= 0.1 * window_s  # in view at the window's end (its last tenth)
        self._dwell_s = np.where(in_view, self._dwell_s + np.float32(window_s), np.float32(0))
        np.multiply(self._dwell_s, np.float32(1.0 / cfg.max_age_s), out=m[6])
        self._conf *= np.float32(math.exp(-window_s / cfg.confidence_tau_s))
        if view.detections:
            az = np.array([d.az_rad for d in view.detections])
            el = np.array([d.el_rad for d in view.detections])
            cn = np.array([self._conf_norm(d.confidence) for d in view.detections], np.float32)
            idx = self.grid.index(az, el)
            ok = idx >= 0
            np.maximum.at(self._conf, idx[ok], cn[ok])
        m[4] = self._conf.reshape(m[4].shape)
        m[5] = 0.0
        live = view.confirmed
        if live:
            idx = self.grid.index(
                np.array([t.az_rad for t in live]), np.array([t.el_rad for t in live])
            )
            m[5].reshape(-1)[idx[idx >= 0]] = 1.0
        np.clip(m, 0.0, 1.0, out=m)
        np.nan_to_num(m, copy=False, nan=0.0)

    def _candidate_table(self, view: DetectorSnapshot) -> np.ndarray:
        cfg, cand = self.cfg, self._cand
        cand[:] = 0.0
        tracks = {t.track_id: t for t in view.tracks}
        now = view.t_us or 0
        ranked = sorted(view.detections, key=lambda d: -d.confidence)[: cfg.top_k]
        for r, d in enumerate(ranked):
            tr = tracks.get(d.track_id)
            f = d.freq_hz if math.isfinite(d.freq_hz) else 0.0
            cand[r] = (
                1.0,
                self.unit_az(d.az_rad),
                self.unit_el(d.el_rad),
                self._conf_norm(d.confidence),
                f / cfg.max_freq_hz,
                math.log1p(d.support) / _LOG_SUPPORT,
                0.0 if tr is None else (now - tr.first_seen_us) * 1e-6 / cfg.max_age_s,
                float(tr is not None and tr.confirmed),
            )
        np.nan_to_num(cand, copy=False, nan=0.0)
        np.clip(cand, _CAND_LOW, 1.0, out=cand)
        return cand

    def _gimbal_vector(self, gimbal: GimbalState) -> np.ndarray:
        g = np.array(
            [
                self.unit_az(gimbal.yaw_rad),
                self.unit_el(gimbal.pitch_rad),
                gimbal.yaw_rate_rad_s / self.max_rate,
                gimbal.pitch_rate_rad_s / self.max_rate,
            ],
            np.float32,
        )
        np.clip(np.nan_to_num(g, nan=0.0), -1.0, 1.0, out=g)
        return g


class FlatObservation(DictObservation):
    """The ``dict`` observation flattened into one float32 ``Box`` (memory, candidates,
    gimbal, in that order)."""

    def __init__(
        self, cfg: ObservationConfig, view: DetectorSnapshot, limits: GimbalLimits
    ) -> None:
        super().__init__(cfg, view, limits)
        self.dict_space = self.space
        parts = [self.dict_space[k] for k in ("memory", "candidates", "gimbal")]
        self.space = spaces.Box(
            np.concatenate([p.low.ravel() for p in parts]),
            np.concatenate([p.high.ravel() for p in parts]),
            dtype=np.float32,
        )

    def observe(self, *args: Any, **kwargs: Any) -> np.ndarray:  # type: ignore[override]
        d = super().observe(*args, **kwargs)
        return np.concatenate([d["memory"].ravel(), d["candidates"].ravel(), d["gimbal"]])


OBSERVATIONS = {"dict": DictObservation, "flat": FlatObservation}
"""Observation types by ``type``."""
