"""Compiled hot paths of the simulator, each with a plain numpy/Python reference for tests.

Design notes. The kernels take *pre-drawn* random bits (``Generator.bit_generator.random_raw``)
instead of drawing inside numba: all randomness stays in the one seeded
``np.random.Generator`` (numba's own RNG would be a second, global stream), and the numpy
references produce bit-identical output from the same bits, so a test can compare them
exactly. One 64-bit word per edge event is split into 16-bit uniforms (along-edge
position, time, threshold acceptance) and two 8-bit ones whose sum gives a triangular
across-edge blur (same variance as the Gaussian PSF, no transcendental call): 1/65536 is
0.001 px on a 64 px segment; 1/65536 of a sub-step stays below the 1 us quantisation for
sub-steps up to 65 ms (longer ones, in slow linear motion, resolve 1.5 us).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from er_core.sim.edges import edge_events_kernel, silhouette_kernel
from er_core.sim.readout import counting_sort, pack, pack_one, refractory_pack_kernel
from er_core.sim.sensor import noise_kernel

_U16 = 1.0 / 65536.0
_U8 = 1.0 / 256.0
# uint64 constants: numba promotes uint64 (op) int64 to float64, so keep the bit arithmetic
# in uint64 throughout
_M16 = np.uint64(0xFFFF)
_M8 = np.uint64(0xFF)
_S16 = np.uint64(16)
_S32 = np.uint64(32)
_S40 = np.uint64(40)
_S48 = np.uint64(48)


@numba.njit(cache=True, inline="always")
def _normal4(bits):
    """Approximately standard normal from four 16-bit uniforms (Irwin-Hall, +-3.46 sigma)."""
    u = (
        ((bits & _M16) + 0.5)
        + (((bits >> _S16) & _M16) + 0.5)
        + (((bits >> _S32) & _M16) + 0.5)
        + (((bits >> _S48) & _M16) + 0.5)
    ) * _U16
    return (u - 2.0) * 1.7320508075688772


@numba.njit(cache=True, nogil=True)
def pulse_kernel(
    t_pass: np.ndarray,  # (P,) float64 pulse times [us, absolute]
    counts: np.ndarray,  # (P,) int64 events per pulse
    train: np.ndarray,  # (P,) int64 train of each pulse
    par: np.ndarray,  # (R, 6) float64 per train: spread_us, dx, dy, a, b [px], ring (0/1)
    first_off: np.ndarray,  # (R,) uint8: dark pulse, OFF first
    owner: np.ndarray,  # (R,) int64 object of each train
    centre: np.ndarray,  # (n_obj, K+1, 2) object centres at the sub-step boundaries [px]
    t_sub: np.ndarray,  # (K+1,) float64 sub-step boundaries [us, absolute]
    jitter_us: float,
    psf_px: float,
    t0_us: int,
    t1_us: int,
    width: int,
    height: int,
    raw: np.ndarray,  # (sum(counts), 4) uint64 random bits
    out: np.ndarray,  # uint64 packed events
    per_obj: np.ndarray,  # (n_obj,) int64, incremented per kept event
) -> int:
    """Events of pulse trains: time in the pulse plus jitter, position in the emitting
    area (rotor disk / outline) around the object's interpolated centre plus blur."""
    m = 0
    r = 0
    k_last = t_sub.shape[0] - 2
    for q in range(counts.shape[0]):
        j = train[q]
        o = owner[j]
        for _ in range(counts[q]):
            w1, w2, w3, w4 = raw[r, 0], raw[r, 1], raw[r, 2], raw[r, 3]
            r += 1
            frac = ((w1 & _M16) + 0.5) * _U16
            rr = (((w1 >> _S16) & _M16) + 0.5) * _U16
            th = (((w1 >> _S32) & _M16) + 0.5) * _U16 * 6.283185307179586
            t = t_pass[q] + frac * par[j, 0] + jitter_us * _normal4(w2)
            if t < t0_us or t >= t1_us:
                continue
            k = 0
            while k < k_last and t_sub[k + 1] <= t:
                k += 1
            f = (t - t_sub[k]) / (t_sub[k + 1] - t_sub[k])
            rad = 1.0 if par[j, 5] > 0 else math.sqrt(rr)
            x = centre[o, k, 0] * (1 - f) + centre[o, k + 1, 0] * f + par[j, 1]
            y = centre[o, k, 1] * (1 - f) + centre[o, k + 1, 1] * f + par[j, 2]
            x += par[j, 3] * rad * math.cos(th) + psf_px * _normal4(w3)
            y += par[j, 4] * rad * math.sin(th) + psf_px * _normal4(w4)
            xi = math.floor(x + 0.5)
            yi = math.floor(y + 0.5)
            if xi < 0 or yi < 0 or xi >= width or yi >= height:
                continue
            p = np.uint64(1) if (frac >= 0.5) == (first_off[j] == 1) else np.uint64(0)
            tt = np.uint64(math.floor(t) - t0_us)
            out[m] = pack_one(tt, xi, yi, p)
            per_obj[o] += 1
            m += 1
    return m


