"""Issue 22, point 6: ``detect`` explains its table and sums confirmed tracks against the
drones of the truth (hand-built run, exact counts)."""

from __future__ import annotations

import numpy as np

from er_core.detect import TABLE_COLUMNS, TABLE_LEGEND, DetectionRun, track_summary
from er_core.io.labels import LABELS_DTYPE
from er_core.pipeline import Detection
from er_core.tracker import Track


def _labels(*rows):
    out = np.zeros(len(rows), LABELS_DTYPE)
    for r, (track_id, box, cls) in zip(out, rows, strict=True):
        r["track_id"], r["class"], r["visible"] = track_id, cls, 1
        r["x0"], r["y0"], r["x1"], r["y1"] = box
    return out


def _det(box, track_id, accepted=True):
    return Detection(box, 0.0, 0.0, 0, 100.0, 9.0, 10, accepted=accepted, track_id=track_id)


def _track(track_id, confirmed):
    return Track(track_id, 0, 0, 0.0, 0.0, 100.0, confirmed_us=0 if confirmed else None)


def test_tracks_are_counted_against_the_drones_of_the_truth():
    a, b, bird = (10, 10, 20, 20), (100, 100, 110, 110), (200, 200, 210, 210)
    run = DetectionRun(
        detections=[
            [_det(a, 1), _det(bird, 3)],  # track 1 on drone 7; track 3 on the bird
            [_det(a, 2), _det(b, 4, accepted=False)],  # track 2 on drone 7 too (a break)
            [_det((400, 400, 410, 410), 5)],  # track 5 on nothing, never confirmed
        ],
        labels=[
            _labels((7, a, "drone"), (8, b, "drone"), (9, bird, "bird")),
            _labels((7, a, "drone"), (8, b, "drone")),
            None,
        ],
        t_us=[0, 1, 2],
        tracks=[_track(1, True), _track(2, True), _track(3, True), _track(5, False)],
    )
    s = track_summary(run)
    assert (s.drones, s.confirmed, s.on_drones, s.drones_tracked, s.false) == (2, 3, 2, 1, 1)
    assert s.tracks_per_drone == 2.0
    assert s.text() == (
        "tracks: 2 drones visible in the truth; 3 confirmed tracks: 2 on 1 of the drones "
        "(2.0 tracks per tracked drone), 1 on no drone"
    )


def test_the_legend_explains_every_column_of_the_table():
    words = TABLE_LEGEND.translate(str.maketrans(":,()", "    ")).split()
    for col in TABLE_COLUMNS:
        assert col in words, col


def test_a_drone_free_summary_says_dash_not_nan_per_tracked_drone():
    from er_core.detect import TrackSummary

    text = TrackSummary(drones=0, confirmed=0, on_drones=0, drones_tracked=0, false=0).text()
    assert "(- tracks per tracked drone)" in text and "nan" not in text
