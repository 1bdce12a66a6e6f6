"""Moving contrast edges to events: the scene's straight segments, swept across the image by
the camera's turn, and the objects' elliptical outlines, swept by their own motion.

Both draw events uniformly over the area an edge sweeps in a linear sub-step (the expected
count is ``swept area [px^2] x |dL| / C_lo``), thinned per pixel by the sensor's acceptance
tables (:func:`er_core.sim.sensor.accept_table`), and write packed keys
(:func:`er_core.sim.readout.pack_one`). Segments: :func:`edge_jobs` (the parallelogram of
every segment and sub-step) then :func:`edge_events_kernel`; outlines:
:func:`swept_outline` and :func:`silhouette_jobs` then :func:`silhouette_kernel`.

Event times (``edge_timing`` of the scenario). ``uniform``: the moment the edge passes the
event's sampled point, uniform over the sub-step (Poisson-like). ``crossing``: an event's
pixel follows from the sampled point as before, and its time is the moment the edge's
blurred ramp brings that pixel's *centre* across the event's threshold level: the ramp
fraction at the sampled offset picks one of the pixel's ``n = |dL| / C_p`` levels (its own
threshold ``C_p``, from the acceptance table), and the event moves to the centre of that
level's band (stratified, one time per level and pixel, as for a pixel whose reference
sits half a threshold from the background), plus the sensor's latency jitter. A straight
edge moving at v px/s therefore fires its columns (rows) one lattice period 1/v apart: a
line at v = omega / IFOV and its harmonics. A crossing outside the window moves by whole
pixels along the motion (the neighbour crosses the same level one period later). A second
event drawn into an occupied band lands on the same time and is merged by the pixel's dead
time: the Poisson draw has a pixel's mean count, a real pixel one event per level.

Design notes. One 64-bit random word per event (:mod:`er_core.sim.rawbits`) is split into
16-bit uniforms (along-edge position, time, threshold acceptance) and two 8-bit ones whose
sum gives a triangular across-edge blur (same variance as the Gaussian PSF, no
transcendental call): 1/65536 is 0.001 px on a 64 px segment; 1/65536 of a sub-step stays
below the 1 us quantisation for sub-steps up to 65 ms (longer ones, in slow linear motion,
resolve 1.5 us). Crossing times take no further bits: the position inside the chosen
level's band is a uniform independent of the band, and gives the jitter.
"""

from __future__ import annotations

import math

import numba
import numpy as np

from er_core.sim.rawbits import M8, M16, S16, S32, S40, S48, U8, U16
from er_core.sim.readout import pack, pack_one

TRIANGLE = math.sqrt(6.0)  # half-width of a triangular kernel per Gaussian sigma


@numba.njit(cache=True, inline="always")
def _edge_word(bits):
    """An edge event's random word (module docstring): along-edge position ``u`` and
    across-sweep fraction ``s`` in (0, 1), triangular ``v`` in (-1, 1), 16 acceptance bits."""
    u = ((bits & M16) + 0.5) * U16
    s = (((bits >> S16) & M16) + 0.5) * U16
    v = ((((bits >> S32) & M8) + ((bits >> S40) & M8)) + 1.0) * U8 - 1.0
    return u, s, v, bits >> S48


SQRT3 = math.sqrt(3.0)  # a uniform on (-1, 1) times this has unit variance
MAX_SHIFT_PX = 8.0  # a crossing moved into its window by at most this many pixels


@numba.njit(cache=True, inline="always")
def _tri_cdf(z):
    """CDF of the triangular kernel on (-1, 1)."""
    return 0.5 * (1.0 + z) * (1.0 + z) if z < 0.0 else 1.0 - 0.5 * (1.0 - z) * (1.0 - z)


@numba.njit(cache=True, inline="always")
def _tri_inv(q):
    """Inverse of :func:`_tri_cdf`."""
    return math.sqrt(2.0 * q) - 1.0 if q < 0.5 else 1.0 - math.sqrt(2.0 * (1.0 - q))


