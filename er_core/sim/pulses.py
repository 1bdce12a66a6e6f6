"""Pulse trains to events: propeller blade passes, wing beats and kite flutter.

An object describes its trains for a window (:class:`~er_core.sim.movers.Trains`: next pulse,
period, expected events per pulse, the emitting area); :func:`pulse_passes` draws the
window's pulses (dropped passes, Poisson counts) and :func:`pulse_kernel` places their
events: time in the pulse plus jitter, position in the rotor disk (or on the outline, for
flutter) around the object's interpolated centre plus blur, from four pre-drawn random
words per event (:mod:`er_core.sim.rawbits`).
"""

from __future__ import annotations

import math

import numba
import numpy as np

from er_core.sim.movers import Trains
from er_core.sim.rawbits import M16, S16, S32, S48, U16
from er_core.sim.readout import pack, pack_one


def pulse_passes(
    trains: list[tuple[int, Trains]], t1_us: int, rng: np.random.Generator
) -> tuple[np.ndarray, ...]:
    """Pulses of all trains up to ``t1_us`` (vectorised over trains); advances every train's
    ``next_us`` in place. Missing pulses are dropped, counts drawn (Poisson).

    Returns:
        t_pass (P,) [us], counts (P,), train index (P,), per-train parameters (R, 6)
        (spread_us, offset dx, dy, semi-axes a, b [px], ring), first_off (R,) uint8,
        owner (R,) object index.
    """
    sizes = [tr.period_us.size for _, tr in trains]
    owner = np.repeat([o for o, _ in trains], sizes)
    nxt = np.concatenate([tr.next_us for _, tr in trains])
    per = np.concatenate([tr.period_us for _, tr in trains])
    par = np.empty((nxt.size, 6))
    par[:, 0] = np.concatenate([tr.spread_us for _, tr in trains])
    par[:, 1:3] = np.concatenate([tr.offset_px for _, tr in trains])
    par[:, 3:5] = np.concatenate([tr.axes_px for _, tr in trains])
    par[:, 5] = np.repeat([float(tr.ring) for _, tr in trains], sizes)
    first_off = np.repeat([tr.first_off for _, tr in trains], sizes).astype(np.uint8)
    mean = np.concatenate([tr.mean_count for _, tr in trains])
    p_miss = np.concatenate([tr.p_miss for _, tr in trains])
    n_pass = np.maximum(0, np.ceil((t1_us - nxt) / per)).astype(np.int64)
    new_next = nxt + n_pass * per
    pos = 0
    for (_, tr), k in zip(trains, sizes, strict=True):
        tr.next_us[:] = new_next[pos : pos + k]
        pos += k
    tid = np.repeat(np.arange(nxt.size), n_pass)
    k = np.arange(tid.size) - np.repeat(np.cumsum(n_pass) - n_pass, n_pass)
    t_pass = nxt[tid] + k * per[tid]
    keep = rng.random(tid.size) >= p_miss[tid]
    counts = np.where(keep, rng.poisson(mean[tid]), 0).astype(np.int64)
    return t_pass, counts, tid, par, first_off, owner


@numba.njit(cache=True, inline="always")
def _normal4(bits):
    """Approximately standard normal from four 16-bit uniforms (Irwin-Hall, +-3.46 sigma)."""
    u = (
        ((bits & M16) + 0.5)
        + (((bits >> S16) & M16) + 0.5)
        + (((bits >> S32) & M16) + 0.5)
        + (((bits >> S48) & M16) + 0.5)
    ) * U16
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
            frac = ((w1 & M16) + 0.5) * U16
            rr = (((w1 >> S16) & M16) + 0.5) * U16
            th = (((w1 >> S32) & M16) + 0.5) * U16 * 6.283185307179586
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
                for i in range(4)) * U16  # fmt: skip
        return (u - 2.0) * 1.7320508075688772

    q = np.repeat(np.arange(counts.size), counts)
    j = train[q]
    o = owner[j]
    w = raw.astype(np.uint64)
    m16 = np.uint64(0xFFFF)
    frac = ((w[:, 0] & m16).astype(np.float64) + 0.5) * U16
    rr = (((w[:, 0] >> np.uint64(16)) & m16).astype(np.float64) + 0.5) * U16
    th = (((w[:, 0] >> np.uint64(32)) & m16).astype(np.float64) + 0.5) * U16 * 6.283185307179586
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
