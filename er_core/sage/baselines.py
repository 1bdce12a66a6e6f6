"""Proposal baselines for the paper's proposal-side ablation, behind SceneMemory's interface.

* :class:`FrameProposer` ("frame"): connected components of an adaptive density threshold on
  the window's *accumulated event frame* in raw pixel coordinates: no scene memory, no
  motion compensation (so a sweep smears everything into streaks).
* :class:`TileProposer` ("tile"): fixed 32 x 32 px tiles; a tile is a candidate when its
  event count stands out from the window's tile distribution (a z-score stand-in for the
  paper's per-tile frame classifier); the box is the tile.

Both return :class:`~er_core.sage.Candidate` lists ranked by support, with the bearing of the
support's mean ray at each event's time, so the detector and the metrics treat them exactly
like SAGE's candidates.
"""

from __future__ import annotations

import math

import numpy as np

from er_core.camera import CameraModel
from er_core.events import validate_events
from er_core.pose import PoseTrack, bearing_of, sub_window_us
from er_core.sage.clustering import Scratch
from er_core.sage.config import ProposalConfig, SageConfig
from er_core.sage.memory import Candidate
from er_core.sage.proposal import find_components


class _Stateless:
    """Shared plumbing: window bounds, bearings of supports; nothing is remembered."""

    def __init__(self, camera: CameraModel, config: SageConfig | None = None) -> None:
        self.camera = camera
        self.cfg = config or SageConfig.default()
        self.t_us: int | None = None

    def reset(self) -> None:
        self.t_us = None

    def protect(self, az_rad: float, el_rad: float, radius_rad: float, until_us: int) -> None:
        """No memory, nothing to protect."""

    def _bounds(self, events, poses, t0_us, t1_us) -> tuple[int, int]:
        validate_events(events, self.camera.width, self.camera.height)
        t0 = int(events["t"][0]) if t0_us is None and events.size else int(t0_us or poses.t0_us)
        t1 = int(events["t"][-1]) + 1 if t1_us is None and events.size else int(t1_us or t0 + 1)
        self.t_us = (t0 + t1) // 2
        return t0, t1

    def _candidate(self, events, idx, bbox, poses, t0, t1, extent) -> Candidate:
        cam = self.camera
        ev = events[idx]
        rate = poses.max_rate_rad_s(t0, t1)
        sub = sub_window_us(rate, self.cfg.max_rotation_err_px * cam.ifov_rad, t1 - t0)
        rays = poses.rays_to_world(
            cam.directions_at(ev["x"], ev["y"]).astype(np.float64), ev["t"], sub_us=sub
        )
        ray = rays.sum(axis=0)
        az, el = bearing_of(ray / np.linalg.norm(ray))
        return Candidate(
            bbox=bbox,
            az_rad=float(az),
            el_rad=float(el),
            t_us=self.t_us,
            support=int(idx.size),
            persistence=0.0,
            roi_t_us=ev["t"].copy(),
            event_index=idx,
            extent_px=int(extent),
        )


class FrameProposer(_Stateless):
    """Adaptive connected components on the raw accumulated event frame."""

    def __init__(self, camera: CameraModel, config: SageConfig | None = None) -> None:
        super().__init__(camera, config)
        self._scratch = Scratch()

    def process(self, events, poses: PoseTrack, *, t0_us=None, t1_us=None) -> list[Candidate]:
        t0, t1 = self._bounds(events, poses, t0_us, t1_us)
        if events.size == 0:
            return []
        uv = np.stack([events["x"], events["y"]]).astype(np.float32)
        comps = find_components(
            uv, self.camera.width, self.camera.height, self.cfg.proposal, self._scratch
        )
        return [
            self._candidate(events, c.members, c.bbox, poses, t0, t1, c.extent_px) for c in comps
        ]


class TileProposer(_Stateless):
    """Fixed tiles scored by their event count's z-score within the window."""

    def __init__(
        self,
        camera: CameraModel,
        config: SageConfig | None = None,
        *,
        tile_px: int = 32,
        z_min: float = 4.0,
    ) -> None:
        super().__init__(camera, config)
        self.tile_px = tile_px
        self.z_min = z_min

    def process(self, events, poses: PoseTrack, *, t0_us=None, t1_us=None) -> list[Candidate]:
        t0, t1 = self._bounds(events, poses, t0_us, t1_us)
        if events.size == 0:
            return []
        cam, s = self.camera, self.tile_px
        nx, ny = -(-cam.width // s), -(-cam.height // s)
        tile = (events["y"] // s).astype(np.int64) * nx + events["x"] // s
        counts = np.bincount(tile, minlength=nx * ny)
        mu = counts.mean()
        sd = max(math.sqrt(mu), counts.std(), 1e-9)
        cfg: ProposalConfig = self.cfg.proposal
        good = np.flatnonzero(((counts - mu) / sd >= self.z_min) & (counts >= cfg.min_support))
        good = good[np.argsort(-counts[good], kind="stable")][: cfg.max_candidates]
        order = np.argsort(tile, kind="stable")
        starts = np.searchsorted(tile[order], good)
        out = []
        for k, s0 in zip(good, starts, strict=True):
            idx = np.sort(order[s0 : s0 + counts[k]])
            ty, tx = divmod(int(k), nx)
            bbox = (tx * s, ty * s, min((tx + 1) * s, cam.width), min((ty + 1) * s, cam.height))
            out.append(self._candidate(events, idx, bbox, poses, t0, t1, s))
        return out
