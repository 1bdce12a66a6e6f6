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

import numba
import numpy as np

from er_core.camera import CameraModel
from er_core.sim.config import SensorConfig
from er_core.sim.rawbits import M11, M32, S11, S32
from er_core.sim.readout import BYPASS_BIT, T_SHIFT, pack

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


def accept_table(contrast: np.ndarray, c_lo: float) -> np.ndarray:
    """(H, W) uint32 acceptance thresholds for thinning events drawn at threshold ``c_lo``.

    An event drawn at the rate of the lowest threshold ``c_lo`` is kept at a pixel of
    threshold ``C_p >= c_lo`` with probability ``c_lo / C_p`` (a 16-bit uniform ``< table``).
    """
    return np.minimum(np.floor(65536.0 * c_lo / contrast), 65536).astype(np.uint32)


def alias_table(weights: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Walker alias table for O(1), branch-light sampling of ``k`` weighted sources.

    Returns ``(prob, alias)``: pick column ``i`` uniformly, keep it if a uniform is below
    ``prob[i]``, else take ``alias[i]``.
    """
    w = np.asarray(weights, np.float64)
    k = w.size
    scaled = w * k / w.sum()
    prob = np.ones(k)
    alias = np.arange(k, dtype=np.int64)
    small = [i for i in range(k) if scaled[i] < 1.0]
    large = [i for i in range(k) if scaled[i] >= 1.0]
    while small and large:
        s_, l_ = small.pop(), large.pop()
        prob[s_] = scaled[s_]
        alias[s_] = l_
        scaled[l_] -= 1.0 - scaled[s_]
        (small if scaled[l_] < 1.0 else large).append(l_)
    return prob, alias


@numba.njit(cache=True, nogil=True)
def noise_kernel(
    raw: np.ndarray,  # (n, 2) uint64 random bits
    prob: np.ndarray,  # (k,) float64 alias-table keep probabilities
    alias: np.ndarray,  # (k,) int64 alias-table alternatives
    start: np.ndarray,  # (k,) int64 first index of each source in ``pool``
    size: np.ndarray,  # (k,) int64 pixels per source
    on_thr: np.ndarray,  # (k,) int64 ON if 11 random bits < this
    n_bypass: int,  # sources below this index skip the dead-time filter
    pool: np.ndarray,  # (P,) uint32 packed pixel keys (y, x bits of :func:`pack`)
    window_us: int,
    out: np.ndarray,  # (n,) uint64 packed events
) -> None:
    """Background activity and hot pixels: source by rate (alias method), pixel, time, p."""
    k = np.uint64(prob.shape[0])
    w = np.uint64(window_us)
    for i in range(raw.shape[0]):
        b1 = raw[i, 0]
        b2 = raw[i, 1]
        col = np.int64(((b1 & M32) * k) >> S32)
        u = (b1 >> S32 >> S11) * (1.0 / 2097152.0)
        src = col if u < prob[col] else alias[col]
        pix = pool[start[src] + np.int64(((b2 & M32) * np.uint64(size[src])) >> S32)]
        t = ((b2 >> S32) * w) >> S32
        on = np.uint64(1) if np.int64((b1 >> S32) & M11) < on_thr[src] else np.uint64(0)
        flag = BYPASS_BIT if src < n_bypass else np.uint64(0)
        out[i] = (t << T_SHIFT) | flag | np.uint64(pix) | on


def noise_reference(raw, prob, alias, start, size, on_thr, n_bypass, pool, window_us):
    """Numpy reference of :func:`noise_kernel`: returns the packed events."""
    b1, b2 = raw[:, 0].astype(np.uint64), raw[:, 1].astype(np.uint64)
    m32, s32 = np.uint64(0xFFFFFFFF), np.uint64(32)
    col = (((b1 & m32) * np.uint64(prob.size)) >> s32).astype(np.intp)
    u = ((b1 >> s32) >> np.uint64(11)).astype(np.float64) * (1.0 / 2097152.0)
    src = np.where(u < prob[col], col, alias[col])
    low = b2 & m32
    idx = start[src].astype(np.uint64) + ((low * size[src].astype(np.uint64)) >> s32)
    pix = pool[idx.astype(np.intp)].astype(np.uint64)
    t = ((b2 >> s32) * np.uint64(window_us)) >> s32
    on = (((b1 >> s32) & np.uint64(0x7FF)).astype(np.int64) < on_thr[src]).astype(np.uint64)
    flag = np.where(src < n_bypass, BYPASS_BIT, np.uint64(0))
    return (t << T_SHIFT) | flag | pix | on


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
