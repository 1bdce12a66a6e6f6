"""The paper's ablations as a command (small scale): tables, pooled scoring, kite case."""

import numpy as np
import pytest

from er_core.ablate import (
    SCORERS,
    _pooled_confidences,
    benchmark_windows,
    freeze_pool,
    run_ablations,
)
from er_core.chg import HarmonicVerifier

SMALL = (("static_windows", 11, 12), ("kite_distractor", 13, 12))


@pytest.fixture(scope="module")
def pool():
    sets = list(benchmark_windows(SMALL))
    return freeze_pool(sets, HarmonicVerifier.pretrained())


def test_the_pool_keeps_bearings_and_sets_for_pooled_scoring(pool):
    n = len(pool.roi_t_us)
    assert n > 20 and pool.az_rad.shape == (n,) and pool.el_rad.shape == (n,)
    assert pool.window_set.tolist() == [0] * 12 + [1] * 12
    assert pool.window_has_target.sum() >= 12  # the drones are in view in the dwells


def test_pooled_scores_never_fall_below_the_windows_own(pool):
    v = HarmonicVerifier.pretrained()
    res = v.verify_events(pool.roi_t_us, pool.t0_us, pool.window_us)
    conf = np.nan_to_num(res.confidence)
    pooled = _pooled_confidences(pool, res.spectrum, conf)
    assert np.all(pooled >= conf)
    first = pool.window == 0  # nothing to pool in a set's first window
    assert np.array_equal(pooled[first], conf[first])
    assert (pooled > conf).sum() > 0


def test_ablate_writes_both_tables_and_the_kite_figure(tmp_path):
    lines = []
    res = run_ablations(tmp_path, scale=0.08, log=lines.append)
    assert set(res["proposal"]) == {"tile", "frame", "adaptive"}
    assert set(res["scoring"]) == set(SCORERS) and "chg+pool" in SCORERS
    assert len({m["candidates"] for m in res["scoring"].values()}) == 1  # one frozen pool
    for name in ("proposal_ablation.md", "scoring_ablation.md"):
        assert (tmp_path / name).stat().st_size > 100
    # regression (issue 22): this short a kite run has no candidate; the figure was blank
    assert res["kite"] == {"drone_n": 0.0, "kite_n": 0.0, "bird_n": 0.0}
    assert not (tmp_path / "kite_case.png").exists()
    assert any(line.startswith("kite case: no drone, kite or bird candidate") for line in lines)
    assert "paper (frozen pool, Top1.3)" in (tmp_path / "scoring_ablation.md").read_text()
