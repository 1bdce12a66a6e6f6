"""The paper's two controlled ablations on the simulated benchmark, and the kite case study.

* **Proposal side**: the full detector (CHG-LISTA verification) behind three proposal
  stages: fixed 32x32 tiles with a density stand-in for the frame classifier, adaptive
  connected components on the raw accumulated event frame, and SAGE's adaptive support.
* **Frequency scoring on a frozen candidate pool**: SAGE's candidates of every window are
  collected once, then scored by event count, FFT peak, compressive sensing (MMV-OMP) and
  CHG-LISTA. Top1.3 = fraction of target-present windows whose best-scored candidate
  overlaps a drone at IoU >= 0.3; AP.3 over the pool.
* **Kite case**: the ROI spectra of a drone and of a kite/bird from ``kite_distractor``.

The benchmark is stepped in memory from seeded scenarios (the recordings' generator, not
their files, lives in the repo): ``BENCHMARK`` lists the scenario, seed and window count.
"""

from __future__ import annotations

from collections.abc import Iterable, Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from er_core.camera import CameraModel
from er_core.detect import DetectionRun, Window, detect_windows, world_windows
from er_core.metrics import average_precision, iou_matrix
from er_core.pipeline import EventRadar, PipelineConfig, progress_iter

BENCHMARK: tuple[tuple[str, int, int], ...] = (
    ("static_windows", 11, 150),
    ("translation", 12, 150),
    ("kite_distractor", 13, 150),
)
"""(scenario, seed, windows of 100 ms) of the simulated ablation benchmark."""
SCORERS = ("count", "fft", "cs", "hsum", "chg", "chg+pool")
PROPOSALS = ("tile", "frame", "adaptive")


@dataclass
class BenchSet:
    """One scenario's windows of the benchmark."""

    name: str
    camera: CameraModel
    windows: list[Window]


def benchmark_windows(
    benchmark: Sequence[tuple[str, int, int]] = BENCHMARK,
    scale: float = 1.0,
    *,
    propeller_gain: float | None = None,
) -> Iterable[BenchSet]:
    """The benchmark's scenarios stepped in memory; ``scale`` shortens them (tests),
    ``propeller_gain`` replaces the scenarios' own (the simulator's uncalibrated yield)."""
    import dataclasses

    from er_core.sim import SyntheticWorld, load_scenario

    for name, seed, n in benchmark:
        cfg = load_scenario(name)
        if propeller_gain is not None:
            cfg = dataclasses.replace(cfg, propeller_gain=propeller_gain)
        world = SyntheticWorld(cfg, seed=seed)
        world.reset(seed=seed)
        yield BenchSet(name, world.camera, list(world_windows(world, max(1, round(n * scale)))))


def _drone_boxes(labels: np.ndarray | None) -> np.ndarray:
    if labels is None or labels.size == 0:
        return np.zeros((0, 4))
    sel = (labels["class"] == "drone") & (labels["visible"] == 1)
    return np.stack([labels[k][sel] for k in ("x0", "y0", "x1", "y1")], axis=1).astype(float)


def merge_runs(runs: Sequence[DetectionRun]) -> DetectionRun:
    """One run over several sets, with window keys kept distinct (labels shifted along)."""
    merged = DetectionRun(threshold=runs[0].threshold)
    offset = 0
    for r in runs:
        merged.detections += r.detections
        merged.t_us += [t + offset for t in r.t_us]
        for lab in r.labels:
            if lab is not None:
                lab = lab.copy()
                lab["t_us"] += offset
            merged.labels.append(lab)
        merged.tracks += r.tracks
        offset = (max(merged.t_us) if merged.t_us else 0) + 10**9
    return merged


def proposal_ablation(
    sets: Sequence[BenchSet], verifier, proposals: Sequence[str] = PROPOSALS
) -> dict[str, dict[str, float]]:
    """Overall metrics of the full detector per proposal stage, over all benchmark sets."""
    out = {}
    for prop in progress_iter(proposals, len(proposals), unit="stage", desc="proposal ablation"):
        runs = []
        for b in sets:
            radar = EventRadar(
                b.camera, PipelineConfig.default().replace(proposal=prop), verifier=verifier
            )
            runs.append(detect_windows(radar, b.windows))
        out[prop] = merge_runs(runs).report(range_bins_m=()).overall
    return out


