"""The lens, measured: what the focal length buys and costs, one row per lens.

Per focal length of the EVK4 HD (1280x720, 4.86 um pixels) this prints

* the field of view, HFOV x VFOV [deg];
* the drones' pixel footprint at 700 / 1000 / 1500 m, closed form: span [px] =
  ``span_m / range_m / IFOV`` with IFOV = pixel pitch / focal (``DRONE_MODELS`` spans: M30T
  class 0.90 m, Mavic 3 class 0.38 m; before the optical blur, sigma 0.6 px);
* the propeller events per 100 ms window, measured: each drone class hovers at those
  ranges in a stare (no camera motion), and the simulator's per-source record
  (``WindowRecord.object_events``: pulse-train events generated, before the dead time) is
  averaged over the windows;
* the detector (SAGE -> CHG-LISTA, shipped weights, the default pipeline: the verifier's
  threshold, evidence pooled over 16 windows) on ``static_windows`` simulated through that
  lens: P/R/F1 at IoU 0.3 at the deployed threshold and mAP.3, in two scan layouts:
  ``rows`` (the benchmark's drones 2.6-3.3 deg up; the raster row is the benchmark's 1.5 deg
  or the lowest one that keeps every drone 0.15 deg inside the top edge, so the horizon
  and the site's structure stay in the frame as far as the lens allows) and ``low`` (the
  same drones brought down to 1.0 deg elevation and the row at 0.6 deg, so every lens sees
  them with the horizon, buildings and trees in the frame: the clutter held comparable);
* the revisit time of the env's field of regard (``er_env/configs/scan.yaml``, ``field``)
  by a boustrophedon of FOV tiles: ``T = N_az N_el t_dwell + sum of the moves' slew
  times`` over the env's own tiles (``er_env.actions.tile_centres``: the fewest FOV-wide
  tiles covering each axis, evenly overlapped; its ``Discrete(N_az N_el)`` action space),
  the dwell of ``scan_site``'s raster (300 ms), the return to the first tile included,
  and each move's slew time measured on the
  simulator's gimbal model (``er_core.sim.gimbal``: 180 deg/s, 720 deg/s^2, 25 Hz
  settling) until the joint stays within a quarter pixel of its target.

SAGE's fine cell ``sage.grid.cell_deg`` is 0.03 deg, 3.2 px of the 30 mm lens. By default
it is scaled with the IFOV (``--cell scaled``: 3.2 px at every lens), because the memory's
other scales are in pixels (the pose-error bound, the protection disc, the proposal
raster): an unscaled cell is 10.7 x 10.7 px at 100 mm, so a static feature that becomes
background takes that whole square with it. ``--cell fixed`` keeps 0.03 deg; on
``static_windows`` (drones against the sky) the two agree within 0.006 in F1.3 and mAP.3
(December 2026, seeds 1-2).

    OMP_NUM_THREADS=1 python bench/lens_table.py [--focals 30,50,75,100] [--windows 200]
        [--seeds 1,2] [--layouts rows,low] [--cell scaled|fixed] [--quick]

The full run takes 4-5 minutes of wall time on a shared 2-core machine (about 3 of
CPU); ``--quick`` runs 80 windows per lens, layout and seed and 10 stare windows.
The table and what it decided: ``docs/lens.md``.
"""

from __future__ import annotations

import os

for _v in ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS"):
    os.environ.setdefault(_v, "1")

import argparse  # noqa: E402
import dataclasses  # noqa: E402
import math  # noqa: E402
import time  # noqa: E402

import numpy as np  # noqa: E402
import torch  # noqa: E402
from yield_sensitivity import drone_signal  # noqa: E402  (bench/ is the script's path)

from er_core.camera import CameraModel  # noqa: E402
from er_core.config import load_yaml, packaged  # noqa: E402
from er_core.detect import PAPER_ROW, detect_windows, world_windows  # noqa: E402
from er_core.pipeline import EventRadar, PipelineConfig  # noqa: E402
from er_core.sage.config import SageConfig  # noqa: E402
from er_core.sim import SyntheticWorld, load_scenario  # noqa: E402
from er_core.sim.config import ScenarioConfig, TargetConfig  # noqa: E402
from er_core.sim.gimbal import GimbalModel  # noqa: E402
from er_core.sim.movers import DRONE_MODELS  # noqa: E402
from er_env.actions import tile_centres  # noqa: E402

