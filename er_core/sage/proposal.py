"""Candidate proposal: adaptive event-density support in a motion-compensated image.

Design notes: under a 60 deg/s sweep the image moves ~650 px in a 100 ms window, so clusters
on a raw accumulated event frame are smeared streaks. SAGE already has every event's world
ray, so proposal works on a *virtual* undistorted image of the camera held at the window's
reference attitude: world-fixed (and slow) objects stay sharp there. Support is adaptive:
a box-filtered count image is thresholded at a Poisson-style level above its own mean
(``mu + k sqrt(mu)``, at least ``min_box_events``), connected components (OpenCV) of the
seeds define the support, and a component's members are the events on it. Components larger
than ``max_extent_px`` are extended structure (edges, horizon), not few-pixel drones.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import cv2
import numpy as np

from er_core.sage.config import ProposalConfig


@dataclass(frozen=True)
class Component:
    """One supported cluster in the reference image."""

    members: np.ndarray  # (m,) int64 indices into the proposal events, time order kept
    bbox: tuple[int, int, int, int]  # (x0, y0, x1, y1) [px], x1/y1 exclusive
    extent_px: int


def project_pinhole(rays_W: np.ndarray, R_WC: np.ndarray, K: np.ndarray) -> np.ndarray:
    """(n, 2) float32 undistorted pixel coordinates of world rays in a camera at ``R_WC``;
    rays behind the camera get NaN."""
    rays_C = rays_W @ R_WC.astype(rays_W.dtype)  # row-vector form of R_WC.T @ ray
    z = rays_C[:, 2]
    with np.errstate(divide="ignore", invalid="ignore"):
        xn = np.where(z > 0, rays_C[:, 0] / z, np.nan)
        yn = np.where(z > 0, rays_C[:, 1] / z, np.nan)
    u = K[0, 0] * xn + K[0, 1] * yn + K[0, 2]
    v = K[1, 1] * yn + K[1, 2]
    return np.stack([u, v], axis=1).astype(np.float32)


def find_components(
    uv: np.ndarray, width: int, height: int, cfg: ProposalConfig
) -> list[Component]:
    """Supported clusters of events at reference-image coordinates ``uv`` (n, 2).

    The canvas is the sensor extended to the events' extent (capped at ``max_canvas_px``),
    so events seen early or late in a sweep are kept.
    """
    if uv.shape[0] == 0:
        return []
    ok = np.isfinite(uv).all(axis=1)
    ui = np.full(uv.shape[0], -1, np.int64)
    vi = np.full(uv.shape[0], -1, np.int64)
    ui[ok] = np.floor(uv[ok, 0] + 0.5).astype(np.int64)
    vi[ok] = np.floor(uv[ok, 1] + 0.5).astype(np.int64)
    half = cfg.max_canvas_px // 2
    cx, cy = width // 2, height // 2
    x_lo = max(int(ui[ok].min()) if ok.any() else 0, cx - half)
    x_hi = min(int(ui[ok].max()) + 1 if ok.any() else width, cx + half)
    y_lo = max(int(vi[ok].min()) if ok.any() else 0, cy - half)
    y_hi = min(int(vi[ok].max()) + 1 if ok.any() else height, cy + half)
    if x_hi <= x_lo or y_hi <= y_lo:
        return []
    cw, ch = x_hi - x_lo, y_hi - y_lo
    inside = ok & (ui >= x_lo) & (ui < x_hi) & (vi >= y_lo) & (vi < y_hi)
    lin = (vi - y_lo) * cw + (ui - x_lo)
    lin_in = lin[inside]
    img = np.bincount(lin_in, minlength=cw * ch).astype(np.float32).reshape(ch, cw)
    b = cfg.box_px
    box = cv2.boxFilter(img, -1, (b, b), normalize=False, borderType=cv2.BORDER_CONSTANT)
    mu = float(lin_in.size) * b * b / float(cw * ch)
    thr = max(float(cfg.min_box_events), mu + cfg.noise_sigma * math.sqrt(mu))
    seeds = ((box >= thr - 1e-3) & (img > 0)).astype(np.uint8)
    seeds = cv2.dilate(seeds, np.ones((3, 3), np.uint8))
    n_lab, labels = cv2.connectedComponents(seeds, connectivity=8, ltype=cv2.CV_32S)
    if n_lab <= 1:
        return []
    ev_label = np.zeros(uv.shape[0], np.int64)
    ev_label[inside] = labels.ravel()[lin_in]
    has = np.flatnonzero(ev_label > 0)
    if has.size == 0:
        return []
    order = has[np.argsort(ev_label[has], kind="stable")]
    lab_sorted = ev_label[order]
    starts = np.flatnonzero(np.r_[True, lab_sorted[1:] != lab_sorted[:-1]])
    ends = np.r_[starts[1:], lab_sorted.size]
    sizes = ends - starts
    keep = np.flatnonzero(sizes >= cfg.min_support)
    out: list[Component] = []
    for k in keep:
        members = order[starts[k] : ends[k]]  # time order kept by the stable sort
        mu_, mv_ = ui[members], vi[members]
        x0, x1 = int(mu_.min()), int(mu_.max()) + 1
        y0, y1 = int(mv_.min()), int(mv_.max()) + 1
        extent = max(x1 - x0, y1 - y0)
        if extent > cfg.max_extent_px:
            continue
        out.append(Component(members=members, bbox=(x0, y0, x1, y1), extent_px=extent))
    out.sort(key=lambda c: -c.members.size)
    return out[: cfg.max_candidates]
