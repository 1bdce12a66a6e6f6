"""Running the detector over recordings or simulated episodes, and reporting the paper's table.

>>> run = detect_windows(radar, recording_windows(read_recording("rec/")))
>>> report = run.report()                       # er_core.metrics.DetectionReport
>>> print(paper_table(report))

Scoring rule (the paper's Section 7.1 protocol): every verified candidate is a scored
prediction for AP/mAP (ranked by CHG-LISTA confidence); P, R, F1, CHR, FN, FP/win, CErr and
NCE use the *accepted* detections (confidence at or above the verifier's threshold). Targets
are the visible ``drone`` labels of each window; labels of other classes (birds, kites,
aircraft) are not targets, so accepted detections on them count as false positives.
"""

from __future__ import annotations

import csv
import math
import time
from collections.abc import Iterable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from er_core.io.labels import LABELS_DTYPE
from er_core.metrics import (
    DetectionReport,
    WindowDetections,
    detection_metrics,
    evaluate,
    iou_matrix,
)
from er_core.pipeline import Detection, EventRadar, Track
from er_core.pose import PoseTrack

PAPER_ROW = {
    "P.3": 0.911, "R.3": 0.991, "F1.3": 0.949, "mAP.3": 0.990, "R.5": 0.876,
    "CHR": 1.000, "FN.3": 0.009, "FP/win.3": 0.098, "CErr": 2.24,
}  # fmt: skip
"""EventRadar on the paper's field data (its Table of overall detection results)."""
TABLE_COLUMNS = ("P.3", "R.3", "F1.3", "mAP.3", "R.5", "CHR", "FN.3", "FP/win.3", "CErr", "NCE")


SELECTIONS = {
    "all": lambda d: d.in_view,
    "accepted": lambda d: d.in_view and d.accepted,
    "confirmed": lambda d: d.in_view and d.accepted and d.confirmed,
}
"""Which detections of a window count as the detector's output (``DetectionRun.report``).
Image-plane metrics score in-view detections only (box centre inside the image at the
window's reference time, the simulator labels' visibility rule): a target a slew carried out of
the image is labelled invisible, and a detection of it has no box to score."""


@dataclass
class Window:
    """One decision window of input."""

    t0_us: int
    t1_us: int
    events: np.ndarray  # (n,) EVENTS_DTYPE
    poses: PoseTrack  # covering [t0_us, t1_us]
    labels: np.ndarray | None  # ground-truth rows of this window (or None)