@numba.njit(cache=True, inline="always")
def _crossing_time(s, v, resid, w, D, n_lv, t_a, dt, jitter_us):
    """Time [us] at which the ramp brings an event's pixel across its threshold level.

    The event was sampled at across-sweep fraction ``s`` and ramp offset ``w v`` (along
    the unit normal, ``w`` the kernel's half-width [px]); ``resid`` [px] is its pixel
    centre minus that point, along the normal; ``D`` [px] the edge's normal motion over
    the sub-step. ``q`` = the ramp fraction already passed at the offset picks the band
    ``k`` of the pixel's ``n_lv`` threshold levels; the event moves to the band's centre
    (stratified: one level per band, not i.i.d. over the ramp), and the position inside
    the band, a uniform independent of ``k``, gives the latency jitter (uniform with
    standard deviation ``jitter_us``)."""
    sg = 1.0 if D > 0.0 else -1.0
    q = _tri_cdf(-sg * v)
    k = math.floor(q * n_lv)
    hi = min(k + 1.0, n_lv)
    r = (q * n_lv - k) / (hi - k)
    vc = -sg * _tri_inv((k + hi) / (2.0 * n_lv))
    s_c = s + (resid + w * (v - vc)) / D
    return t_a + s_c * dt + jitter_us * SQRT3 * (2.0 * r - 1.0)


@numba.njit(cache=True, inline="always")
def _into_window(t, nx, ny, D, dt, t_end):
    """A crossing time outside ``[0, t_end)`` moved by whole pixels along the motion: the
    pixel ``m`` steps ahead (along the normal's larger axis) crosses the same level ``m``
    lattice periods later. Returns (time, pixel steps in x, in y, ok); not ok: more than
    :data:`MAX_SHIFT_PX` steps, or still outside (the caller keeps the sweep time)."""
    if t >= 0.0 and t < t_end:
        return t, 0, 0, True
    along_x = abs(nx) >= abs(ny)
    a_n = abs(nx) if along_x else abs(ny)
    period = a_n * dt / abs(D)
    m = math.ceil(-t / period) if t < 0.0 else -(math.floor((t - t_end) / period) + 1)
    t2 = t + m * period
    step = m if (nx if along_x else ny) * D > 0.0 else -m
    ok = abs(m) <= MAX_SHIFT_PX and t2 >= 0.0 and t2 < t_end
    return t2, (step if along_x else 0), (0 if along_x else step), ok


# ----------------------------------------------------------------------------- segments
def edge_jobs_reference(P, front, dL, bright_img, blur_px, t_rel, width, height, c_lo_on,
                        c_lo_off, psf_sigma_px, margin_px=4.0):  # fmt: skip
    """Numpy reference of :func:`edge_jobs`: the swept parallelogram of every segment in
    every sub-step that can emit events, with its expected event count.

    Args:
        P: (K+1, S, 2, 2) segment end points [px] at the K+1 sub-step boundaries.
        front: (K+1, S, 2) end point in front of the camera.
        dL: (S,) log-contrast across each edge; bright_img: (S,) sign of the bright side.
        blur_px: (S,) or scalar extra blur; t_rel: (K+1,) boundary times [us].

    Returns:
        seg (J, 8), t_a (J,), dt (J,), lam (J,), pol (J,) uint8, blur (J,), levels (J,)
        (``dL / C_lo``): jobs in (sub-step, segment) order, for :func:`edge_events_kernel`.
    """
    P0a, P1a, P0b, P1b = P[:-1, :, 0], P[:-1, :, 1], P[1:, :, 0], P[1:, :, 1]
    e = P1a - P0a
    length = np.sqrt((e * e).sum(-1))  # (K, S)
    with np.errstate(invalid="ignore", divide="ignore"):
        nx, ny = -e[..., 1] / length, e[..., 0] / length
    d = 0.5 * (P0b + P1b - P0a - P1a)
    dn = d[..., 0] * nx + d[..., 1] * ny
    pol = (dn * bright_img < 0).astype(np.uint8)  # ON when the edge moves toward the dark side
    c_lo = np.where(pol == 1, c_lo_on, c_lo_off)
    lam = length * np.abs(dn) * dL / c_lo
    levels = np.broadcast_to(dL / c_lo, lam.shape)
    K = P.shape[0] - 1
    pts = P.reshape(K + 1, -1, 4)  # both end points, x y x y
    xs = np.concatenate([pts[:-1, :, 0::2], pts[1:, :, 0::2]], -1)
    ys = np.concatenate([pts[:-1, :, 1::2], pts[1:, :, 1::2]], -1)
    ok = (
        front[:-1].all(-1)
        & front[1:].all(-1)
        & (xs.max(-1) > -margin_px)
        & (xs.min(-1) < width - 1 + margin_px)
        & (ys.max(-1) > -margin_px)
        & (ys.min(-1) < height - 1 + margin_px)
        & (lam > 0)
    )
    kk, ss = np.nonzero(ok)
    seg = np.concatenate([P0a[kk, ss], P1a[kk, ss], P0b[kk, ss], P1b[kk, ss]], -1)
    t_a = t_rel[kk].astype(np.float64)
    dt = (t_rel[kk + 1] - t_rel[kk]).astype(np.float64)
    blur_s = np.broadcast_to(np.asarray(blur_px, float), (P.shape[1],))[ss]
    blur = TRIANGLE * np.sqrt(psf_sigma_px * psf_sigma_px + blur_s**2)
    return seg, t_a, dt, lam[kk, ss], pol[kk, ss], blur, levels[kk, ss]


