import math

import numpy as np
import pytest

from er_core.metrics import (
    WindowDetections,
    average_precision,
    detection_metrics,
    evaluate,
    iou_matrix,
    latency_stats,
)


def W(t, boxes, scores):
    return WindowDetections(t, np.asarray(boxes, float).reshape(-1, 4), np.asarray(scores, float))


def test_iou_closed_form():
    iou = iou_matrix([[0, 0, 10, 10]], [[5, 0, 15, 10], [10, 10, 20, 20], [0, 0, 10, 10]])
    assert iou[0].tolist() == pytest.approx([1 / 3, 0.0, 1.0])


def test_one_window_duplicates_and_strays():
    wins = [W(0, [[0, 0, 10, 10], [5, 0, 15, 10], [50, 50, 60, 60]], [0.9, 0.8, 0.7])]
    m = detection_metrics(wins, {0: np.array([[0, 0, 10, 10]])})
    assert m["P.3"] == pytest.approx(1 / 3) and m["R.3"] == 1.0 and m["F1.3"] == pytest.approx(0.5)
    assert m["mAP.3"] == 1.0 and m["mAP.5"] == 1.0
    assert m["FN.3"] == 0.0 and m["FP/win.3"] == 2.0
    assert m["CHR"] == 1.0 and m["CH@1"] == 1.0 and m["CErr"] == 0.0 and m["NCE"] == 0.0


def test_ap_over_two_windows_by_hand():
    a, b = [0, 0, 10, 10], [100, 100, 110, 110]
    wins = [
        W(0, [[0, 0, 10, 12]], [0.6]),
        W(1, [[300, 0, 310, 10], [101, 100, 111, 110]], [0.9, 0.4]),
    ]
    m = detection_metrics(wins, {0: np.array([a]), 1: np.array([b])})
    # ranked: 0.9 FP, 0.6 TP, 0.4 TP -> interpolated precision 2/3 at every recall
    assert m["mAP.3"] == pytest.approx(2 / 3)
    assert m["P.3"] == pytest.approx(2 / 3) and m["R.3"] == 1.0
    # top-1 of window 1 is the stray box: CH@1 = 1/2, its NCE is its distance / diagonal
    assert m["CH@1"] == 0.5
    d = math.hypot(304.5 - 104.5, 4.5 - 104.5)
    assert m["NCE"] == pytest.approx(
        0.5 * (math.hypot(0, 1) / math.hypot(10, 10) + d / math.hypot(10, 10))
    )
    assert m["CErr"] == pytest.approx((1.0 + 1.0) / 2)


def test_misses_are_penalised_in_nce_and_counted_in_fn():
    wins = [W(0, [[2, 0, 12, 10]], [0.5]), W(1, [], [])]
    m = detection_metrics(wins, {0: np.array([[0, 0, 10, 10]]), 1: np.array([[0, 0, 10, 10]])})
    assert m["R.3"] == 0.5 and m["FN.3"] == 0.5
    assert m["CErr"] == pytest.approx(2.0)
    assert m["NCE"] == pytest.approx((2 / math.hypot(10, 10) + 10.0) / 2)
    assert m["FP/win.3"] == 0.0


def test_average_precision_edge_cases():
    assert math.isnan(average_precision(np.array([0.5]), np.array([False]), 0))
    assert average_precision(np.zeros(0), np.zeros(0, bool), 3) == 0.0
    assert average_precision(np.array([0.9, 0.1]), np.array([True, False]), 2) == 0.5


def test_evaluate_slices_by_range_and_stratum_and_counts_distractor_hits():
    dt = [
        ("t_us", "i8"),
        ("track_id", "i8"),
        ("x0", "f8"),
        ("y0", "f8"),
        ("x1", "f8"),
        ("y1", "f8"),
        ("class", "U8"),
        ("range_m", "f8"),
        ("state", "U12"),
    ]
    labels = np.array(
        [
            (0, 1, 0, 0, 10, 10, "drone", 750.0, "static"),
            (1, 1, 0, 0, 10, 10, "drone", 1200.0, "translation"),
            (1, 2, 50, 50, 60, 60, "kite", 300.0, "kite"),
        ],
        dtype=dt,
    )
    wins = [W(0, [[0, 0, 10, 10]], [0.9]), W(1, [[50, 50, 60, 60]], [0.8])]
    rep = evaluate(wins, labels, strata=("state",))
    assert rep.overall["R.3"] == 0.5 and rep.overall["FP/win.3"] == 0.5  # the kite hit is an FP
    assert rep.by_range["700-900 m"]["R.3"] == 1.0
    assert rep.by_range["1100-1300 m"]["R.3"] == 0.0
    assert set(rep.by_stratum["state"]) == {"static", "translation"}
    assert "| overall |" in rep.to_markdown()
    with pytest.raises(ValueError, match="stratum 'speed' is not a label column"):
        evaluate(wins, labels, strata=("speed",))


def test_latency_with_censored_misses():
    s = latency_stats(np.zeros(3), np.array([1e6, 3e6, np.nan]), np.full(3, 10e6))
    assert s["p_detect"] == pytest.approx(2 / 3)
    assert s["mean_s"] == 2.0 and s["median_s"] == 2.0
    assert s["km_median_s"] == 3.0  # S(1 s) = 2/3, S(3 s) = 1/3
    s = latency_stats(np.zeros(2), np.array([-1.0, np.nan]), np.full(2, 5e6))
    assert s["p_detect"] == 0.0 and math.isnan(s["km_median_s"])
