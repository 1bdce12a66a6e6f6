"""SAGE under compact static clutter (issue 19): point-like static features that fire only
while the camera turns become background within three passes, whatever the scan pattern,
while a hovering drone stays the top candidate.

Hand-built scenes (``scenes.scan_scene``): 80 one-pixel features over the scanned band,
each firing ~1,000 events per 100 ms window of a 40 deg/s sweep, and a hovering drone (a 230 Hz
blade-pass train plus its silhouette while the camera turns) that appears at 3.5 s, after
the background has been swept several times.
"""

import functools
import math

import numpy as np
import pytest
from scenes import random_slew_yaw, scan_scene, step_raster_yaw, triangle_yaw

from er_core.events import iter_windows
from er_core.sage import SageConfig, SceneMemory

WINDOW_US = 100_000
APPEARS_S = 3.5
PATTERNS = {
    # the case measured from outside: 40 deg/s sweeps of 100 ms between 300 ms dwells
    "short_sweeps": step_raster_yaw(8.0, 4.0, 40.0, 0.3),
    "continuous": lambda t: triangle_yaw(t, math.radians(8.0), math.radians(40.0)),
    "random_slews": random_slew_yaw(8.0, 40.0, (0.1, 0.6), seed=5),
}


@functools.cache
def scene_of(pattern):
    return scan_scene(
        PATTERNS[pattern], 6.0, seed=4, n_edges=0, n_points=80, point_span_deg=12.0,
        target_az_deg=1.0, target_el_deg=2.5, target_rate_deg_s=0.0, target_blade_hz=230.0,
        target_t0_s=APPEARS_S, noise_hz_px=0.1, point_events_per_px=2.5,
    )  # fmt: skip


def play(sc, yaw, ring):
    """Per pass of each feature (a run of moving windows with it in view): whether it was
    proposed; and the drone's rank among the candidates of each window it is in view: still
    windows, and moving ones after its first still window (before that it fired on every
    pass and never while still: the memory cannot tell it from a static feature)."""
    cfg = SageConfig.default()
    mem = SceneMemory(sc.camera, cfg.replace(persistence=cfg.persistence.replace(ring=ring)))
    half = 0.5 * sc.camera.hfov_rad - math.radians(0.3)
    passes = np.zeros(sc.point_az_rad.size, int)
    in_pass = np.zeros(passes.size, bool)
    proposed_at = []  # (pass number, proposed) per feature and moving window
    ranks = {"moving": [], "still": []}
    for t0, ev in iter_windows(sc.events, WINDOW_US, t0_us=0, t1_us=sc.duration_us):
        cands = mem.process(ev, sc.poses.slice(t0, t0 + WINDOW_US), t0_us=t0,
                            t1_us=t0 + WINDOW_US)  # fmt: skip
        yaw_w = yaw(np.linspace(t0, t0 + WINDOW_US, 11) * 1e-6)
        moving = np.abs(np.diff(yaw_w)).max() > math.radians(1.0) * 0.01
        az = np.array([c.az_rad for c in cands])
        el = np.array([c.el_rad for c in cands])
        taz, tel = sc.target_bearing(t0)
        if t0 >= APPEARS_S * 1e6 and np.abs(taz - yaw_w).max() < half:
            d = np.hypot((az - taz) * math.cos(tel), el - tel)
            hit = np.flatnonzero(d < math.radians(0.1))
            # in a sweep, the drone is told from static clutter once it fired in a dwell
            if not moving or ranks["still"]:
                ranks["moving" if moving else "still"].append(int(hit[0]) + 1 if hit.size else 99)
        if not moving:
            in_pass[:] = False
            continue
        view = np.abs(sc.point_az_rad[:, None] - yaw_w[None]).max(axis=1) < half
        passes[view & ~in_pass] += 1
        in_pass = view
        if cands:
            d = np.hypot(az[None] - sc.point_az_rad[:, None], el[None] - sc.point_el_rad[:, None])
            prop = (d < math.radians(0.05)).any(axis=1)
        else:
            prop = np.zeros(passes.size, bool)
        proposed_at += list(zip(passes[view], prop[view], strict=True))
    return np.array(proposed_at), ranks


@pytest.fixture(scope="module", params=list(PATTERNS))
def observed_run(request):
    return request.param, play(scene_of(request.param), PATTERNS[request.param], "observed")


def test_compact_features_are_background_after_three_passes(observed_run):
    pattern, (proposed_at, _) = observed_run
    late = proposed_at[proposed_at[:, 0] >= 4]
    assert late.shape[0] > 100, f"{pattern}: too few feature passes to judge"
    assert late[:, 1].mean() <= 0.02, f"{pattern}: {late[:, 1].mean():.3f} proposed after 3 passes"


def test_hovering_drone_stays_on_top(observed_run):
    pattern, (_, ranks) = observed_run
    if pattern == "continuous":  # no dwells: a drone that fires on every pass is static to
        return  # the memory alone (the tracker's protection keeps a confirmed one out)
    assert ranks["still"] and all(r == 1 for r in ranks["still"]), ranks["still"]
    assert ranks["moving"] and all(r <= 3 for r in ranks["moving"]), ranks["moving"]


def test_time_ring_does_not_absorb_short_sweeps():
    """The v0 memory (ring over time bins): with 300 ms dwells the 32-bin ring never holds
    the previous pass, so the features are proposed on every pass (the outside finding)."""
    proposed_at, _ = play(scene_of("short_sweeps"), PATTERNS["short_sweeps"], "time")
    assert proposed_at[proposed_at[:, 0] >= 4, 1].mean() > 0.2