@numba.njit(cache=True, nogil=True, error_model="numpy")
def _edge_jobs_jit(P, front, dL, bright, blur_s, t_rel, width, height, c_lo_on, c_lo_off,
                   psf, margin):  # pragma: no cover  # fmt: skip
    K, S = P.shape[0] - 1, P.shape[1]
    seg = np.empty((K * S, 8))
    t_a, dt, lam, blur = np.empty(K * S), np.empty(K * S), np.empty(K * S), np.empty(K * S)
    levels = np.empty(K * S)
    pol = np.empty(K * S, np.uint8)
    j = 0
    for k in range(K):
        for s in range(S):
            if not (
                front[k, s, 0] and front[k, s, 1] and front[k + 1, s, 0] and front[k + 1, s, 1]
            ):
                continue
            x0a, y0a, x1a, y1a = P[k, s, 0, 0], P[k, s, 0, 1], P[k, s, 1, 0], P[k, s, 1, 1]
            x0b, y0b = P[k + 1, s, 0, 0], P[k + 1, s, 0, 1]
            x1b, y1b = P[k + 1, s, 1, 0], P[k + 1, s, 1, 1]
            x_hi = max(max(x0a, x1a), max(x0b, x1b))
            x_lo = min(min(x0a, x1a), min(x0b, x1b))
            y_hi = max(max(y0a, y1a), max(y0b, y1b))
            y_lo = min(min(y0a, y1a), min(y0b, y1b))
            if not (x_hi > -margin and x_lo < width - 1 + margin):
                continue
            if not (y_hi > -margin and y_lo < height - 1 + margin):
                continue
            # the reference's arithmetic, operation for operation (bit-identical jobs)
            ex, ey = x1a - x0a, y1a - y0a
            length = np.sqrt(ex * ex + ey * ey)
            nx, ny = -ey / length, ex / length
            dx = 0.5 * (x0b + x1b - x0a - x1a)
            dy = 0.5 * (y0b + y1b - y0a - y1a)
            dn = dx * nx + dy * ny
            on = dn * bright[s] < 0  # ON when the edge moves toward the dark side
            c_lo = c_lo_on if on else c_lo_off
            lj = length * abs(dn) * dL[s] / c_lo
            if not lj > 0:  # NaN (a zero-length segment) too
                continue
            seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3] = x0a, y0a, x1a, y1a
            seg[j, 4], seg[j, 5], seg[j, 6], seg[j, 7] = x0b, y0b, x1b, y1b
            t_a[j] = np.float64(t_rel[k])
            dt[j] = np.float64(t_rel[k + 1] - t_rel[k])
            lam[j] = lj
            levels[j] = dL[s] / c_lo
            pol[j] = 1 if on else 0
            blur[j] = TRIANGLE * np.sqrt(psf * psf + blur_s[s] ** 2)
            j += 1
    return (
        seg[:j].copy(),
        t_a[:j].copy(),
        dt[:j].copy(),
        lam[:j].copy(),
        pol[:j].copy(),
        blur[:j].copy(),
        levels[:j].copy(),
    )


