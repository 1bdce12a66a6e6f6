"""The realism check: simulated noise statistics, and the real ROS 2 bags read through
er_core.io (their decoding is tested in tests/io/test_io_rosbag.py)."""

from __future__ import annotations

import pytest
from tests_paths import SHARED_REAL

from er_core.sim.realism import main, noise_stats, simulated_noise

ROS = SHARED_REAL / "ros_event_camera"


@pytest.mark.skipif(not ROS.is_dir(), reason=f"{ROS} absent (shared real data)")
def test_realism_reads_the_real_bags(capsys):
    assert main(["--real", str(SHARED_REAL), "--seconds", "0.1"]) == 0
    out = capsys.readouterr().out
    assert "# test_events_1.db3: 343474 events (125183 ON), 640x480" in out
    assert "# test_data_evt3_trigger_0.db3: 82469 events (41439 ON), 1280x720" in out
    assert "| real: test_events_1                | 640x480  |  2.08 |   343474 | 0.36 |" in out


def test_simulated_noise_stats_match_the_configuration():
    ev, world = simulated_noise("day", 0.5)
    st = noise_stats("sim", ev, world.camera.width, world.camera.height)
    s = world.sensor
    npix = world.camera.width * world.camera.height
    expect = (s.ba_rate_hz * npix + (s.hot_rate_hz / (1 + s.hot_rate_hz * 1e-4)).sum()) / npix
    assert st.rate_px_hz == pytest.approx(expect, rel=0.03)
    assert st.iei_quantiles_us[0] > 100  # nothing inside the 100 us dead time
