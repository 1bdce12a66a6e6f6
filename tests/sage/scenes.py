"""Hand-built event scenes for SAGE tests: a gimbal sweeping across static world edges.

Independent of the SAGE code: events are generated from world bearings projected through
the exact (per-event) gimbal attitude and ``CameraModel.ray_to_pixel``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from er_core.camera import CameraModel
from er_core.events import EVENTS_DTYPE
from er_core.pose import PoseTrack, gimbal_R_WC, ray_of_bearing


@dataclass
class SweepScene:
    camera: CameraModel
    events: np.ndarray  # (n,) EVENTS_DTYPE, sorted
    poses: PoseTrack
    edge_az_rad: np.ndarray  # (k,) azimuths of the vertical edges
    edge_el_rad: np.ndarray  # (k, 2) elevation spans
    target_bearing: callable  # t_us -> (az_rad, el_rad)
    duration_us: int


def triangle_yaw(t_s: np.ndarray, amp_rad: float, rate_rad_s: float) -> np.ndarray:
    """Back-and-forth sweep between -amp and +amp at a constant rate, starting at -amp."""
    period = 4 * amp_rad / rate_rad_s
    ph = np.mod(t_s, period) / period
    return -amp_rad + 2 * amp_rad * np.where(ph < 0.5, 2 * ph, 2 - 2 * ph)


def _project(cam, az, el, t_us, yaw_fn, pitch_rad):
    R = gimbal_R_WC(yaw_fn(t_us * 1e-6), np.full(t_us.size, pitch_rad))
    rays_C = np.einsum("nji,nj->ni", R, ray_of_bearing(az, el))
    return cam.ray_to_pixel(rays_C)


def sweep_scene(
    seed: int = 0,
    *,
    duration_s: float = 2.4,
    amp_deg: float = 12.0,
    rate_deg_s: float = 60.0,
    pitch_deg: float = 2.0,
    n_edges: int = 40,
    target_az_deg: float = 3.0,
    target_el_deg: float = 4.0,
    target_rate_deg_s: float = 0.3,
    target_radius_px: float = 2.0,
    target_flicker_ev_s: float = 3000.0,
    noise_hz_px: float = 0.2,
    edge_events_per_px: float = 0.2,
    target_events_per_px: float = 1.0,
) -> SweepScene:
    """Static vertical edges (a skyline of 50-200 px posts) below a slowly moving target."""
    rng = np.random.default_rng(seed)
    cam = CameraModel.default()
    amp, rate = math.radians(amp_deg), math.radians(rate_deg_s)
    pitch = math.radians(pitch_deg)
    dur_us = int(duration_s * 1e6)

    def yaw_fn(t_s):
        return triangle_yaw(t_s, amp, rate)

    t_pose = np.arange(0, dur_us + 1000, 1000, dtype=np.int64)
    poses = PoseTrack.from_gimbal(t_pose, yaw_fn(t_pose * 1e-6), np.full(t_pose.size, pitch))
    flow_px_s = rate / cam.ifov_rad

    packets = []
    # static edges: vertical posts at fixed bearings, events only while the camera moves
    edge_az = rng.uniform(math.radians(-22), math.radians(22), n_edges)
    el_lo = rng.uniform(math.radians(-1.5), math.radians(0.5), n_edges)
    length = rng.uniform(50, 200, n_edges) * cam.ifov_rad
    edge_el = np.stack([el_lo, el_lo + length], axis=1)
    for k in range(n_edges):
        lam = (length[k] / cam.ifov_rad) * flow_px_s * edge_events_per_px * duration_s
        n = rng.poisson(lam)
        t = rng.integers(0, dur_us, n)
        az = edge_az[k] + rng.normal(0, 0.3 * cam.ifov_rad, n)
        el = rng.uniform(edge_el[k, 0], edge_el[k, 1], n)
        packets.append((t, az, el))

    # the target: a small blob drifting in azimuth; swept-edge events plus propeller flicker
    v_az = math.radians(target_rate_deg_s)

    def target_bearing(t_us):
        t_us = np.asarray(t_us)
        return math.radians(target_az_deg) + v_az * t_us * 1e-6, np.full(
            t_us.shape, math.radians(target_el_deg)
        )

    r = target_radius_px * cam.ifov_rad
    lam = 2 * target_radius_px * flow_px_s * target_events_per_px + target_flicker_ev_s
    n = rng.poisson(lam * duration_s)
    t = rng.integers(0, dur_us, n)
    rho = r * np.sqrt(rng.uniform(0, 1, n))
    phi = rng.uniform(0, 2 * math.pi, n)
    taz, tel = target_bearing(t)
    packets.append((t, taz + rho * np.cos(phi) / math.cos(tel[0]), tel + rho * np.sin(phi)))

    xs, ys, ts = [], [], []
    for t, az, el in packets:
        x, y, valid = _project(cam, az, el, t, yaw_fn, pitch)
        ts.append(t[valid])
        xs.append(np.floor(x[valid] + 0.5))
        ys.append(np.floor(y[valid] + 0.5))
    # background activity noise
    n = rng.poisson(noise_hz_px * cam.width * cam.height * duration_s)
    ts.append(rng.integers(0, dur_us, n))
    xs.append(rng.integers(0, cam.width, n))
    ys.append(rng.integers(0, cam.height, n))
    t = np.concatenate(ts)
    x = np.clip(np.concatenate(xs), 0, cam.width - 1)
    y = np.clip(np.concatenate(ys), 0, cam.height - 1)
    order = np.argsort(t, kind="stable")
    ev = np.empty(t.size, EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"] = t[order], x[order], y[order]
    ev["p"] = rng.integers(0, 2, t.size)
    return SweepScene(cam, ev, poses, edge_az, edge_el, target_bearing, dur_us)