def edge_jobs(P, front, dL, bright_img, blur_px, t_rel, width, height, c_lo_on, c_lo_off,
              psf_sigma_px, margin_px=4.0):  # fmt: skip
    """Compiled :func:`edge_jobs_reference` (same jobs, bit for bit, in the same order)."""
    n_seg = P.shape[1]
    blur_s = np.ascontiguousarray(np.broadcast_to(np.asarray(blur_px, float), (n_seg,)))
    return _edge_jobs_jit(
        np.ascontiguousarray(P, np.float64), np.ascontiguousarray(front), np.asarray(dL, float),
        np.asarray(bright_img, float), blur_s, np.asarray(t_rel, np.int64), int(width),
        int(height), float(c_lo_on), float(c_lo_off), float(psf_sigma_px), float(margin_px),
    )  # fmt: skip


@numba.njit(cache=True, nogil=True)
def edge_events_kernel(
    seg: np.ndarray,  # (J, 8) float64: p0a(x, y), p1a, p0b, p1b [px]
    t_a: np.ndarray,  # (J,) float64 sub-step start, relative to the window [us]
    dt: np.ndarray,  # (J,) float64 sub-step length [us]
    counts: np.ndarray,  # (J,) int64 events drawn per job
    pol: np.ndarray,  # (J,) uint8 polarity
    blur: np.ndarray,  # (J,) float64 half-width of the triangular across-edge blur [px]
    t_free: np.ndarray,  # (J,) uint8: 1 = event times independent of the sweep position
    levels: np.ndarray,  # (J,) float64 |dL| / C_lo of a crossing-timed job (not t_free);
    #                      0: sweep time
    raw: np.ndarray,  # (sum(counts) + sum(counts[t_free])) uint64 random bits
    acc_on: np.ndarray,  # (H, W) uint32 acceptance thresholds, ON
    acc_off: np.ndarray,  # (H, W) uint32 acceptance thresholds, OFF
    jitter_us: float,  # latency jitter of crossing-timed events (standard deviation) [us]
    t_end_us: float,  # the window's length: crossing times stay in [0, t_end_us) [us]
    out: np.ndarray,  # (>= sum(counts),) uint64 packed events (see :func:`pack`)
    kept: np.ndarray,  # (J,) int64, incremented by the events kept per job
) -> int:
    """Sample edge events over swept parallelograms; returns how many were kept.

    An edge event's time is the moment the edge crosses its point (the across-sweep
    fraction s of the sub-step), or with ``levels`` > 0 the moment the edge's ramp brings
    its pixel's centre across the event's threshold level (module docstring). A ``t_free``
    job is an area whose brightness changes all at once (the sky while the camera
    pitches): its events take their time from a second random word, so no row of the area
    fires at a fixed phase of every sub-step."""
    height, width = acc_on.shape
    m = 0
    r = 0
    for j in range(counts.shape[0]):
        n = counts[j]
        if n == 0:
            continue
        x0a, y0a, x1a, y1a = seg[j, 0], seg[j, 1], seg[j, 2], seg[j, 3]
        x0b, y0b, x1b, y1b = seg[j, 4], seg[j, 5], seg[j, 6], seg[j, 7]
        ex, ey = x1a - x0a, y1a - y0a
        norm = math.sqrt(ex * ex + ey * ey)
        nx, ny = (-ey / norm, ex / norm) if norm > 0 else (0.0, 0.0)
        acc = acc_on if pol[j] else acc_off
        for _ in range(n):
            bits = raw[r]
            r += 1
            tau = -1.0
            if t_free[j]:
                tau = ((raw[r] & M16) + 0.5) * U16
                r += 1
            u, s, v, a = _edge_word(bits)
            off = blur[j] * v
            xa = x0a + u * (x1a - x0a)
            ya = y0a + u * (y1a - y0a)
            xb = x0b + u * (x1b - x0b)
            yb = y0b + u * (y1b - y0b)
            x = xa + s * (xb - xa) + off * nx
            y = ya + s * (yb - ya) + off * ny
            xi = math.floor(x + 0.5)
            yi = math.floor(y + 0.5)
            if xi < 0 or yi < 0 or xi >= width or yi >= height:
                continue
            a_p = acc[int(yi), int(xi)]
            if a >= a_p:
                continue
            tf = t_a[j] + (s if tau < 0 else tau) * dt[j]
            if levels[j] > 0.0 and tau < 0:
                dn = (xb - xa) * nx + (yb - ya) * ny
                if abs(dn) > 1e-9:
                    resid = (xi - x) * nx + (yi - y) * ny
                    n_lv = levels[j] * (a_p * U16)
                    tc = _crossing_time(s, v, resid, blur[j], dn, n_lv, t_a[j], dt[j], jitter_us)
                    tc, sx, sy, ok = _into_window(tc, nx, ny, dn, dt[j], t_end_us)
                    x2, y2 = xi + sx, yi + sy
                    if ok and x2 >= 0 and y2 >= 0 and x2 < width and y2 < height:
                        tf, xi, yi = tc, x2, y2
            t = np.uint64(math.floor(tf))
            out[m] = pack_one(t, xi, yi, pol[j])
            kept[j] += 1
            m += 1
    return m


