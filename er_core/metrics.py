"""Detection metrics of the paper's Section 7.1, and detection-latency statistics.

Definitions (per window, boxes in pixels ``(x0, y0, x1, y1)`` with exclusive x1/y1):

* Predicted boxes are matched to target boxes greedily by descending score; a prediction
  matches the unmatched target of largest IoU if that IoU reaches the threshold (VOC rule).
* **P**, **R**, **F1** at IoU 0.3 and 0.5 over all windows; **AP** is the area under the
  all-point interpolated precision-recall curve of all predictions ranked by score; with one
  target class **mAP** equals AP (with several, the mean over classes).
* **CHR** (center-hit recall): fraction of target boxes containing the centre of at least one
  predicted box of their window. **CH@1**: fraction of target-present windows whose top-1
  (highest-score) prediction's centre lies in a target box.
* **FN.3** = 1 - R.3. **FP/win.3**: predictions not matched at IoU 0.3, divided by the number
  of target-present windows (predictions in target-free windows count too).
* **CErr** [px]: mean centre distance of the IoU-0.3 matches.
* **NCE**: per target-present window, the top-1 prediction's distance to the nearest target
  centre divided by that target's box diagonal; a window without predictions scores
  ``miss_nce`` (default 10) so misses stay visible in the mean.

Breakdowns: by range bin (``range_m`` label column) and by any label column used as a
stratum (flight state, lighting, speed, model). Latency: :func:`latency_stats` takes, per
target, the time it became detectable and the time of its first confirmed track.
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, field

import numpy as np

METRIC_NAMES = (
    "P.3",
    "R.3",
    "F1.3",
    "mAP.3",
    "P.5",
    "R.5",
    "F1.5",
    "mAP.5",
    "CHR",
    "CH@1",
    "FN.3",
    "FP/win.3",
    "CErr",
    "NCE",
)


@dataclass(frozen=True)
class WindowDetections:
    """Predictions of one window."""

    t_us: int  # window key (the detector's reference time)
    boxes: np.ndarray  # (k, 4) float [px]
    scores: np.ndarray  # (k,) float, larger = more confident


def iou_matrix(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """(len(a), len(b)) IoU of boxes ``(x0, y0, x1, y1)``."""
    a = np.asarray(a, float).reshape(-1, 4)
    b = np.asarray(b, float).reshape(-1, 4)
    ix0 = np.maximum(a[:, None, 0], b[None, :, 0])
    iy0 = np.maximum(a[:, None, 1], b[None, :, 1])
    ix1 = np.minimum(a[:, None, 2], b[None, :, 2])
    iy1 = np.minimum(a[:, None, 3], b[None, :, 3])
    inter = np.clip(ix1 - ix0, 0, None) * np.clip(iy1 - iy0, 0, None)
    area_a = (a[:, 2] - a[:, 0]) * (a[:, 3] - a[:, 1])
    area_b = (b[:, 2] - b[:, 0]) * (b[:, 3] - b[:, 1])
    union = area_a[:, None] + area_b[None, :] - inter
    return np.where(union > 0, inter / np.where(union > 0, union, 1), 0.0)


def centers(boxes: np.ndarray) -> np.ndarray:
    """(k, 2) box centres [px] (pixel-centre convention: the centre of x0..x1-1)."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    return np.stack([(b[:, 0] + b[:, 2] - 1) / 2, (b[:, 1] + b[:, 3] - 1) / 2], axis=1)