RANGES_M = (700.0, 1000.0, 1500.0)
MODELS = ("m30t", "mavic3")
TOP_MARGIN_DEG = 0.15  # a drone this far inside the frame's top edge (the "rows" layout)
LOW_DRONE_EL_DEG, LOW_ROW_EL_DEG = 1.0, 0.6  # the "low" layout
STARE_EL_DEG = 2.0  # the stare of the propeller-event measurement [deg]
SETTLE_PX = 0.25  # a slew ends when the joint stays this close to its target [px]


def with_lens(cfg: ScenarioConfig, focal_mm: float, **changes) -> ScenarioConfig:
    """``cfg`` seen through ``focal_mm`` (and any other top-level field replaced)."""
    return dataclasses.replace(
        cfg, camera=dataclasses.replace(cfg.camera, focal_mm=focal_mm), **changes
    )


def footprint_px(model: str, range_m: float, camera: CameraModel) -> float:
    """Tip-to-tip span of a drone class at ``range_m`` [px], before the blur."""
    return DRONE_MODELS[model].span_m / range_m / camera.ifov_rad


def propeller_events(focal_mm: float, n_windows: int, seed: int) -> dict[tuple[str, float], float]:
    """Mean propeller (pulse-train) events per window of each (class, range), measured in a
    stare: all six drones hover in one frame, 0.5 deg apart in azimuth."""
    base = load_scenario("default")
    el = math.radians(STARE_EL_DEG)
    keys = [(m, r) for m in MODELS for r in RANGES_M]
    azs = 0.5 * (np.arange(len(keys)) - 0.5 * (len(keys) - 1))
    targets = tuple(
        TargetConfig(model=m, state="hover", az_deg=float(a), range_m=r, alt_m=r * math.sin(el))
        for (m, r), a in zip(keys, azs, strict=True)
    )
    gimbal = dataclasses.replace(base.gimbal, initial_yaw_deg=0.0, initial_pitch_deg=STARE_EL_DEG)
    scan = dataclasses.replace(base.scan, pattern="stare", az_range_deg=(0.0, 0.0),
                               el_deg=(STARE_EL_DEG,))  # fmt: skip
    cfg = with_lens(base, focal_mm, targets=targets, gimbal=gimbal, scan=scan)
    world = SyntheticWorld(cfg, seed=seed)
    counts = np.zeros((n_windows, len(keys)))
    for i in range(n_windows):
        step = world.step()
        if not step.record.labels["visible"][: len(keys)].all():
            raise RuntimeError(f"{focal_mm} mm: a drone of the stare is out of view")
        counts[i] = [step.record.object_events[k][1] for k in range(len(keys))]
    return {k: float(v) for k, v in zip(keys, counts.mean(axis=0), strict=True)}


def benchmark_scenario(focal_mm: float, layout: str) -> tuple[ScenarioConfig, float]:
    """``static_windows`` through ``focal_mm`` in a scan ``layout`` (module docstring), and
    the raster row's elevation [deg]."""
    base = load_scenario("static_windows")
    half_vfov = math.degrees(CameraModel.evk4(focal_mm).vfov_rad) / 2
    targets = base.targets
    if layout == "low":
        s = math.sin(math.radians(LOW_DRONE_EL_DEG))
        targets = tuple(dataclasses.replace(t, alt_m=t.range_m * s) for t in targets)
        row = LOW_ROW_EL_DEG
    elif layout == "rows":
        top = max(math.degrees(math.asin(t.alt_m / t.range_m)) for t in targets)
        row = max(base.scan.el_deg[0], top + TOP_MARGIN_DEG - half_vfov)
    else:
        raise ValueError(f"{layout=} must be one of rows, low")
    scan = dataclasses.replace(base.scan, el_deg=(round(row, 3),))
    gimbal = dataclasses.replace(base.gimbal, initial_pitch_deg=round(row, 3))
    return with_lens(base, focal_mm, targets=targets, scan=scan, gimbal=gimbal), row


def sage_for(focal_mm: float, cell: str) -> SageConfig:
    """SAGE's defaults, the fine cell scaled with the IFOV (``scaled``) or not (``fixed``)."""
    sage = SageConfig.default()
    if cell == "fixed":
        return sage
    if cell != "scaled":
        raise ValueError(f"{cell=} must be scaled or fixed")
    ref = load_scenario("default").camera.focal_mm  # the lens cell_deg was set for
    return sage.replace(grid=sage.grid.replace(cell_deg=sage.grid.cell_deg * ref / focal_mm))