def edge_events_reference(seg, t_a, dt, counts, pol, blur, t_free, levels, raw, acc_on,
                          acc_off, jitter_us, t_end_us):  # fmt: skip
    """Numpy reference of :func:`edge_events_kernel`: (packed events, kept per job)."""
    height, width = acc_on.shape
    j = np.repeat(np.arange(counts.size), counts)
    words = 1 + t_free[j].astype(np.int64)  # random words per event, consumed in order
    first = np.cumsum(words) - words
    free = t_free[j] == 1
    tau = (((raw[np.where(free, first + 1, first)] & np.uint64(0xFFFF)).astype(np.float64)
            + 0.5) * U16)  # fmt: skip
    raw = raw[first]
    s_ = seg[j]
    ex, ey = s_[:, 2] - s_[:, 0], s_[:, 3] - s_[:, 1]
    norm = np.sqrt(ex * ex + ey * ey)
    with np.errstate(invalid="ignore", divide="ignore"):
        nx = np.where(norm > 0, -ey / norm, 0.0)
        ny = np.where(norm > 0, ex / norm, 0.0)
    bits = raw.astype(np.uint64)
    m16 = np.uint64(0xFFFF)
    u = ((bits & m16).astype(np.float64) + 0.5) * U16
    s = (((bits >> np.uint64(16)) & m16).astype(np.float64) + 0.5) * U16
    m8 = np.uint64(0xFF)
    v8 = ((bits >> np.uint64(32)) & m8) + ((bits >> np.uint64(40)) & m8)
    v = (v8.astype(np.float64) + 1.0) * U8 - 1.0
    a = bits >> np.uint64(48)
    off = blur[j] * v
    xa = s_[:, 0] + u * (s_[:, 2] - s_[:, 0])
    ya = s_[:, 1] + u * (s_[:, 3] - s_[:, 1])
    xb = s_[:, 4] + u * (s_[:, 6] - s_[:, 4])
    yb = s_[:, 5] + u * (s_[:, 7] - s_[:, 5])
    xi = np.floor(xa + s * (xb - xa) + off * nx + 0.5)
    yi = np.floor(ya + s * (yb - ya) + off * ny + 0.5)
    inside = (xi >= 0) & (yi >= 0) & (xi < width) & (yi < height)
    xc = np.where(inside, xi, 0).astype(np.intp)
    yc = np.where(inside, yi, 0).astype(np.intp)
    thr = np.where(pol[j] == 1, acc_on[yc, xc], acc_off[yc, xc])
    keep = inside & (a < thr)
    t = t_a[j] + np.where(free, tau, s) * dt[j]
    dn = (xb - xa) * nx + (yb - ya) * ny
    crossing = keep & (levels[j] > 0) & ~free & (np.abs(dn) > 1e-9)
    resid = (xi - (xa + s * (xb - xa) + off * nx)) * nx
    resid = resid + (yi - (ya + s * (yb - ya) + off * ny)) * ny
    n_lv = levels[j] * (thr * U16)
    t, xi, yi = _crossing_reference(
        crossing, t, xi, yi, s, v, resid, blur[j], dn, n_lv, t_a[j], dt[j], nx, ny, jitter_us,
        t_end_us, width, height,
    )  # fmt: skip
    kept = np.bincount(j[keep], minlength=counts.size)
    t = np.floor(t[keep]).astype(np.int64)
    return pack(t, xi[keep], yi[keep], pol[j][keep]), kept