@dataclass
class CandidatePool:
    """SAGE's candidates of every window, frozen for scoring."""

    roi_t_us: list[np.ndarray]  # one per candidate
    t0_us: np.ndarray  # (c,) window start of each candidate
    window: np.ndarray  # (c,) window index
    iou: np.ndarray  # (c,) best IoU with a drone of its window
    window_has_target: np.ndarray  # (w,) bool
    window_us: int
    az_rad: np.ndarray | None = None  # (c,) candidate bearings (for evidence pooling)
    el_rad: np.ndarray | None = None
    window_set: np.ndarray | None = None  # (w,) benchmark set of each window
    roi_p: list[np.ndarray] | None = None  # one per candidate: its events' polarities


def freeze_pool(sets: Sequence[BenchSet], verifier) -> CandidatePool:
    """SAGE's in-view candidates on every benchmark window, with their best IoU against a
    drone."""
    rois, pols, t0s, widx, ious, has, az, el, wset = [], [], [], [], [], [], [], [], []
    k = 0
    for i, b in enumerate(sets):
        radar = EventRadar(b.camera, verifier=verifier)
        for w in b.windows:
            dets = radar.process(w.events, w.poses, t0_us=w.t0_us, t1_us=w.t1_us)
            gt = _drone_boxes(w.labels)
            has.append(len(gt) > 0)
            wset.append(i)
            for c, d in zip(radar.last_candidates, dets, strict=True):
                if not d.in_view:  # no image-plane box (detect.SELECTIONS)
                    continue
                rois.append(c.roi_t_us)
                pols.append(w.events["p"][c.event_index])
                t0s.append(w.t0_us)
                widx.append(k)
                az.append(c.az_rad)
                el.append(c.el_rad)
                best = iou_matrix(np.array([c.bbox], float), gt).max() if len(gt) else 0.0
                ious.append(best)
            k += 1
    window_us = sets[0].windows[0].t1_us - sets[0].windows[0].t0_us
    return CandidatePool(rois, np.array(t0s, np.int64), np.array(widx, np.int64),
                         np.array(ious, float), np.array(has, bool), window_us,
                         np.array(az, float), np.array(el, float), np.array(wset),
                         pols)  # fmt: skip


def _pooled_confidences(pool: CandidatePool, spectra: np.ndarray, conf: np.ndarray) -> np.ndarray:
    """The detector's pooled confidences (``er_core.evidence``, default integration) of the
    pool's candidates, set by set in window order."""
    from er_core.chg import HarmonicVerifier
    from er_core.evidence import EvidenceMemory, IntegrationConfig

    if pool.az_rad is None or pool.window_set is None:
        raise ValueError("this pool has no candidate bearings: freeze it with freeze_pool")
    mem = EvidenceMemory(HarmonicVerifier.pretrained(), IntegrationConfig.default(), pool.window_us)
    out = conf.copy()
    for wk in range(pool.window_has_target.size):
        if wk and pool.window_set[wk] != pool.window_set[wk - 1]:
            mem.reset()
        sel = np.flatnonzero(pool.window == wk)
        if sel.size:
            t = int(pool.t0_us[sel[0]]) + pool.window_us // 2
            out[sel] = mem.update(t, pool.az_rad[sel], pool.el_rad[sel], spectra[sel], conf[sel])[0]
    return out