def detector_row(focal_mm: float, layout: str, n_windows: int, seeds, cell: str) -> dict:
    """The detector's overall metrics on ``static_windows`` through ``focal_mm``, averaged
    over ``seeds`` (``F1.3 seeds``: each seed's F1.3)."""
    cfg, row = benchmark_scenario(focal_mm, layout)
    t = time.perf_counter()
    per_seed = []
    for seed in seeds:
        world = SyntheticWorld(cfg, seed=seed)
        windows = list(world_windows(world, n_windows))
        radar = EventRadar(world.camera, PipelineConfig.default(), sage=sage_for(focal_mm, cell))
        run = detect_windows(radar, windows)
        m = dict(run.report(range_bins_m=()).overall)
        m["proposal R.3"] = run.report(range_bins_m=(), select="all").overall["R.3"]
        m["drone_ev"] = drone_signal(run)
        m["events/win"] = float(np.mean([w.events.size for w in windows]))
        per_seed.append(m)
    out = {k: float(np.mean([m[k] for m in per_seed])) for k in per_seed[0]}
    out["F1.3 seeds"] = [m["F1.3"] for m in per_seed]
    out["row_deg"], out["threshold"] = row, run.threshold
    out["seconds"] = time.perf_counter() - t
    return out


def slew_s(gimbal: GimbalModel, step_rad: float, tol_rad: float) -> float:
    """Time for one axis of the gimbal model to move ``step_rad`` from rest and stay
    within ``tol_rad`` of the target [s]."""
    if step_rad <= 0:
        return 0.0
    gimbal.reset(0.0, 0.0)
    gimbal.command(step_rad, 0.0)
    n = int(2.0 * gimbal.cfg.feedback_hz)  # 2 s: any step within the field settles
    err = np.abs(gimbal.advance(n)[:, 0] - step_rad)
    late = np.flatnonzero(err > tol_rad)
    if late.size and late[-1] == n:
        raise RuntimeError(f"a {math.degrees(step_rad):.1f} deg slew did not settle in 2 s")
    return (late[-1] + 1 if late.size else 0) / gimbal.cfg.feedback_hz


def revisit_s(camera: CameraModel, field: dict, dwell_s: float, gimbal: GimbalModel) -> dict:
    """The env's FOV tiles of ``field``, and the time a boustrophedon over them takes, the
    return to the first tile included."""
    fovs = (camera.hfov_rad, camera.vfov_rad)
    az, el = (tile_centres(*np.radians(field[k]), f)
              for k, f in zip(("az_deg", "el_deg"), fovs, strict=True))  # fmt: skip
    tiles = [(a, e) for r, e in enumerate(el) for a in (az if r % 2 == 0 else az[::-1])]
    tol = SETTLE_PX * camera.ifov_rad
    moves = zip(tiles, tiles[1:] + tiles[:1], strict=True)
    slews = [max(slew_s(gimbal, abs(b[i] - c[i]), tol) for i in (0, 1)) for c, b in moves]
    step = slew_s(gimbal, abs(az[1] - az[0]), tol) if az.size > 1 else 0.0
    return {"n_az": az.size, "n_el": el.size, "step_slew_s": step,
            "T_s": len(tiles) * dwell_s + float(np.sum(slews))}  # fmt: skip