def _contains(boxes: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """(len(boxes), len(pts)) bool: point inside box (pixel-centre convention)."""
    b = np.asarray(boxes, float).reshape(-1, 4)
    p = np.asarray(pts, float).reshape(-1, 2)
    return (
        (p[None, :, 0] >= b[:, None, 0] - 0.5)
        & (p[None, :, 0] < b[:, None, 2] - 0.5)
        & (p[None, :, 1] >= b[:, None, 1] - 0.5)
        & (p[None, :, 1] < b[:, None, 3] - 0.5)
    )


def match_window(pred: np.ndarray, scores: np.ndarray, gt: np.ndarray, thr: float) -> np.ndarray:
    """Greedy VOC matching; returns (k,) int index of the matched target or -1."""
    k = len(pred)
    out = np.full(k, -1, np.int64)
    if k == 0 or len(gt) == 0:
        return out
    iou = iou_matrix(pred, gt)
    taken = np.zeros(len(gt), bool)
    for i in np.argsort(-np.asarray(scores), kind="stable"):
        cand = np.where(taken, -1.0, iou[i])
        j = int(np.argmax(cand))
        if cand[j] >= thr:
            out[i] = j
            taken[j] = True
    return out


def average_precision(scores: np.ndarray, is_tp: np.ndarray, n_gt: int) -> float:
    """Area under the all-point interpolated precision-recall curve (VOC 2010+)."""
    if n_gt == 0:
        return float("nan")
    if len(scores) == 0:
        return 0.0
    order = np.argsort(-np.asarray(scores), kind="stable")
    tp = np.asarray(is_tp, float)[order]
    ctp, cfp = np.cumsum(tp), np.cumsum(1 - tp)
    recall = ctp / n_gt
    precision = ctp / (ctp + cfp)
    mrec = np.concatenate([[0.0], recall, [recall[-1]]])
    mpre = np.concatenate([[1.0], precision, [0.0]])
    mpre = np.maximum.accumulate(mpre[::-1])[::-1]
    return float(np.sum((mrec[1:] - mrec[:-1]) * mpre[1:]))


@dataclass
class DetectionReport:
    """Metrics overall, per range bin and per stratum value."""

    overall: dict[str, float]
    by_range: dict[str, dict[str, float]] = field(default_factory=dict)
    by_stratum: dict[str, dict[str, dict[str, float]]] = field(default_factory=dict)

    def to_markdown(self, columns: Sequence[str] = METRIC_NAMES) -> str:
        head = "| slice | " + " | ".join(columns) + " |"
        rows = [head, "|" + "---|" * (len(columns) + 1)]

        def row(name: str, m: dict[str, float]) -> str:
            return f"| {name} | " + " | ".join(_fmt(m.get(c, float("nan"))) for c in columns) + " |"

        rows.append(row("overall", self.overall))
        rows += [row(f"range {k}", v) for k, v in self.by_range.items()]
        for key, groups in self.by_stratum.items():
            rows += [row(f"{key}={g}", v) for g, v in groups.items()]
        return "\n".join(rows)


def _fmt(v: float) -> str:
    return "-" if v is None or (isinstance(v, float) and math.isnan(v)) else f"{v:.3f}"


def detection_metrics(
    windows: Sequence[WindowDetections],
    gt_by_window: dict[int, np.ndarray],
    *,
    miss_nce: float = 10.0,
) -> dict[str, float]:
    """All metrics for predictions and targets keyed by window.

    Args:
        windows: predictions, one entry per evaluated window (windows without predictions
            should be present with empty arrays: they count as misses).
        gt_by_window: window key -> (g, 4) target boxes (only windows in ``windows`` count).
        miss_nce: NCE of a target-present window without any prediction.
    """
    res: dict[str, float] = {}
    n_gt = sum(len(gt_by_window.get(w.t_us, ())) for w in windows)
    n_present = sum(1 for w in windows if len(gt_by_window.get(w.t_us, ())) > 0)
    for thr, tag in ((0.3, ".3"), (0.5, ".5")):
        all_scores, all_tp, n_fp, cerr = [], [], 0, []
        for w in windows:
            gt = np.asarray(gt_by_window.get(w.t_us, np.zeros((0, 4))), float).reshape(-1, 4)
            m = match_window(w.boxes, w.scores, gt, thr)
            all_scores.append(np.asarray(w.scores, float))
            all_tp.append(m >= 0)
            n_fp += int((m < 0).sum())
            if thr == 0.3 and (m >= 0).any():
                pc, gc = centers(w.boxes[m >= 0]), centers(gt[m[m >= 0]])
                cerr.extend(np.linalg.norm(pc - gc, axis=1).tolist())
        scores = np.concatenate(all_scores) if all_scores else np.zeros(0)
        tp = np.concatenate(all_tp) if all_tp else np.zeros(0, bool)
        n_tp = int(tp.sum())
        p = n_tp / len(tp) if len(tp) else float("nan")
        r = n_tp / n_gt if n_gt else float("nan")
        res["P" + tag] = p
        res["R" + tag] = r
        res["F1" + tag] = 2 * p * r / (p + r) if (p + r) > 0 else 0.0
        res["mAP" + tag] = average_precision(scores, tp, n_gt)
        if thr == 0.3:
            res["FN.3"] = 1.0 - r if n_gt else float("nan")
            res["FP/win.3"] = n_fp / n_present if n_present else float("nan")
            res["CErr"] = float(np.mean(cerr)) if cerr else float("nan")
    hits, ch1, nce = 0, 0, []
    for w in windows:
        gt = np.asarray(gt_by_window.get(w.t_us, np.zeros((0, 4))), float).reshape(-1, 4)
        if len(gt) == 0:
            continue
        if len(w.boxes):
            pc = centers(w.boxes)
            hits += int(_contains(gt, pc).any(axis=1).sum())
            top = pc[int(np.argmax(w.scores))][None, :]
            ch1 += int(_contains(gt, top).any())
            d = np.linalg.norm(centers(gt) - top, axis=1)
            j = int(np.argmin(d))
            diag = math.hypot(gt[j, 2] - gt[j, 0], gt[j, 3] - gt[j, 1])
            nce.append(d[j] / max(diag, 1e-9))
        else:
            nce.append(miss_nce)
    res["CHR"] = hits / n_gt if n_gt else float("nan")
    res["CH@1"] = ch1 / n_present if n_present else float("nan")
    res["NCE"] = float(np.mean(nce)) if nce else float("nan")
    res["n_windows"] = float(len(windows))
    res["n_targets"] = float(n_gt)
    return res


def evaluate(
    windows: Sequence[WindowDetections],
    labels: np.ndarray,
    *,
    target_classes: Iterable[str] = ("drone",),
    range_bins_m: Sequence[float] = (700, 900, 1100, 1300, 1500),
    strata: Sequence[str] = (),
    miss_nce: float = 10.0,
) -> DetectionReport:
    """Metrics overall, per range bin and per stratum.

    Args:
        windows: predictions per evaluated window.
        labels: structured array with at least ``t_us, x0, y0, x1, y1, class`` (and
            ``range_m`` for range bins, and every ``strata`` column). Labels of other classes
            are not targets (predictions on them are false positives).
        range_bins_m: bin edges [m] (half-open bins, the last one closed); a bin's metrics
            use the windows whose targets fall in it, with all their predictions.
    """
    classes = set(target_classes)
    is_target = np.array([str(c) in classes for c in labels["class"]], bool)
    lab = labels[is_target]

    def gt_of(sel: np.ndarray) -> dict[int, np.ndarray]:
        out: dict[int, list] = {}
        for r in lab[sel]:
            out.setdefault(int(r["t_us"]), []).append([r["x0"], r["y0"], r["x1"], r["y1"]])
        return {k: np.asarray(v, float) for k, v in out.items()}

    everything = np.ones(len(lab), bool)
    report = DetectionReport(detection_metrics(windows, gt_of(everything), miss_nce=miss_nce))

    def sliced(sel: np.ndarray) -> dict[str, float]:
        gt = gt_of(sel)
        keys = set(gt)
        return detection_metrics([w for w in windows if w.t_us in keys], gt, miss_nce=miss_nce)

    if "range_m" in (labels.dtype.names or ()) and len(range_bins_m) > 1:
        rng = lab["range_m"].astype(float)
        edges = list(range_bins_m)
        for k, (lo, hi) in enumerate(itertools.pairwise(edges)):
            last = k == len(edges) - 2  # the last bin includes its upper edge
            sel = (rng >= lo) & ((rng <= hi) if last else (rng < hi))
            if sel.any():
                report.by_range[f"{lo:g}-{hi:g} m"] = sliced(sel)
    for key in strata:
        if key not in (labels.dtype.names or ()):
            raise ValueError(f"stratum {key!r} is not a label column {labels.dtype.names}")
        groups = {}
        for value in sorted({str(v) for v in lab[key]}):
            groups[value] = sliced(np.array([str(v) == value for v in lab[key]], bool))
        report.by_stratum[key] = groups
    return report


def latency_stats(
    detectable_us: np.ndarray, confirmed_us: np.ndarray, horizon_us: np.ndarray
) -> dict[str, float]:
    """Time-to-first-confirmed-detection over targets, with missed targets censored.

    Args:
        detectable_us: (n,) time each target became detectable (entered the watch volume).
        confirmed_us: (n,) time of its first confirmed track; NaN or < 0 for never.
        horizon_us: (n,) end of observation for each target (censoring time).

    Returns:
        ``p_detect`` (fraction confirmed), ``mean_s`` / ``median_s`` / ``p90_s`` of the
        latency over confirmed targets (missed ones left out), and ``km_median_s`` /
        ``km_p90_s``: Kaplan-Meier quantiles, which count missed targets as censored at
        their horizon (NaN if never reached).
    """
    d = np.asarray(detectable_us, float)
    c = np.asarray(confirmed_us, float)
    h = np.asarray(horizon_us, float)
    hit = np.isfinite(c) & (c >= 0)
    lat = (c[hit] - d[hit]) * 1e-6
    out = {
        "n_targets": float(d.size),
        "p_detect": float(hit.mean()) if d.size else float("nan"),
        "mean_s": float(lat.mean()) if lat.size else float("nan"),
        "median_s": float(np.median(lat)) if lat.size else float("nan"),
        "p90_s": float(np.percentile(lat, 90)) if lat.size else float("nan"),
    }
    # Kaplan-Meier estimate of the latency distribution with censored misses
    t, surv = kaplan_meier(np.where(hit, c - d, h - d) * 1e-6, hit)
    out["km_median_s"] = km_quantile(t, surv, 0.5)
    out["km_p90_s"] = km_quantile(t, surv, 0.9)
    return out


def kaplan_meier(times: np.ndarray, observed: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Kaplan-Meier survival estimate of right-censored times.

    Args:
        times: (n,) float, event or censoring time of each subject.
        observed: (n,) bool, True = the event happened at ``times`` (a confirmed target),
            False = censored there (still unseen when observation ended).

    Returns:
        ``(t, S)``: the distinct event times, increasing, and the survival S(t) just after
        each (a right-continuous step function, S = 1 before ``t[0]``). At a tie, subjects
        censored at t count as at risk at t (the usual convention).
    """
    x = np.asarray(times, float).ravel()
    ev = np.asarray(observed, bool).ravel()
    if x.shape != ev.shape:
        raise ValueError(f"times {x.shape} and observed {ev.shape} must have the same length")
    t, deaths = np.unique(x[ev], return_counts=True)
    at_risk = x.size - np.searchsorted(np.sort(x), t, side="left")  # (k,) subjects with x >= t
    return t, np.cumprod(1.0 - deaths / at_risk)


def km_quantile(t: np.ndarray, surv: np.ndarray, q: float) -> float:
    """The q-quantile of a Kaplan-Meier estimate: the first event time with S(t) <= 1 - q
    (NaN if the estimate never gets there, e.g. too many targets were missed)."""
    if not 0 < q < 1:
        raise ValueError(f"{q=} must be in (0, 1)")
    hit = np.nonzero(np.asarray(surv) <= 1 - q + 1e-12)[0]
    return float(t[hit[0]]) if hit.size else float("nan")
