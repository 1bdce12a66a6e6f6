"""The detector's polarity veto on real periodic sources (``../shared/data/real``, read in
place, skipped when absent): the ANU LED beacons (504 Hz and 3125 Hz, 30 m and 100 m,
outdoors; their files hold the LED's pixels only, with polarity). Measured: per 100 ms
window |ON - OFF| / (ON + OFF) is at most 0.36 in every window with 3 or more events
(the 30 m files' ON fraction is 0.66 and 0.57 over the whole file), far below the
veto's 0.5; only windows of 1-2 events at a file's end are one-sided."""

import numpy as np
import pytest
from chg_real_data import REAL_DIR

from er_core.evidence import polarity_imbalance
from er_core.pipeline import PipelineConfig, polarity_counts

BEACONS = ["504hz_30m", "504hz_100m", "3125hz_30m", "3125hz_100m"]


@pytest.mark.skipif(not REAL_DIR.is_dir(), reason=f"{REAL_DIR} not present")
@pytest.mark.parametrize("name", BEACONS)
def test_real_beacons_pass_the_polarity_veto_in_every_window(name):
    from scipy.io import loadmat

    mat = loadmat(REAL_DIR / "beacon_led_anu" / f"{name}.mat")
    t_s, p = mat["event_t"].ravel(), mat["event"].ravel()
    w = ((t_s - t_s[0]) // 0.1).astype(np.int64)  # the files are in time order
    windows = np.split(p > 0, np.flatnonzero(np.diff(w)) + 1)
    rois = [pw for pw in windows if pw.size >= 3]
    assert len(rois) >= 30
    on, n = polarity_counts(rois).T
    imbalance = polarity_imbalance(np.abs(2 * on - n), n)
    assert imbalance.max() < 0.4 < PipelineConfig.default().polarity_veto