def _crossing_reference(sel, t, xi, yi, s, v, resid, w, D, n_lv, t_a, dt, nx, ny, jitter_us,
                        t_end, width, height):  # fmt: skip
    """Numpy :func:`_crossing_time` then :func:`_into_window` on the events ``sel``:
    (times [us, float], x, y), the others unchanged."""
    with np.errstate(invalid="ignore", divide="ignore"):
        sg = np.where(D > 0.0, 1.0, -1.0)
        z = -sg * v
        q = np.where(z < 0.0, 0.5 * (1.0 + z) * (1.0 + z), 1.0 - 0.5 * (1.0 - z) * (1.0 - z))
        k = np.floor(q * n_lv)
        hi = np.minimum(k + 1.0, n_lv)
        r = (q * n_lv - k) / (hi - k)
        qc = (k + hi) / (2.0 * n_lv)
        vc = -sg * np.where(qc < 0.5, np.sqrt(2.0 * qc) - 1.0, 1.0 - np.sqrt(2.0 * (1.0 - qc)))
        s_c = s + (resid + w * (v - vc)) / D
        tc = t_a + s_c * dt + jitter_us * SQRT3 * (2.0 * r - 1.0)
        inside = (tc >= 0.0) & (tc < t_end)
        along_x = np.abs(nx) >= np.abs(ny)
        period = np.where(along_x, np.abs(nx), np.abs(ny)) * dt / np.abs(D)
        m = np.where(tc < 0.0, np.ceil(-tc / period), -(np.floor((tc - t_end) / period) + 1))
        m = np.where(inside, 0.0, m)
        t2 = tc + m * period
        step = np.where(np.where(along_x, nx, ny) * D > 0.0, m, -m)
        x2 = xi + np.where(along_x, step, 0.0)
        y2 = yi + np.where(along_x, 0.0, step)
        ok = inside | ((np.abs(m) <= MAX_SHIFT_PX) & (t2 >= 0.0) & (t2 < t_end))
        ok &= sel & (x2 >= 0) & (y2 >= 0) & (x2 < width) & (y2 < height)
    t2 = np.where(inside, tc, t2)
    return np.where(ok, t2, t), np.where(ok, x2, xi), np.where(ok, y2, yi)


# ----------------------------------------------------------------------------- outlines
def swept_outline(
    centre_px: np.ndarray, axes_px: np.ndarray, dL: np.ndarray
) -> tuple[np.ndarray, np.ndarray]:
    """Motion and swept contrast of translating ellipses.

    An ellipse of semi-axes (a, b) translating by d sweeps ``|d| W`` pixels on each half of
    its outline (``W = 2 sqrt(a^2 e_y^2 + b^2 e_x^2)`` its width across the motion
    ``e = d / |d|``).

    Args:
        centre_px: (m, K + 1, 2) centres at the sub-step boundaries [px].
        axes_px: (m, 2) semi-axes [px].
        dL: (m,) log contrast [log_e].

    Returns:
        d: (m, K, 2) motion per sub-step [px]; swept: (m, K) ``|d| W dL`` [px^2 log_e].
    """
    d = np.diff(centre_px, axis=1)  # (m, K, 2)
    dist = np.sqrt((d * d).sum(-1))
    a, b = axes_px[:, 0:1], axes_px[:, 1:2]  # (m, 1)
    with np.errstate(invalid="ignore", divide="ignore"):
        ex, ey = d[..., 0] / dist, d[..., 1] / dist
        width = 2 * np.sqrt(a * a * ey * ey + b * b * ex * ex)
    return d, np.where(dist > 0, dist * width, 0.0) * dL[:, None]  # (m, K)