def scoring_ablation(
    pool: CandidatePool, scorers: Sequence[str] = SCORERS, batch: int = 1024
) -> dict[str, dict[str, float]]:
    """Top1.3 and AP.3 of each scorer on the frozen pool (``chg+pool``: CHG-LISTA with the
    detector's evidence pooling per bearing, candidates scored in window order)."""
    from er_core.chg import HarmonicVerifier

    out = {}
    n_targets_windows = int(pool.window_has_target.sum())
    for name in scorers:
        v = HarmonicVerifier.pretrained(scorer=name.removesuffix("+pool"))
        conf = np.empty(len(pool.roi_t_us))
        spectra = np.empty((len(pool.roi_t_us), v.config.n_freqs))
        for s in range(0, len(pool.roi_t_us), batch):
            pols = None if pool.roi_p is None else pool.roi_p[s : s + batch]
            res = v.verify_events(pool.roi_t_us[s : s + batch], pool.t0_us[s : s + batch],
                                  pool.window_us, polarities=pols)  # fmt: skip
            conf[s : s + batch] = np.nan_to_num(res.confidence, nan=0.0)
            spectra[s : s + batch] = res.spectrum
        if name.endswith("+pool"):
            conf = _pooled_confidences(pool, spectra, conf)
        top1 = 0
        for wk in np.flatnonzero(pool.window_has_target):
            sel = np.flatnonzero(pool.window == wk)
            if sel.size and pool.iou[sel[np.argmax(conf[sel])]] >= 0.3:
                top1 += 1
        tp = pool.iou >= 0.3
        # one true positive per target window at most: duplicates of a target are FPs
        n_gt = n_targets_windows
        out[name] = {
            "Top1.3": top1 / max(n_targets_windows, 1),
            "AP.3": average_precision(conf, _first_hits(conf, tp, pool.window), n_gt),
            "candidates": float(len(conf)),
        }
    return out


def _first_hits(conf: np.ndarray, tp: np.ndarray, window: np.ndarray) -> np.ndarray:
    """True positives with duplicates per window demoted (the highest score keeps it)."""
    out = np.zeros(tp.size, bool)
    seen: set[int] = set()
    for i in np.argsort(-conf, kind="stable"):
        if tp[i] and int(window[i]) not in seen:
            out[i] = True
            seen.add(int(window[i]))
    return out


def kite_case(bench: BenchSet, verifier, path: Path, log=print) -> dict[str, float]:
    """Plot the ROI spectrum of the median drone, kite and bird candidate of a
    ``kite_distractor`` run; returns their median confidences, per window and pooled over
    the bearing's windows (the detector's, ``er_core.evidence``). Without any such
    candidate no figure is written (``log`` says so)."""
    radar = EventRadar(bench.camera, verifier=verifier)
    by_class: dict[str, list] = {"drone": [], "kite": [], "bird": []}
    for w in bench.windows:
        dets = radar.process(w.events, w.poses, t0_us=w.t0_us, t1_us=w.t1_us)
        if w.labels is None or not radar.last_candidates:
            continue
        vis = w.labels[w.labels["visible"] == 1]
        for c, d in zip(radar.last_candidates, dets, strict=True):
            boxes = np.stack([vis[k] for k in ("x0", "y0", "x1", "y1")], 1).astype(float)
            if not len(boxes):
                continue
            iou = iou_matrix(np.array([c.bbox], float), boxes)[0]
            j = int(np.argmax(iou))
            cls = str(vis["class"][j])
            if iou[j] >= 0.1 and cls in by_class:
                res = verifier.verify_events([c.roi_t_us], w.t0_us, w.t1_us - w.t0_us)
                by_class[cls].append((float(res.confidence[0]), res.spectrum[0], res.freqs_hz,
                                      d.confidence))  # fmt: skip
    if not any(by_class.values()):
        log(f"kite case: no drone, kite or bird candidate in {len(bench.windows)} windows; "
            f"{path.name} not written (a larger --scale has some)")  # fmt: skip
        return {f"{cls}_n": 0.0 for cls in by_class}
    return _plot_kite_case(by_class, path)