def recording_windows(rec, window_us: int = 100_000) -> Iterator[Window]:
    """Windows of a :class:`~er_core.io.recording.Recording`, aligned to its pose track."""
    from er_core.events import iter_windows

    t0 = rec.poses.t0_us
    labels = rec.labels
    by_t: dict[int, np.ndarray] = {}
    if labels is not None and labels.size:
        order = np.argsort(labels["t_us"], kind="stable")
        lab = labels[order]
        keys, starts = np.unique(lab["t_us"], return_index=True)
        ends = np.r_[starts[1:], lab.size]
        by_t = {int(k): lab[s:e] for k, s, e in zip(keys, starts, ends, strict=True)}
    for w0, ev in iter_windows(rec.events, window_us, t0_us=t0, t1_us=rec.poses.t1_us):
        w1 = w0 + window_us
        lab = by_t.get((w0 + w1) // 2)
        if lab is None and labels is not None:
            sel = (labels["t_us"] >= w0) & (labels["t_us"] < w1)
            lab = labels[sel]
        yield Window(w0, w1, ev, rec.poses, lab)


def world_windows(world, n_windows: int, window_us: int | None = None) -> Iterator[Window]:
    """Windows stepped from a :class:`~er_core.sim.SyntheticWorld` (already reset), with
    the gimbal driven by the scenario's own scan pattern (as ``eventradar simulate`` does)."""
    from er_core.sim.scan import make_scan

    scan = make_scan(world.cfg.scan)
    for _ in range(n_windows):
        scan(world, world.t_us)
        step = world.step(window_us)
        yield Window(step.t0_us, step.t1_us, step.events, step.poses, step.record.labels)


@dataclass
class DetectionRun:
    """Everything a run produced, window by window."""

    detections: list[list[Detection]] = field(default_factory=list)  # per window
    labels: list[np.ndarray] = field(default_factory=list)  # per window (may be empty)
    t_us: list[int] = field(default_factory=list)  # window reference times
    tracks: list[Track] = field(default_factory=list)
    seconds: list[float] = field(default_factory=list)  # wall time per window
    threshold: float = 0.0

    def predictions(self, select: str = "accepted") -> list[WindowDetections]:
        """Per window: ``all`` verified candidates, the ``accepted`` ones (confidence at
        the threshold), or those on a track ``confirmed`` by then (online: a track's first
        M - 1 hits are not counted)."""
        if select not in SELECTIONS:
            raise ValueError(f"unknown selection {select!r} (valid: {', '.join(SELECTIONS)})")
        keep = SELECTIONS[select]
        out = []
        for t, dets in zip(self.t_us, self.detections, strict=True):
            sel = [d for d in dets if keep(d)]
            boxes = np.array([d.bbox for d in sel], float).reshape(-1, 4)
            scores = np.array([d.confidence for d in sel], float)
            out.append(WindowDetections(t, boxes, scores))
        return out

    def all_labels(self) -> np.ndarray | None:
        labs = [lab for lab in self.labels if lab is not None and lab.size]
        return np.concatenate(labs) if labs else None

    def report(
        self,
        *,
        strata: Sequence[str] = (),
        range_bins_m: Sequence[float] = (700, 900, 1100, 1300, 1500),
        select: str = "accepted",
    ) -> DetectionReport:
        """The paper's metrics of the ``select``-ed detections (see :meth:`predictions`);
        AP always ranks every verified candidate."""
        labels = self.all_labels()
        if labels is None:
            raise ValueError("no ground-truth labels in this run: metrics need labels.csv")
        if "visible" in (labels.dtype.names or ()):
            labels = labels[labels["visible"] == 1]
        strata = [s for s in strata if s in (labels.dtype.names or ())]
        acc = evaluate(self.predictions(select), labels, range_bins_m=range_bins_m, strata=strata)
        allp = evaluate(self.predictions("all"), labels, range_bins_m=range_bins_m, strata=strata)
        # AP ranks every verified candidate; the rest use the accepted detections
        for key in ("mAP.3", "mAP.5"):
            acc.overall[key] = allp.overall[key]
            for name, m in acc.by_range.items():
                m[key] = allp.by_range[name][key]
            for s, groups in acc.by_stratum.items():
                for g, m in groups.items():
                    m[key] = allp.by_stratum[s][g][key]
        return acc

    def error_tradeoff(self, n: int = 25) -> list[tuple[float, float, float]]:
        """(threshold, FN.3, FP/win.3) as the confidence threshold sweeps the scores."""
        labels = self.all_labels()
        if labels is None:
            return []
        labels = visible_drones(labels)
        gt: dict[int, list] = {}
        for r in labels:
            gt.setdefault(int(r["t_us"]), []).append([r["x0"], r["y0"], r["x1"], r["y1"]])
        gt_arr = {k: np.asarray(v, float) for k, v in gt.items()}
        scores = np.array([d.confidence for ds in self.detections for d in ds], float)
        if scores.size == 0:
            return []
        out = []
        allp = self.predictions("all")
        for thr in np.unique(np.quantile(scores, np.linspace(0, 1, n))):
            wins = [
                WindowDetections(w.t_us, w.boxes[w.scores >= thr], w.scores[w.scores >= thr])
                for w in allp
            ]
            m = detection_metrics(wins, gt_arr)
            out.append((float(thr), m["FN.3"], m["FP/win.3"]))
        return out


def site_threshold(run: DetectionRun, fp_per_window: float) -> tuple[float, dict]:
    """The lowest acceptance threshold at which a *drone-free* run's in-view detections
    number at most ``fp_per_window`` per window (a CFAR-style site calibration: every
    detection on a drone-free recording is a false positive). Returns (threshold, info).

    Raises:
        ValueError: the run's labels list visible drones, or it is too short for the
            budget to bind (fewer detections than the budget allows).
    """
    if not fp_per_window > 0:
        raise ValueError(f"fp_per_window={fp_per_window} must be > 0")
    labels = run.all_labels()
    if labels is not None and "class" in (labels.dtype.names or ()):
        drones = labels[labels["class"] == "drone"]
        if "visible" in (labels.dtype.names or ()):
            drones = drones[drones["visible"] == 1]
        if drones.size:
            raise ValueError(
                f"the recording's labels list {drones.size} visible drone rows: calibrate on "
                "a drone-free recording (every detection there is a false positive)"
            )
    n_windows = len(run.t_us)
    conf = np.sort([d.confidence for ds in run.detections for d in ds if d.in_view])[::-1]
    allowed = math.floor(fp_per_window * n_windows + 1e-9)
    if allowed >= conf.size:
        raise ValueError(
            f"{conf.size} in-view detections in {n_windows} windows: the budget of "
            f"{fp_per_window} per window ({allowed}) does not bind; record longer"
        )
    thr = float(np.nextafter(conf[allowed], np.inf))  # the (allowed + 1)-th is rejected
    info = {"windows": n_windows, "detections": int(conf.size), "allowed": allowed,
            "fp_per_window": float((conf >= thr).sum() / n_windows)}  # fmt: skip
    return thr, info


def window_count(t0_us: int, t1_us: int, window_us: int) -> int:
    """How many windows of ``window_us`` cover ``[t0_us, t1_us)`` (``recording_windows``
    yields that many, empty ones included)."""
    return max(0, -(-(int(t1_us) - int(t0_us)) // int(window_us)))


def detect_windows(
    radar: EventRadar,
    windows: Iterable[Window],
    *,
    progress: bool = False,
    total: int | None = None,
) -> DetectionRun:
    """Run the detector over windows in order (streaming state kept across them);
    ``total``: their number for the progress bar (default: ``len(windows)`` if it has one)."""
    run = DetectionRun(threshold=radar.threshold)
    it = windows
    if progress:
        from er_core.pipeline import progress_iter

        if total is None and hasattr(windows, "__len__"):
            total = len(windows)
        it = progress_iter(windows, total)
    for w in it:
        t = time.perf_counter()
        dets = radar.process(w.events, w.poses, t0_us=w.t0_us, t1_us=w.t1_us)
        run.seconds.append(time.perf_counter() - t)
        run.detections.append(dets)
        run.labels.append(w.labels if w.labels is not None else None)
        run.t_us.append((w.t0_us + w.t1_us) // 2)
    run.tracks = radar.tracks
    return run


TABLE_LEGEND = """\
P.3 R.3 F1.3: precision, recall, F1 of the accepted detections at IoU >= 0.3 (R.5: at 0.5)
mAP.3: average precision of every verified candidate, ranked by confidence, at IoU 0.3
CHR: share of drone boxes holding a detection's centre; FN.3 = 1 - R.3
FP/win.3: unmatched detections per window with a drone; CErr: matches' centre error [px]
NCE: the top detection's distance to the nearest drone / that box's diagonal (a miss: 10)
rows: all accepted detections, those on confirmed tracks, the paper's field data, by range"""
"""The legend ``eventradar detect`` prints under :func:`paper_table` (er_core.metrics)."""


def visible_drones(labels: np.ndarray | None) -> np.ndarray:
    """The visible ``drone`` rows of a window's labels (empty without labels)."""
    if labels is None:
        return np.zeros(0, LABELS_DTYPE)
    if "visible" in (labels.dtype.names or ()):
        labels = labels[labels["visible"] == 1]
    return labels[labels["class"] == "drone"]


@dataclass(frozen=True)
class TrackSummary:
    """Confirmed tracks against the drones of the truth (a track is on a drone when one of
    its accepted detections matches that drone's box at IoU >= 0.3)."""

    drones: int  # distinct drones visible in the truth
    confirmed: int  # confirmed tracks
    on_drones: int  # confirmed tracks on at least one drone
    drones_tracked: int  # drones with at least one confirmed track
    false: int  # confirmed tracks on no drone

    @property
    def tracks_per_drone(self) -> float:
        """Confirmed tracks per tracked drone (1 is ideal; more: the drone's track broke)."""
        return self.on_drones / self.drones_tracked if self.drones_tracked else float("nan")

    def text(self) -> str:
        per = f"{self.tracks_per_drone:.1f}" if self.drones_tracked else "-"
        return (
            f"tracks: {self.drones} drones visible in the truth; {self.confirmed} confirmed "
            f"tracks: {self.on_drones} on {self.drones_tracked} of the drones "
            f"({per} tracks per tracked drone), {self.false} on no drone"
        )


def track_summary(run: DetectionRun, iou: float = 0.3) -> TrackSummary:
    """:class:`TrackSummary` of a run with labels."""
    matched: dict[int, set[int]] = {}  # detector track -> truth drone ids it matched
    truth: set[int] = set()
    for dets, labels in zip(run.detections, run.labels, strict=True):
        drones = visible_drones(labels)
        truth.update(int(i) for i in drones["track_id"])
        boxes = np.stack([drones[k] for k in ("x0", "y0", "x1", "y1")], 1).astype(float)
        for d in dets:
            if not d.accepted or d.track_id < 0:
                continue
            hit = matched.setdefault(d.track_id, set())
            if d.in_view and len(boxes):
                ious = iou_matrix(np.array([d.bbox], float), boxes)[0]
                if ious.max() >= iou:
                    hit.add(int(drones["track_id"][int(np.argmax(ious))]))
    confirmed = [t.track_id for t in run.tracks if t.confirmed]
    on = [t for t in confirmed if matched.get(t)]
    tracked = set().union(*(matched[t] for t in on)) if on else set()
    return TrackSummary(len(truth), len(confirmed), len(on), len(tracked), len(confirmed) - len(on))


def paper_table(
    report: DetectionReport,
    *,
    with_paper: bool = True,
    confirmed: DetectionReport | None = None,
    by_range: bool = True,
) -> str:
    """Markdown table in the paper's columns: overall (+ the paper's row, + the detections
    on confirmed tracks when given) and, with ``by_range``, per range bin and stratum."""
    cols = TABLE_COLUMNS
    lines = ["| | " + " | ".join(cols) + " |", "|" + "---|" * (len(cols) + 1)]

    def fmt(v: float | None) -> str:
        return "-" if v is None or v != v else f"{v:.3f}"

    def row(name: str, m: dict[str, float]) -> None:
        lines.append(f"| {name} | " + " | ".join(fmt(m.get(c)) for c in cols) + " |")

    row("EventRadar (ours, overall)", report.overall)
    if confirmed is not None:
        row("EventRadar (ours, confirmed tracks)", confirmed.overall)
    if with_paper:
        row("EventRadar (paper, field data)", PAPER_ROW)
    if not by_range:
        return "\n".join(lines)
    for name, m in report.by_range.items():
        row(f"ours, {name}", m)
    for key, groups in report.by_stratum.items():
        for g, m in groups.items():
            row(f"ours, {key}={g}", m)
    if confirmed is not None:
        for name, m in confirmed.by_range.items():
            row(f"ours, confirmed tracks, {name}", m)
    return "\n".join(lines)


def write_outputs(
    run: DetectionRun,
    report: DetectionReport,
    out: Path,
    confirmed: DetectionReport | None = None,
) -> None:
    """detections.csv, table.md, table.csv, tracks.csv and detect.png under ``out``."""
    out.mkdir(parents=True, exist_ok=True)
    with open(out / "detections.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["t_us", "x0", "y0", "x1", "y1", "az_rad", "el_rad", "freq_hz",
                    "confidence", "support", "accepted", "track_id", "confirmed"])  # fmt: skip
        for dets in run.detections:
            for d in dets:
                w.writerow([d.t_us, *d.bbox, f"{d.az_rad:.7f}", f"{d.el_rad:.7f}",
                            f"{d.freq_hz:.3f}", f"{d.confidence:.4f}", d.support,
                            int(d.accepted), d.track_id, int(d.confirmed)])  # fmt: skip
    with open(out / "tracks.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["track_id", "first_seen_us", "confirmed_us", "last_seen_us", "az_rad",
                    "el_rad", "freq_hz", "n_hits"])  # fmt: skip
        for t in run.tracks:
            w.writerow([t.track_id, t.first_seen_us, -1 if t.confirmed_us is None else
                        t.confirmed_us, t.last_seen_us, f"{t.az_rad:.7f}", f"{t.el_rad:.7f}",
                        f"{t.freq_hz:.3f}", t.n_hits])  # fmt: skip
    (out / "table.md").write_text(paper_table(report, confirmed=confirmed) + "\n")
    with open(out / "table.csv", "w", newline="") as f:
        w = csv.writer(f)
        w.writerow(["slice", *TABLE_COLUMNS])
        w.writerow(["overall", *[report.overall.get(c, "") for c in TABLE_COLUMNS]])
        for name, m in report.by_range.items():
            w.writerow([name, *[m.get(c, "") for c in TABLE_COLUMNS]])
        if confirmed is not None:
            w.writerow(["confirmed", *[confirmed.overall.get(c, "") for c in TABLE_COLUMNS]])
            for name, m in confirmed.by_range.items():
                w.writerow([f"confirmed {name}", *[m.get(c, "") for c in TABLE_COLUMNS]])
    plot_report(run, report, out / "detect.png")


def plot_report(run: DetectionRun, report: DetectionReport, path: Path) -> None:
    """F1.3 per range bin, and the FN.3 / FP-per-window trade-off over the threshold."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b) = plt.subplots(1, 2, figsize=(9, 3.4))
    names = list(report.by_range)
    a.bar(range(len(names)), [report.by_range[n]["F1.3"] for n in names], color="#3465a4")
    a.set_xticks(range(len(names)), names, rotation=20, fontsize=8)
    a.set_ylim(0, 1)
    a.set_ylabel("F1 @ IoU 0.3")
    a.set_title("F1 vs range")
    curve = run.error_tradeoff()
    if curve:
        thr, fn, fp = zip(*curve, strict=True)
        b.plot(fp, fn, "o-", ms=3)
        k = int(np.argmin(np.abs(np.asarray(thr) - run.threshold)))
        b.plot([fp[k]], [fn[k]], "r*", ms=10, label=f"threshold {run.threshold:g}")
        b.legend(fontsize=8)
    b.set_xlabel("FP per target-present window @ .3")
    b.set_ylabel("FN @ .3")
    b.set_title("error trade-off (confidence threshold)")
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