def silhouette_jobs(
    centre_px: np.ndarray, d: np.ndarray, axes_px: np.ndarray, t_rel_us: np.ndarray
) -> np.ndarray:
    """(m * K * 2, 8) :func:`silhouette_kernel` jobs: per object, sub-step and outline
    half: start centre (2), motion (2), semi-axes (2), start time and length [us]."""
    m_, K = d.shape[:2]
    job = np.empty((m_, K, 2, 8))
    job[..., 0:2] = centre_px[:, :-1, None, :]
    job[..., 2:4] = d[:, :, None, :]
    job[..., 4] = axes_px[:, 0:1][:, :, None]
    job[..., 5] = axes_px[:, 1:2][:, :, None]
    job[..., 6] = t_rel_us[None, :-1, None]
    job[..., 7] = np.diff(t_rel_us)[None, :, None]
    return job.reshape(-1, 8)


@numba.njit(cache=True, nogil=True)
def silhouette_kernel(
    job: np.ndarray,  # (J, 8) float64: centre x, y at the sub-step start, displacement
    #                   dx, dy over it [px], semi-axes a, b [px], t_a, dt [us]
    side: np.ndarray,  # (J,) uint8: 1 = leading half of the outline, 0 = trailing
    pol: np.ndarray,  # (J,) uint8 polarity of the job's events
    counts: np.ndarray,  # (J,) int64 events drawn per job
    blur: np.ndarray,  # (J,) float64 half-width of the triangular across-edge blur [px]
    levels: np.ndarray,  # (J,) float64 |dL| / C_lo of a crossing-timed job; 0: sweep time
    raw: np.ndarray,  # (sum(counts),) uint64 random bits
    acc_on: np.ndarray,
    acc_off: np.ndarray,
    jitter_us: float,  # latency jitter of crossing-timed events (standard deviation) [us]
    t_end_us: float,  # the window's length: crossing times stay in [0, t_end_us) [us]
    out: np.ndarray,  # uint64 packed events
    kept: np.ndarray,  # (J,) int64, incremented per kept event
) -> int:
    """Moving-ellipse events: on the outline with density ~ |v . n| (exact for a rigid
    ellipse in linear motion), i.e. outline angle ``theta0 + asin(2u - 1)`` (leading half)
    or that plus pi (trailing half), ``theta0 = atan2(dy a, dx b)``; times as
    :func:`edge_events_kernel`'s."""
    height, width = acc_on.shape
    m = 0
    r = 0
    for j in range(counts.shape[0]):
        n = counts[j]
        if n == 0:
            continue
        cx, cy, dx, dy = job[j, 0], job[j, 1], job[j, 2], job[j, 3]
        a, b, t_a, dt = job[j, 4], job[j, 5], job[j, 6], job[j, 7]
        th0 = math.atan2(dy * a, dx * b) + (0.0 if side[j] else math.pi)
        acc = acc_on if pol[j] else acc_off
        for _ in range(n):
            bits = raw[r]
            r += 1
            u, s, v, acc_bits = _edge_word(bits)
            th = th0 + math.asin(2.0 * u - 1.0)
            c, sn = math.cos(th), math.sin(th)
            nx, ny = b * c, a * sn
            nn = math.sqrt(nx * nx + ny * ny)
            off = blur[j] * v / nn if nn > 0 else 0.0
            x = cx + s * dx + a * c + off * nx
            y = cy + s * dy + b * sn + off * ny
            xi = math.floor(x + 0.5)
            yi = math.floor(y + 0.5)
            if xi < 0 or yi < 0 or xi >= width or yi >= height:
                continue
            a_p = acc[int(yi), int(xi)]
            if acc_bits >= a_p:
                continue
            tf = t_a + s * dt
            if levels[j] > 0.0 and nn > 0:
                ux, uy = nx / nn, ny / nn
                dn = dx * ux + dy * uy
                if abs(dn) > 1e-9:
                    resid = (xi - x) * ux + (yi - y) * uy
                    n_lv = levels[j] * (a_p * U16)
                    tc = _crossing_time(s, v, resid, blur[j], dn, n_lv, t_a, dt, jitter_us)
                    tc, sx, sy, ok = _into_window(tc, ux, uy, dn, dt, t_end_us)
                    x2, y2 = xi + sx, yi + sy
                    if ok and x2 >= 0 and y2 >= 0 and x2 < width and y2 < height:
                        tf, xi, yi = tc, x2, y2
            t = np.uint64(math.floor(tf))
            out[m] = pack_one(t, xi, yi, pol[j])
            kept[j] += 1
            m += 1
    return m