def optics_table(focals, stare, scans) -> list[str]:
    rs = "/".join(f"{r:g}" for r in RANGES_M)
    head = ["focal [mm]", "HFOV x VFOV [deg]", "IFOV [mrad]"]
    head += [f"{m} span [px] at {rs} m" for m in MODELS]
    head += [f"{m} propeller ev/win at {rs} m" for m in MODELS]
    head += ["tiles (az x el)", "slew per az step [s]", "revisit T [s]"]
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for f in focals:
        cam = CameraModel.evk4(f)
        cells = [f"{f:g}", f"{math.degrees(cam.hfov_rad):.2f} x {math.degrees(cam.vfov_rad):.2f}",
                 f"{cam.ifov_rad * 1e3:.4f}"]  # fmt: skip
        cells += [" / ".join(f"{footprint_px(m, r, cam):.1f}" for r in RANGES_M) for m in MODELS]
        cells += [" / ".join(f"{stare[f][(m, r)]:.0f}" for r in RANGES_M) for m in MODELS]
        s = scans[f]
        cells += [f"{s['n_az']} x {s['n_el']} = {s['n_az'] * s['n_el']}",
                  f"{s['step_slew_s']:.3f}", f"{s['T_s']:.1f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    return lines


DET_COLUMNS = ("P.3", "R.3", "F1.3", "mAP.3", "R.5", "FP/win.3", "CHR", "CErr")


def detector_table(rows: dict) -> list[str]:
    head = ["focal [mm]", "layout", "row el [deg]", "events/win", "drone ev/win",
            "proposal R.3", *DET_COLUMNS, "F1.3 per seed", "wall [s]"]  # fmt: skip
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (f, layout), m in rows.items():
        cells = [f"{f:g}", layout, f"{m['row_deg']:.2f}", f"{m['events/win']:.0f}",
                 f"{m['drone_ev']:.0f}", f"{m['proposal R.3']:.3f}",
                 *(f"{m[c]:.3f}" for c in DET_COLUMNS),
                 " / ".join(f"{v:.3f}" for v in m["F1.3 seeds"]),
                 f"{m['seconds']:.0f}"]  # fmt: skip
        lines.append("| " + " | ".join(cells) + " |")
    paper = " | ".join(f"{PAPER_ROW[c]:.3f}" for c in DET_COLUMNS)
    lines.append(f"| paper (field data) | | | | | | {paper} | | |")
    return lines


def main() -> None:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--focals", default="30,50,75,100", help="focal lengths [mm]")
    ap.add_argument("--windows", type=int, default=200, help="static_windows windows per run")
    ap.add_argument("--stare-windows", type=int, default=20)
    ap.add_argument("--seeds", default="1,2", help="static_windows seeds (the stare: the first)")
    ap.add_argument("--layouts", default="rows,low")
    ap.add_argument("--cell", default="scaled", choices=("scaled", "fixed"))
    ap.add_argument("--quick", action="store_true", help="80 windows, 10 stare windows")
    args = ap.parse_args()
    if args.quick:
        args.windows, args.stare_windows = 80, 10
    torch.set_num_threads(1)
    focals = [float(f) for f in args.focals.split(",")]
    seeds = [int(s) for s in args.seeds.split(",")]
    layouts = args.layouts.split(",")
    field = load_yaml(packaged("er_env", "configs", "scan.yaml"))["field"]
    site = load_scenario("scan_site")
    dwell_s = site.scan.dwell_ms * 1e-3
    gimbal = GimbalModel(site.gimbal, np.random.default_rng(0))
    stare = {f: propeller_events(f, args.stare_windows, seeds[0]) for f in focals}
    scans = {f: revisit_s(CameraModel.evk4(f), field, dwell_s, gimbal) for f in focals}
    rows = {(f, lay): detector_row(f, lay, args.windows, seeds, args.cell)
            for f in focals for lay in layouts}  # fmt: skip
    thr = next(iter(rows.values()))["threshold"]
    g = site.gimbal
    print(f"EVK4 HD 1280x720, 4.86 um pixels; spans before the blur (sigma "
          f"{site.sensor.psf_sigma_px} px); propeller events: stare at {STARE_EL_DEG} deg, "
          f"{args.stare_windows} windows of 100 ms, seed {seeds[0]}, pulse-train events "
          f"generated before the dead time\nrevisit of the env's field az {field['az_deg']} x "
          f"el {field['el_deg']} deg: T = N_az N_el x {dwell_s * 1e3:.0f} ms dwell (scan_site "
          f"raster) + sum of the boustrophedon's slews (return included), each measured on "
          f"the gimbal model ({g.max_rate_deg_s:g} deg/s, {g.max_accel_deg_s2:g} deg/s^2, "
          f"{g.settle_hz:g} Hz settling) to within {SETTLE_PX} px\n")  # fmt: skip
    print("\n".join(optics_table(focals, stare, scans)))
    print(f"\nstatic_windows through each lens, seeds {args.seeds} (metrics: their mean), "
          f"{args.windows} windows of 100 ms each; detector: default pipeline (SAGE -> "
          f"CHG-LISTA shipped weights, threshold "
          f"{thr:.3f}, evidence pooled over 16 windows), sage.grid.cell_deg {args.cell} "
          f"(0.03 deg at 30 mm); layouts: rows = the benchmark's drones, row raised only as "
          f"far as the lens needs; low = drones at {LOW_DRONE_EL_DEG} deg, row at "
          f"{LOW_ROW_EL_DEG} deg, horizon and structure in every frame\n")  # fmt: skip
    print("\n".join(detector_table(rows)))


if __name__ == "__main__":
    main()