def pulse_reference(
    t_pass, counts, train, par, first_off, owner, centre, t_sub, jitter_us, psf_px, t0_us,
    t1_us, width, height, raw,
):  # fmt: skip
    """Numpy reference of :func:`pulse_kernel`: (packed events, kept per object)."""

    def normal4(b):
        u = sum(((b >> np.uint64(16 * i)) & np.uint64(0xFFFF)).astype(np.float64) + 0.5
                for i in range(4)) * _U16  # fmt: skip
        return (u - 2.0) * 1.7320508075688772

    q = np.repeat(np.arange(counts.size), counts)
    j = train[q]
    o = owner[j]
    w = raw.astype(np.uint64)
    m16 = np.uint64(0xFFFF)
    frac = ((w[:, 0] & m16).astype(np.float64) + 0.5) * _U16
    rr = (((w[:, 0] >> np.uint64(16)) & m16).astype(np.float64) + 0.5) * _U16
    th = (((w[:, 0] >> np.uint64(32)) & m16).astype(np.float64) + 0.5) * _U16 * 6.283185307179586
    t = t_pass[q] + frac * par[j, 0] + jitter_us * normal4(w[:, 1])
    k = np.clip(np.searchsorted(t_sub, t, side="right") - 1, 0, t_sub.size - 2)
    f = (t - t_sub[k]) / (t_sub[k + 1] - t_sub[k])
    rad = np.where(par[j, 5] > 0, 1.0, np.sqrt(rr))
    x = centre[o, k, 0] * (1 - f) + centre[o, k + 1, 0] * f + par[j, 1]
    y = centre[o, k, 1] * (1 - f) + centre[o, k + 1, 1] * f + par[j, 2]
    x = x + (par[j, 3] * rad * np.cos(th) + psf_px * normal4(w[:, 2]))
    y = y + (par[j, 4] * rad * np.sin(th) + psf_px * normal4(w[:, 3]))
    xi, yi = np.floor(x + 0.5), np.floor(y + 0.5)
    keep = (t >= t0_us) & (t < t1_us) & (xi >= 0) & (yi >= 0) & (xi < width) & (yi < height)
    p = ((frac >= 0.5) == (first_off[j] == 1)).astype(np.uint8)
    tt = np.floor(t[keep]).astype(np.int64) - t0_us
    kept = np.bincount(o[keep], minlength=centre.shape[0])
    return pack(tt, xi[keep], yi[keep], p[keep]), kept


def warm_up() -> None:
    """Compile (or load from cache) every kernel on tiny inputs."""
    acc = np.full((2, 2), 65536, np.uint32)
    z = np.zeros(1)
    one = np.zeros(1, np.uint64)
    edge_events_kernel(
        np.zeros((1, 8)), z, z, np.zeros(1, np.int64), np.zeros(1, np.uint8), z,
        np.zeros(1, np.uint8), np.zeros(0, np.uint64), acc, acc, one, np.zeros(1, np.int64),
    )  # fmt: skip
    noise_kernel(
        np.zeros((1, 2), np.uint64), np.ones(1), np.zeros(1, np.int64), np.zeros(1, np.int64),
        np.ones(1, np.int64), np.zeros(1, np.int64), 0, np.zeros(1, np.uint32), 10, one,
    )  # fmt: skip
    silhouette_kernel(
        np.zeros((1, 8)), np.zeros(1, np.uint8), np.zeros(1, np.uint8), np.zeros(1, np.int64),
        z, np.zeros(0, np.uint64), acc, acc, one, np.zeros(1, np.int64),
    )  # fmt: skip
    pulse_kernel(
        z, np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros((1, 6)), np.zeros(1, np.uint8),
        np.zeros(1, np.int64), np.zeros((1, 2, 2)), np.array([0.0, 1.0]), 1.0, 1.0, 0, 1, 2, 2,
        np.zeros((0, 4), np.uint64), one, np.zeros(1, np.int64),
    )  # fmt: skip
    keys = counting_sort(one, 4, np.zeros(5, np.int32))
    o = [
        np.zeros(1, np.int64),
        np.zeros(1, np.uint16),
        np.zeros(1, np.uint16),
        np.zeros(1, np.uint8),
    ]
    refractory_pack_kernel(keys, 0, 1, 2, np.full(4, -(2**62), np.int64), *o)
