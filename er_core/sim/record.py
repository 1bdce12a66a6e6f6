"""Write a synthetic recording: scenario -> scan policy -> world steps -> recording directory.

``eventradar simulate`` calls :func:`simulate`; the recording holds the events, the gimbal
feedback (``poses.csv`` as ``t_us,yaw_rad,pitch_rad``), one label row per object per window,
``meta.yaml``, and, beside them, what reproduces the run: ``scenario.yaml`` (the resolved
config), ``run.yaml`` (command, seed, duration, version).
"""

from __future__ import annotations

import math
import sys
import time
from collections.abc import Iterable
from pathlib import Path

import numpy as np
import yaml

import er_core
from er_core.config import to_mapping
from er_core.io.recording import POSE_YP_DTYPE, RecordingWriter
from er_core.runrecord import run_record
from er_core.sim.config import ScenarioConfig
from er_core.sim.scan import make_scan
from er_core.sim.world import SyntheticWorld


def pose_rows(t_us: np.ndarray, angles_rad: np.ndarray) -> np.ndarray:
    """(n,) POSE_YP_DTYPE rows of feedback samples."""
    rows = np.zeros(t_us.size, POSE_YP_DTYPE)
    rows["t_us"], rows["yaw_rad"], rows["pitch_rad"] = t_us, angles_rad[:, 0], angles_rad[:, 1]
    return rows


def recording_meta(world: SyntheticWorld, seed: int, duration_us: int) -> dict:
    cfg = world.cfg
    return {
        "camera": world.camera.to_dict(),
        "sensor": {
            **to_mapping(cfg.sensor),
            "model": "er_core.sim.sensor.SensorModel",
            "lighting": cfg.lighting,
        },
        "units": {"t": "us", "x": "px", "y": "px", "angles": "rad", "range": "m"},
        "time_origin": {"t0_us": 0, "clock": "simulation start (camera clock)"},
        "source": "synthetic: er_core.sim.SyntheticWorld",
        "scenario": cfg.name,
        "seed": seed,
        "duration_us": duration_us,
        "window_us": cfg.window_us,
        "poses": {"kind": "gimbal feedback", "rate_hz": cfg.gimbal.feedback_hz},
        "labels": {"per": "object per window", "t_us": "window midpoint"},
        "version": er_core.__version__,
    }


def simulate(
    cfg: ScenarioConfig,
    out: str | Path,
    duration_us: int,
    seed: int = 0,
    *,
    events_format: str = "npy",
    command: list[str] | None = None,
    log=print,
    progress: bool = False,
) -> Path:
    """Simulate ``duration_us`` of ``cfg`` driven by its scan policy into recording ``out``;
    ``progress``: a bar over the windows (simulated time) with the time left, on stderr."""
    world = SyntheticWorld(cfg, seed=seed)
    scan = make_scan(cfg.scan)
    n_win = math.ceil(duration_us / cfg.window_us)
    run = run_record(
        command if command is not None else sys.argv,
        config={"scenario": cfg.name},
        seeds=seed,
        duration_us=duration_us,
        windows=n_win,
    )
    extra = {
        "scenario.yaml": yaml.safe_dump(to_mapping(cfg), sort_keys=False),
        "run.yaml": yaml.safe_dump(run, sort_keys=False),
    }
    meta = recording_meta(world, seed, n_win * cfg.window_us)
    t_start = time.perf_counter()
    windows: Iterable = range(n_win)
    if progress:
        from er_core.pipeline import progress_iter

        windows = progress_iter(windows, n_win, unit="win", desc="simulating")
    with RecordingWriter(out, meta, events_format=events_format, extra_files=extra) as w:
        for _ in windows:
            scan(world, world.t_us)
            step = world.step()
            w.append(
                step.events, pose_rows(step.feedback_t_us, step.feedback_rad), step.record.labels
            )
    dt = time.perf_counter() - t_start
    log(
        f"wrote {out}: {w.n_events} events, {w.n_poses} poses, {w.n_labels} labels, "
        f"{n_win} windows of {cfg.window_us} us in {dt:.1f} s"
    )
    return Path(out)