def _plot_kite_case(by_class: dict[str, list], path: Path) -> dict[str, float]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (ax, ax2) = plt.subplots(1, 2, figsize=(10, 3.4), sharex=True)
    summary = {}
    for cls, color in (("drone", "#cc0000"), ("kite", "#3465a4"), ("bird", "#4e9a06")):
        items = by_class[cls]
        summary[f"{cls}_n"] = float(len(items))
        if not items:
            continue
        confs = np.array([i[0] for i in items])
        pooled = float(np.median([i[3] for i in items]))
        summary[f"{cls}_median_confidence"] = float(np.median(confs))
        summary[f"{cls}_median_pooled_confidence"] = pooled
        best = items[int(np.argsort(confs)[len(confs) // 2])]  # the median example
        ax.plot(best[2], best[1] / max(best[1].max(), 1e-9), color=color, lw=1,
                label=f"{cls} (median conf {np.median(confs):.1f}, n={len(items)})")  # fmt: skip
        mean = np.mean([i[1] for i in items], axis=0)
        ax2.plot(best[2], mean / max(float(np.median(mean)), 1e-9), color=color, lw=1,
                 label=f"{cls} (median pooled conf {pooled:.1f})")  # fmt: skip
    ax.set_title("one window (the median candidate)")
    ax.set_ylabel("group spectrum r (/ max)")
    ax2.set_title("mean over the class's candidates")
    ax2.set_ylabel("mean r (/ median)")
    for a in (ax, ax2):
        a.set_xlabel("candidate fundamental [Hz]")
        if a.lines:
            a.legend(fontsize=7)
    fig.suptitle("kite case: ROI harmonic evidence, drone vs distractors", fontsize=10)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return summary


def kite_summary(kite: dict[str, float]) -> str:
    """One line per class of :func:`kite_case`'s result: candidates and median confidences."""
    lines = []
    for cls in ("drone", "kite", "bird"):
        n = int(kite.get(f"{cls}_n", 0))
        if not n:
            lines.append(f"  {cls:<6} no candidate")
            continue
        single = kite[f"{cls}_median_confidence"]
        pooled = kite[f"{cls}_median_pooled_confidence"]
        lines.append(f"  {cls:<6} {n:>4} candidates, median confidence {single:.2f} | {pooled:.2f}")
    return "\n".join(lines)


def markdown_table(rows: dict[str, dict[str, float]], columns: Sequence[str]) -> str:
    head = "| | " + " | ".join(columns) + " |\n|" + "---|" * (len(columns) + 1)
    body = [
        f"| {name} | " + " | ".join(f"{m.get(c, float('nan')):.3f}" for c in columns) + " |"
        for name, m in rows.items()
    ]
    return "\n".join([head, *body])


def run_ablations(
    out: Path, *, scale: float = 1.0, propeller_gain: float | None = None, log=print
) -> dict:
    """Both ablations and the kite case; writes Markdown tables and the figure under out
    (``propeller_gain``: see :func:`benchmark_windows`)."""
    from er_core.chg import HarmonicVerifier

    out.mkdir(parents=True, exist_ok=True)
    verifier = HarmonicVerifier.pretrained()
    windows = benchmark_windows(scale=scale, propeller_gain=propeller_gain)
    bar = progress_iter(windows, len(BENCHMARK), unit="scenario", desc="simulating the benchmark")
    sets = list(bar)
    log("benchmark: " + ", ".join(f"{b.name} ({len(b.windows)} windows)" for b in sets))
    prop = proposal_ablation(sets, verifier)
    t1 = markdown_table(prop, ("P.3", "R.3", "F1.3", "mAP.3", "FP/win.3", "CHR"))
    pool = freeze_pool(sets, verifier)
    score = scoring_ablation(pool)
    t2 = markdown_table(score, ("Top1.3", "AP.3", "candidates"))
    kite_set = next(b for b in sets if b.name == "kite_distractor")
    kite = kite_case(kite_set, verifier, out / "kite_case.png", log=log)
    (out / "proposal_ablation.md").write_text(t1 + "\n")
    (out / "scoring_ablation.md").write_text(
        t2 + "\n\npaper (frozen pool, Top1.3): chg 0.928, cs 0.856, fft 0.630, count 0.088\n"
        "chg+pool: CHG-LISTA with the detector's evidence pooling per bearing "
        "(er_core.evidence; not in the paper)\n"
    )
    log("proposal-side ablation (full detector, CHG-LISTA):\n" + t1)
    log("\nscoring ablation (frozen SAGE candidate pool):\n" + t2)
    log("\nkite case (median confidence per window | pooled, er_core.evidence):\n"
        + kite_summary(kite))  # fmt: skip
    return {"proposal": prop, "scoring": score, "kite": kite}
