"""The realism reader (sqlite3 + CDR + EVT3) against the counts in shared/data/real/README."""

from __future__ import annotations

import numpy as np
import pytest
from tests_paths import SHARED_REAL

from er_core.sim.realism import noise_stats, read_ros2_evt3_bag, simulated_noise

BAG1 = SHARED_REAL / "ros_event_camera/event_camera_py/test_events_1/test_events_1.db3"
BAG2 = (
    SHARED_REAL
    / "ros_event_camera/event_camera_codecs/test_data_evt3_trigger/test_data_evt3_trigger_0.db3"
)


@pytest.mark.skipif(not BAG1.exists(), reason=f"{BAG1} not available")
def test_decodes_test_events_1_exactly():
    ev, w, h = read_ros2_evt3_bag(BAG1)
    assert (w, h) == (640, 480)
    assert int(ev["p"].sum()) == 125_183 and int((ev["p"] == 0).sum()) == 218_291
    assert np.all(np.diff(ev["t"]) >= 0)
    assert (ev["t"][-1] - ev["t"][0]) / 1e6 == pytest.approx(2.078, abs=0.01)


@pytest.mark.skipif(not BAG2.exists(), reason=f"{BAG2} not available")
def test_decodes_the_hd_bag():
    ev, w, h = read_ros2_evt3_bag(BAG2)
    assert (w, h) == (1280, 720) and ev.size == 82_469
    assert (ev["t"][-1] - ev["t"][0]) / 1e6 == pytest.approx(1.251, abs=0.01)


def test_simulated_noise_stats_match_the_configuration():
    ev, world = simulated_noise("day", 0.5)
    st = noise_stats("sim", ev, world.camera.width, world.camera.height)
    s = world.sensor
    npix = world.camera.width * world.camera.height
    expect = (s.ba_rate_hz * npix + (s.hot_rate_hz / (1 + s.hot_rate_hz * 1e-4)).sum()) / npix
    assert st.rate_px_hz == pytest.approx(expect, rel=0.03)
    assert st.iei_quantiles_us[0] > 100  # nothing inside the 100 us dead time
