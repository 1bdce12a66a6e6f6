"""Helpers of the env tests: hand-built configs and a rollout comparer."""

from __future__ import annotations

import dataclasses
import math

import numpy as np

from er_core.sim.config import load_scenario
from er_env.config import EnvConfig, load_env_config


def one_drone_config(range_m: float = 400.0, binning: int = 0) -> tuple[EnvConfig, object]:
    """The ``scan`` task on the default site with one M30T hovering at az 2 deg,
    ``range_m``, 45 m up, no intruders, continuous absolute actions."""
    cfg = load_env_config("scan")
    task = dataclasses.replace(
        cfg.task,
        perimeter_m=100.0,
        intruders=dataclasses.replace(cfg.task.intruders, count=0),
    )
    cfg = dataclasses.replace(
        cfg,
        task=task,
        backend=dataclasses.replace(cfg.backend, binning=binning),
        action=dataclasses.replace(cfg.action, type="continuous"),
    )
    sc = load_scenario("default")
    sc = dataclasses.replace(sc, targets=(dataclasses.replace(sc.targets[0], range_m=range_m),))
    return cfg, sc


def drone_bearing(range_m: float = 400.0) -> tuple[float, float]:
    return math.radians(2.0), math.asin(45.0 / range_m)


def absolute_action(env, yaw_rad: float, pitch_rad: float) -> np.ndarray:
    """The continuous absolute action that points the camera at (yaw, pitch)."""
    (a0, a1), (e0, e1) = env.action.p.az, env.action.p.el
    return np.array(
        [(2 * yaw_rad - a0 - a1) / (a1 - a0), (2 * pitch_rad - e0 - e1) / (e1 - e0)], np.float32
    )


def same(a, b, path: str = "") -> None:
    """Exact equality of nested obs / info structures (NaN equal to NaN)."""
    assert type(a) is type(b), f"{path}: {type(a)} != {type(b)}"
    if isinstance(a, dict):
        assert a.keys() == b.keys(), f"{path}: keys {a.keys()} != {b.keys()}"
        for k in a:
            same(a[k], b[k], f"{path}.{k}")
    elif isinstance(a, list | tuple):
        assert len(a) == len(b), f"{path}: lengths"
        for i, (x, y) in enumerate(zip(a, b, strict=True)):
            same(x, y, f"{path}[{i}]")
    elif isinstance(a, np.ndarray):
        assert a.dtype == b.dtype and a.shape == b.shape, f"{path}: {a.dtype}{a.shape}"
        np.testing.assert_array_equal(a, b, err_msg=path)
    elif isinstance(a, float) and math.isnan(a):
        assert math.isnan(b), path
    else:
        assert a == b, f"{path}: {a!r} != {b!r}"