def silhouette_reference(job, side, pol, counts, blur, levels, raw, acc_on, acc_off,
                         jitter_us, t_end_us):  # fmt: skip
    """Numpy reference of :func:`silhouette_kernel`: (packed events, kept per job)."""
    height, width = acc_on.shape
    j = np.repeat(np.arange(counts.size), counts)
    g = job[j]
    bits = raw.astype(np.uint64)
    m16, m8 = np.uint64(0xFFFF), np.uint64(0xFF)
    u = ((bits & m16).astype(np.float64) + 0.5) * U16
    s = (((bits >> np.uint64(16)) & m16).astype(np.float64) + 0.5) * U16
    v8 = ((bits >> np.uint64(32)) & m8) + ((bits >> np.uint64(40)) & m8)
    v = (v8.astype(np.float64) + 1.0) * U8 - 1.0
    acc_bits = bits >> np.uint64(48)
    a, b = g[:, 4], g[:, 5]
    th0 = np.arctan2(g[:, 3] * a, g[:, 2] * b) + np.where(side[j] == 1, 0.0, np.pi)
    th = th0 + np.arcsin(2.0 * u - 1.0)
    c, sn = np.cos(th), np.sin(th)
    nx, ny = b * c, a * sn
    nn = np.sqrt(nx * nx + ny * ny)
    with np.errstate(invalid="ignore", divide="ignore"):
        off = np.where(nn > 0, blur[j] * v / nn, 0.0)
    x = g[:, 0] + s * g[:, 2] + a * c + off * nx
    y = g[:, 1] + s * g[:, 3] + b * sn + off * ny
    xi, yi = np.floor(x + 0.5), np.floor(y + 0.5)
    inside = (xi >= 0) & (yi >= 0) & (xi < width) & (yi < height)
    xc = np.where(inside, xi, 0).astype(np.intp)
    yc = np.where(inside, yi, 0).astype(np.intp)
    thr = np.where(pol[j] == 1, acc_on[yc, xc], acc_off[yc, xc])
    keep = inside & (acc_bits < thr)
    with np.errstate(invalid="ignore", divide="ignore"):
        ux, uy = nx / nn, ny / nn
    dn = g[:, 2] * ux + g[:, 3] * uy
    crossing = keep & (levels[j] > 0) & (nn > 0) & (np.abs(dn) > 1e-9)
    resid = (xi - x) * ux + (yi - y) * uy
    t, xi, yi = _crossing_reference(
        crossing, g[:, 6] + s * g[:, 7], xi, yi, s, v, resid, blur[j], dn,
        levels[j] * (thr * U16), g[:, 6], g[:, 7], ux, uy, jitter_us, t_end_us, width, height,
    )  # fmt: skip
    kept = np.bincount(j[keep], minlength=counts.size)
    t = np.floor(t[keep]).astype(np.int64)
    return pack(t, xi[keep], yi[keep], pol[j][keep]), kept
