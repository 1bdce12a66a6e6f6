"""Hand-built event scenes for SAGE tests: a gimbal scanning across static world edges.

Independent of the SAGE code: events are generated at world bearings and projected through
the exact per-event gimbal attitude with a plain pinhole model (the camera has no
distortion). Static edges fire only while the camera turns (rate ~ edge length x image
speed); the target fires from its propellers all the time and from its silhouette while the
camera turns; hot pixels fire at fixed image positions.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from er_core.camera import CameraModel
from er_core.events import EVENTS_DTYPE
from er_core.pose import PoseTrack, gimbal_R_WC, ray_of_bearing


@dataclass
class Scene:
    camera: CameraModel
    events: np.ndarray  # (n,) EVENTS_DTYPE, sorted
    poses: PoseTrack
    edge_az_rad: np.ndarray  # (k,) azimuths of the vertical edges
    edge_el_rad: np.ndarray  # (k, 2) elevation spans
    target_bearing: Callable  # t_us -> (az_rad, el_rad)
    hot_xy: np.ndarray  # (h, 2) hot pixel coordinates
    duration_us: int
    point_az_rad: np.ndarray | None = None  # (m,) compact static features
    point_el_rad: np.ndarray | None = None


def triangle_yaw(t_s: np.ndarray, amp_rad: float, rate_rad_s: float) -> np.ndarray:
    """Back-and-forth sweep between -amp and +amp at a constant rate, starting at -amp."""
    period = 4 * amp_rad / rate_rad_s
    ph = np.mod(t_s, period) / period
    return -amp_rad + 2 * amp_rad * np.where(ph < 0.5, 2 * ph, 2 - 2 * ph)


def _project(cam, az, el, t_us, yaw_fn, pitch_rad):
    R = gimbal_R_WC(yaw_fn(t_us * 1e-6), np.full(t_us.size, pitch_rad))
    rays_C = np.einsum("nji,nj->ni", R, ray_of_bearing(az, el))
    z = rays_C[:, 2]
    x = cam.K[0, 0] * rays_C[:, 0] / z + cam.K[0, 2]
    y = cam.K[1, 1] * rays_C[:, 1] / z + cam.K[1, 2]
    valid = (z > 0) & (x >= -0.5) & (x < cam.width - 0.5) & (y >= -0.5) & (y < cam.height - 0.5)
    return x, y, valid


def _moving_times(rng, lam_per_s_at_unit_rate, rate_fn, dur_us):
    """Event times of a Poisson process whose rate is proportional to |camera rate|."""
    t_grid = np.arange(0, dur_us, 1000)
    lam = lam_per_s_at_unit_rate * np.abs(rate_fn(t_grid * 1e-6)) * 1e-3
    n = rng.poisson(lam)
    t = np.repeat(t_grid, n) + rng.integers(0, 1000, n.sum())
    return t


def scan_scene(
    yaw_fn: Callable[[np.ndarray], np.ndarray],
    duration_s: float,
    seed: int = 0,
    *,
    pitch_deg: float = 2.0,
    n_edges: int = 40,
    target_az_deg: float = 3.0,
    target_el_deg: float = 4.0,
    target_rate_deg_s: float = 0.3,
    target_radius_px: float = 2.0,
    target_flicker_ev_s: float = 3000.0,
    target_blade_hz: float | None = None,
    target_events_per_px: float = 1.0,
    edge_events_per_px: float = 0.15,
    noise_hz_px: float = 0.2,
    hot_pixels: int = 0,
    hot_rate_hz: float = 500.0,
    n_points: int = 0,
    point_events_per_px: float = 4.0,
    point_span_deg: float = 22.0,
    target_t0_s: float = 0.0,
) -> Scene:
    rng = np.random.default_rng(seed)
    cam = CameraModel.default()
    pitch = math.radians(pitch_deg)
    dur_us = int(duration_s * 1e6)

    def rate_fn(t_s):  # yaw rate [rad/s], numerically
        return (yaw_fn(t_s + 1e-5) - yaw_fn(t_s - 1e-5)) / 2e-5

    t_pose = np.arange(0, dur_us + 1000, 1000, dtype=np.int64)
    poses = PoseTrack.from_gimbal(t_pose, yaw_fn(t_pose * 1e-6), np.full(t_pose.size, pitch))
    per_rad = 1.0 / cam.ifov_rad  # px per rad of image motion

    packets = []
    edge_az = rng.uniform(math.radians(-22), math.radians(22), n_edges)
    el_lo = rng.uniform(math.radians(-1.5), math.radians(0.5), n_edges)
    length = rng.uniform(50, 200, n_edges) * cam.ifov_rad
    edge_el = np.stack([el_lo, el_lo + length], axis=1)
    for k in range(n_edges):
        lam = (length[k] * per_rad) * per_rad * edge_events_per_px
        t = _moving_times(rng, lam, rate_fn, dur_us)
        az = edge_az[k] + rng.normal(0, 0.3 * cam.ifov_rad, t.size)
        el = rng.uniform(edge_el[k, 0], edge_el[k, 1], t.size)
        packets.append((t, az, el))

    # compact static features (distant lights, pole and tree tops): a pixel wide, firing
    # only while the camera turns, ``point_events_per_px`` per pixel of image motion
    point_az = rng.uniform(-math.radians(point_span_deg), math.radians(point_span_deg), n_points)
    point_el = rng.uniform(math.radians(-1.5), math.radians(5.0), n_points)
    for k in range(n_points):
        t = _moving_times(rng, per_rad * point_events_per_px * rng.uniform(0.5, 1.5), rate_fn,
                          dur_us)  # fmt: skip
        packets.append((t, point_az[k] + rng.normal(0, 0.3 * cam.ifov_rad, t.size),
                        point_el[k] + rng.normal(0, 0.3 * cam.ifov_rad, t.size)))  # fmt: skip

    v_az = math.radians(target_rate_deg_s)

    def target_bearing(t_us):
        t_us = np.asarray(t_us)
        az = math.radians(target_az_deg) + v_az * t_us * 1e-6
        return az, np.full(np.shape(t_us), math.radians(target_el_deg))

    t_sweep = _moving_times(
        rng, 2 * target_radius_px * per_rad * target_events_per_px, rate_fn, dur_us
    )
    if target_blade_hz is None:  # unstructured flicker
        t_flick = rng.integers(0, dur_us, rng.poisson(target_flicker_ev_s * duration_s))
    else:  # a blade-pass pulse train: pulses with missing cycles, jittered events
        period_us = 1e6 / target_blade_hz
        pulses = np.arange(0, dur_us, period_us)
        pulses = pulses[rng.random(pulses.size) > 0.15]
        per_pulse = rng.poisson(target_flicker_ev_s / target_blade_hz, pulses.size)
        t_flick = np.repeat(pulses, per_pulse) + rng.normal(0, 0.04 * period_us, per_pulse.sum())
        t_flick = np.clip(np.round(t_flick), 0, dur_us - 1).astype(np.int64)
    t = np.concatenate([t_sweep, t_flick])
    t = t[t >= int(target_t0_s * 1e6)]  # the target appears at target_t0_s
    r = target_radius_px * cam.ifov_rad
    rho = r * np.sqrt(rng.uniform(0, 1, t.size))
    phi = rng.uniform(0, 2 * math.pi, t.size)
    taz, tel = target_bearing(t)
    packets.append((t, taz + rho * np.cos(phi) / math.cos(tel[0]), tel + rho * np.sin(phi)))

    xs, ys, ts = [], [], []
    for t, az, el in packets:
        x, y, valid = _project(cam, az, el, t, yaw_fn, pitch)
        ts.append(t[valid])
        xs.append(np.floor(x[valid] + 0.5))
        ys.append(np.floor(y[valid] + 0.5))
    n = rng.poisson(noise_hz_px * cam.width * cam.height * duration_s)
    ts.append(rng.integers(0, dur_us, n))
    xs.append(rng.integers(0, cam.width, n))
    ys.append(rng.integers(0, cam.height, n))
    hot_xy = np.stack(
        [rng.integers(0, cam.width, hot_pixels), rng.integers(0, cam.height, hot_pixels)], 1
    )
    for hx, hy in hot_xy:
        n = rng.poisson(hot_rate_hz * duration_s)
        ts.append(rng.integers(0, dur_us, n))
        xs.append(np.full(n, hx))
        ys.append(np.full(n, hy))
    t = np.concatenate(ts)
    x = np.clip(np.concatenate(xs), 0, cam.width - 1)
    y = np.clip(np.concatenate(ys), 0, cam.height - 1)
    order = np.argsort(t, kind="stable")
    ev = np.empty(t.size, EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"] = t[order], x[order], y[order]
    ev["p"] = rng.integers(0, 2, t.size)
    return Scene(cam, ev, poses, edge_az, edge_el, target_bearing, hot_xy, dur_us, point_az,
                 point_el)  # fmt: skip


def sweep_scene(
    seed: int = 0, *, duration_s: float = 1.6, amp_deg: float = 12.0, rate_deg_s: float = 60.0, **kw
) -> Scene:
    """A back-and-forth sweep at ``rate_deg_s`` over +-``amp_deg``."""
    amp, rate = math.radians(amp_deg), math.radians(rate_deg_s)
    return scan_scene(lambda t: triangle_yaw(t, amp, rate), duration_s, seed, **kw)


def step_raster_yaw(amp_deg: float, step_deg: float, rate_deg_s: float, dwell_s: float):
    """Short sweeps between long dwells: from -amp to +amp and back in steps of ``step_deg``
    at ``rate_deg_s``, dwelling ``dwell_s`` at each stop (starting with a dwell at -amp)."""
    n = round(2 * amp_deg / step_deg)
    stops = np.radians(-amp_deg + step_deg * np.arange(n + 1))
    stops = np.concatenate([stops, stops[-2:0:-1]])  # there and back, periodic
    move_s = math.radians(step_deg) / math.radians(rate_deg_s)
    leg = dwell_s + move_s

    def yaw(t_s):
        t_s = np.asarray(t_s, np.float64)
        k = np.floor(t_s / leg).astype(np.int64)
        frac = np.clip((t_s - k * leg - dwell_s) / move_s, 0.0, 1.0)
        a, b = stops[k % stops.size], stops[(k + 1) % stops.size]
        return a + (b - a) * frac

    return yaw


def random_slew_yaw(amp_deg: float, rate_deg_s: float, dwell_s: tuple[float, float], seed: int):
    """Random slews at ``rate_deg_s`` to uniform stops in +-amp, with random dwells."""
    rng = np.random.default_rng(seed)
    stops = np.radians(rng.uniform(-amp_deg, amp_deg, 400))
    dwells = rng.uniform(*dwell_s, 400)
    rate = math.radians(rate_deg_s)
    t_starts = [0.0]
    for i in range(1, stops.size):
        t_starts.append(t_starts[-1] + dwells[i - 1] + abs(stops[i] - stops[i - 1]) / rate)
    t_starts = np.array(t_starts)  # when the camera leaves stop i-1 ... arrives at stop i

    def yaw(t_s):
        t_s = np.asarray(t_s, np.float64)
        i = np.clip(np.searchsorted(t_starts, t_s, side="right") - 1, 0, stops.size - 2)
        move_t = t_s - t_starts[i] - dwells[i]
        d = stops[i + 1] - stops[i]
        return stops[i] + np.sign(d) * np.clip(move_t * rate, 0.0, np.abs(d))

    return yaw
