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

import numba
import numpy as np

from er_core.sage.canvas import canvas_cells
from er_core.sage.clustering import Scratch, cluster_cells
from er_core.sage.config import ProposalConfig


@dataclass(frozen=True)
class Component:
    """One supported cluster in the reference image."""

    members: np.ndarray  # (m,) int64 indices into the proposal events, time order kept
    bbox: tuple[int, int, int, int]  # (x0, y0, x1, y1) [px], x1/y1 exclusive
    extent_px: int


def _trimmed_span(v: np.ndarray, trim: float) -> tuple[int, int]:
    """[lo, hi) pixel span of coordinates without the ``trim`` fraction of outliers on each
    side: background events caught in the support's dilated seed region would otherwise
    grow a few-pixel target's box by pixels (and its IoU below 0.3)."""
    if trim <= 0 or v.size < 20:
        return int(v.min()), int(v.max()) + 1
    # the order statistics of np.quantile(..., method="inverted_cdf"), 5x cheaper
    n = v.size
    k_lo, k_hi = max(0, math.ceil(trim * n) - 1), max(0, math.ceil((1.0 - trim) * n) - 1)
    part = np.partition(v, (k_lo, k_hi))
    return int(part[k_lo]), int(part[k_hi]) + 1


@numba.njit(cache=True, nogil=True)
def _label_events_jit(inside, cell_label, n_lab):  # pragma: no cover
    """Each event's component (0: none) and each component's support, in one pass:
    ``ev_label[inside] = cell_label`` (the labels of the events on the canvas, in order)
    and ``np.bincount(ev_label, minlength=n_lab)``."""
    ev_label = np.empty(inside.shape[0], np.int64)
    support = np.zeros(n_lab, np.int64)
    j = 0
    for i in range(inside.shape[0]):
        lab = 0
        if inside[i]:
            lab = cell_label[j]
            j += 1
        ev_label[i] = lab
        support[lab] += 1
    return ev_label, support


@numba.njit(cache=True, nogil=True)
def _members_jit(ev_label, keep, support):  # pragma: no cover
    """The events of the ``keep`` components grouped by label, ascending, time order kept
    within each (``np.flatnonzero(keep[ev_label])`` stably sorted by label), and where
    each label's run starts: a counting sort, one pass over the events."""
    n_lab = keep.shape[0]
    starts = np.zeros(n_lab + 1, np.int64)
    for lab in range(n_lab):
        starts[lab + 1] = starts[lab] + (support[lab] if keep[lab] else 0)
    order = np.empty(starts[n_lab], np.int64)
    fill = starts[:n_lab].copy()
    for i in range(ev_label.shape[0]):
        lab = ev_label[i]
        if keep[lab]:
            order[fill[lab]] = i
            fill[lab] += 1
    return order, starts


def find_components(
    uv: np.ndarray,
    width: int,
    height: int,
    cfg: ProposalConfig,
    scratch: Scratch | None = None,
) -> list[Component]:
    """Supported clusters of events at reference-image coordinates ``uv`` (2, n).

    Density is measured on a raster of ``cfg.cell_px`` pixel cells (cost scales with the
    canvas / cell_px^2, not with the sensor), over a canvas that is the sensor extended to
    the events' extent (capped at ``max_canvas_px``), so events seen early or late in a sweep
    are kept. Bounding boxes are in pixels, over the members without the ``bbox_trim``
    outlier fraction on each side.
    """
    if uv.shape[1] == 0:
        return []
    canvas = canvas_cells(uv, width, height, cfg.cell_px, cfg.max_canvas_px)
    return components_on_canvas(canvas, cfg, scratch)


def components_on_canvas(canvas, cfg: ProposalConfig, scratch: Scratch | None = None):
    """:func:`find_components` from the integer pixels and raster cells of
    :func:`~er_core.sage.canvas.canvas_cells` (``None``: nothing on the canvas)."""
    if canvas is None:
        return []
    ui, vi, inside, lin_in, (_, _, cw, ch) = canvas
    c = cfg.cell_px
    b = max(1, -(-cfg.box_px // c))
    mu = float(lin_in.size) * b * b / float(cw * ch)
    thr = max(float(cfg.min_box_events), mu + cfg.noise_sigma * math.sqrt(mu))
    # seeds = occupied cells with a dense box, dilated by one cell and 8-connected
    cell_label, n_comp, seed_idx, seed_lab = cluster_cells(lin_in, cw, ch, b, thr, scratch)
    if n_comp == 0:
        return []
    n_lab = n_comp + 1
    ev_label, support = _label_events_jit(inside, cell_label, n_lab)
    # extent of each component's dilated seed region [px]
    rows, cols = np.divmod(seed_idx, cw)
    span = np.zeros((n_lab, 4), np.int64)
    span[:, 0] = span[:, 2] = np.iinfo(np.int64).max
    np.minimum.at(span[:, 0], seed_lab, rows)
    np.maximum.at(span[:, 1], seed_lab, rows)
    np.minimum.at(span[:, 2], seed_lab, cols)
    np.maximum.at(span[:, 3], seed_lab, cols)
    seed_extent = (np.maximum(span[:, 1] - span[:, 0], span[:, 3] - span[:, 2]) + 3) * c
    good = (support >= cfg.min_support) & (seed_extent <= cfg.max_extent_px + 4 * c)
    good[0] = False
    labs = np.flatnonzero(good)
    if labs.size == 0:
        return []
    labs = labs[np.argsort(-support[labs], kind="stable")][: 2 * cfg.max_candidates]
    keep = np.zeros(n_lab, bool)
    keep[labs] = True
    order, starts = _members_jit(ev_label, keep, support)
    out: list[Component] = []
    for lab in labs:
        members = order[starts[lab] : starts[lab] + support[lab]]
        x0, x1 = _trimmed_span(ui[members], cfg.bbox_trim)
        y0, y1 = _trimmed_span(vi[members], cfg.bbox_trim)
        extent = max(x1 - x0, y1 - y0)
        if extent <= cfg.max_extent_px:
            out.append(Component(members=members, bbox=(x0, y0, x1, y1), extent_px=extent))
        if len(out) == cfg.max_candidates:
            break
    return out
