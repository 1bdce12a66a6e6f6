"""Sensor model: per-pixel thresholds, background activity, hot pixels, dead time, rate cap.

Design notes. The fixed pattern (threshold mismatch, BA-rate mismatch, which pixels are hot)
is a property of the *sensor*, drawn once from ``SensorConfig.fpn_seed``, not from the
episode seed: hot pixels stay at the same image positions across episodes, as on a real
EVK4. Per-pixel thresholds act by thinning: signal events are drawn at the rate of the
lowest threshold ``c_lo`` (thresholds are clipped below at mean - 2 sigma, which keeps
76 % of the draws at sigma/C = 0.12) and kept with
probability ``c_lo / C_p``, which is exact in expectation and costs one gather per event.
Per-pixel BA rates are log-normal; to sample a pixel in O(1) the rates are quantised into
``N_BA_CLASSES`` equal-population classes (class rate = mean of its members), every hot
pixel is its own source, and sources are drawn with Walker's alias method (O(1), no
branchy binary search). The dead time is applied after the one sort, with the last
event time of every pixel carried across windows; background-activity events bypass it
(a BA event lands within a dead time of another event of its pixel with probability
``rate x refractory ~ 1e-5``), which spares their random access to the per-pixel state.
Hot pixels do go through it (at 100-1000 Hz the dead time matters).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from er_core.camera import CameraModel
from er_core.sim.config import SensorConfig
from er_core.sim.kernels import accept_table, alias_table, noise_kernel
from er_core.sim.readout import pack

N_BA_CLASSES = 16
_NEVER_US = -(2**62)


@dataclass(frozen=True)
class Lighting:
    """Scales applied to day values for one lighting condition."""

    contrast_scale: float  # scene and target contrast [-]
    noise_scale: float  # background-activity rate [-]
    jitter_scale: float  # timestamp jitter (slower pixels in the dark) [-]
    bandwidth_gain: float  # response to fast pulses (propellers) [-]


LIGHTING: dict[str, Lighting] = {
    "day": Lighting(1.0, 1.0, 1.0, 1.0),
    "dusk": Lighting(0.6, 2.0, 2.5, 0.7),
    "night": Lighting(0.3, 5.0, 8.0, 0.4),
}
"""Lighting presets (registry keyed by ``ScenarioConfig.lighting``). Dim light lowers the
photoreceptor bandwidth and raises shot noise, so contrast and pulse response drop while BA
noise and latency jitter grow (v2e, IEBCS)."""


def lighting(name: str) -> Lighting:
    if name not in LIGHTING:
        raise ValueError(f"lighting={name!r} is not one of {sorted(LIGHTING)}")
    return LIGHTING[name]


class SensorModel:
    """Fixed-pattern sensor state and the noise source for one camera.

    Args:
        cfg: sensor parameters.
        camera: sets the pixel grid.
        light: lighting preset (scales the BA rate and jitter).
    """

    def __init__(self, cfg: SensorConfig, camera: CameraModel, light: Lighting) -> None:
        self.cfg = cfg
        self.width, self.height = camera.width, camera.height
        self.light = light
        npix = self.width * self.height
        fpn = np.random.default_rng(cfg.fpn_seed)
        g_thr, g_ba, g_hot = fpn.spawn(3)
        shape = (self.height, self.width)
        sig = cfg.contrast_sigma
        self.c_on = np.clip(
            g_thr.normal(cfg.contrast_on, sig, shape), cfg.contrast_on - 2 * sig, None
        ).astype(np.float32)  # (H, W)
        self.c_off = np.clip(
            g_thr.normal(cfg.contrast_off, sig, shape), cfg.contrast_off - 2 * sig, None
        ).astype(np.float32)
        self.c_lo_on = float(self.c_on.min())
        self.c_lo_off = float(self.c_off.min())
        self.acc_on = accept_table(self.c_on, self.c_lo_on)  # (H, W) uint32
        self.acc_off = accept_table(self.c_off, self.c_lo_off)

        # background activity: log-normal per pixel, quantised into equal-population classes
        ba_scale = cfg.ba_rate_hz * light.noise_scale
        log_rate = g_ba.normal(0.0, cfg.ba_spread_decades * math.log(10), npix)
        order = np.argsort(log_rate, kind="stable")
        classes = np.array_split(order, N_BA_CLASSES)
        class_rate = np.array([ba_scale * np.exp(log_rate[c]).mean() for c in classes])
        n_hot = round(cfg.hot_pixel_fraction * npix)
        self.hot_pix = np.sort(g_hot.choice(npix, n_hot, replace=False)).astype(np.int64)
        self.hot_rate_hz = cfg.hot_rate_hz * np.exp(
            g_hot.normal(0.0, cfg.hot_spread_decades * math.log(10), n_hot)
        )  # (n_hot,) [Hz]
        self.ba_rate_px = np.empty(npix)  # (H * W,) per-pixel BA rate as sampled [Hz]
        for c, r in zip(classes, class_rate, strict=True):
            self.ba_rate_px[c] = r
        pool = np.concatenate([*classes, self.hot_pix]).astype(np.int64)
        # pixel bits only (y << 12 | x << 1 < 2^23): uint32 halves the table
        self._pool = pack(0, pool % self.width, pool // self.width, 0).astype(np.uint32)
        sizes = np.array([c.size for c in classes] + [1] * n_hot, np.int64)
        rates = np.concatenate([class_rate * sizes[:N_BA_CLASSES], self.hot_rate_hz])  # [Hz]
        self.total_noise_rate_hz = float(rates.sum())
        self._size = sizes
        self._start = np.concatenate([[0], np.cumsum(sizes)[:-1]]).astype(np.int64)
        self._prob, self._alias = alias_table(rates if rates.sum() > 0 else np.ones(rates.size))
        self._on_thr = np.concatenate(
            [np.full(N_BA_CLASSES, round(cfg.ba_on_fraction * 2048)), np.full(n_hot, 1024)]
        ).astype(np.int64)
        self.last_t = np.full(npix, _NEVER_US, np.int64)  # (H * W,) dead-time state [us]

    @property
    def ba_rate_hz(self) -> float:
        """Mean background-activity rate per pixel, hot pixels excluded [Hz]."""
        return float(self.ba_rate_px.mean())

    @property
    def jitter_us(self) -> float:
        return self.cfg.jitter_us * self.light.jitter_scale

    def reset(self) -> None:
        """Forget the dead-time state (a new recording)."""
        self.last_t.fill(_NEVER_US)

    def noise_count(self, rng: np.random.Generator, window_us: int) -> int:
        return int(rng.poisson(self.total_noise_rate_hz * window_us * 1e-6))

    def noise_into(self, rng: np.random.Generator, n: int, window_us: int, out: np.ndarray) -> None:
        """Write ``n`` packed noise events (times relative to the window) into ``out``."""
        if n == 0:
            return
        raw = rng.bit_generator.random_raw(2 * n).reshape(n, 2)
        noise_kernel(
            raw, self._prob, self._alias, self._start, self._size, self._on_thr,
            N_BA_CLASSES, self._pool, window_us, out,
        )  # fmt: skip

    def noise_arrays(self):
        """Arguments of the noise sampler after ``raw`` (for the reference test)."""
        return (
            self._prob, self._alias, self._start, self._size, self._on_thr, N_BA_CLASSES,
            self._pool,
        )  # fmt: skip


def rate_limit(
    events: np.ndarray, rng: np.random.Generator, max_ev_s: float, slice_us: int
) -> np.ndarray:
    """Event-rate controller: in each time slice over budget, keep a uniform random subset.

    Like the EVK4's ERC, the cap is a count per slice (``max_ev_s * slice_us``); slices
    under budget pass untouched.
    """
    if max_ev_s <= 0 or events.size == 0:
        return events
    budget = max_ev_s * slice_us * 1e-6
    sl = (events["t"] - events["t"][0]) // slice_us
    counts = np.bincount(sl)
    over = counts > budget
    if not over.any():
        return events
    keep_p = np.where(over, budget / np.maximum(counts, 1), 1.0)[sl]
    return events[rng.random(events.size) < keep_p]
