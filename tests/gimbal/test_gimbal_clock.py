"""Clock sync on synthetic exchanges with a known device clock: min-RTT bursts and the drift
fit, a device reboot (clock jump), the one-way fallback, trigger pairs, the map's inverse."""

from __future__ import annotations

import numpy as np
import pytest

from er_core.gimbal.clock import ClockMap, ClockSync, SyncSample, TriggerSync

OFFSET_US, DRIFT = 3.2e9, 40e-6  # device - host at host 0 [us]; 40 ppm fast


def device_us(host_us):
    return np.asarray(host_us) * (1 + DRIFT) + OFFSET_US


def exchange(rng, t0):
    """One TIME_REQ/TIME_RESP with exponential queueing on both legs (asymmetric)."""
    up, down = 60 + rng.exponential(100), 60 + rng.exponential(100)
    t1 = float(device_us(t0 + up))
    t2 = t1 + 20.0 * (1 + DRIFT)
    return SyncSample(t0, t1, t2, t0 + up + 20.0 + down)


def test_min_rtt_bursts_recover_offset_and_drift():
    rng = np.random.default_rng(0)
    sync = ClockSync()
    for k in range(10):  # 10 s, one burst of 8 a second
        for j in range(8):
            sync.add(exchange(rng, 1e6 * k + 1000 * j))
        sync.end_burst()
    h = np.array([0.0, 5e6, 9e6])
    assert np.max(np.abs(sync.host_to_device_us(h) - device_us(h))) < 50  # [us]
    assert abs(sync.drift_ppm - DRIFT * 1e6) < 10
    assert sync.residual_us < 50 and sync.source == "two_way"
    t_dev = device_us(h)
    assert np.allclose(sync.device_to_host_us(t_dev), h, atol=50)


def test_slow_exchanges_are_rejected_and_a_clock_jump_restarts_the_fit():
    sync = ClockSync(max_rtt_us=10_000)
    sync.add(SyncSample(0.0, 5.0, 5.0, 20_000.0))  # 20 ms round trip
    assert sync.rejected == 1 and not sync.synced
    with pytest.raises(RuntimeError, match="not synced"):
        sync.host_to_device_us(0.0)
    for k in range(3):
        sync.add(SyncSample(1e6 * k, 1e6 * k + 500.0 + 50, 1e6 * k + 500.0 + 60, 1e6 * k + 110))
        sync.end_burst()
    assert abs(sync.offset_us() - 500.0) < 1
    sync.add(SyncSample(4e6, 9e9, 9e9 + 10, 4e6 + 100))  # the device rebooted into 9e9
    sync.end_burst()
    assert sync.jumps == 1 and len(sync.bursts) == 1
    assert abs(sync.offset_us() - (9e9 - 4e6)) < 100


def test_one_way_envelope_misses_only_the_minimum_latency():
    rng = np.random.default_rng(1)
    sync = ClockSync()
    for t in np.arange(0, 5e6, 10_000.0):  # 100 Hz status for 5 s
        sync.add_one_way(float(device_us(t)), t + 400 + rng.exponential(2000))
    assert sync.source == "one_way"
    err = sync.host_to_device_us(2e6) - device_us(2e6)
    assert -600 < err < -350  # reads late by about the 400 us minimum latency


def test_trigger_pairs_fit_the_camera_clock():
    rng = np.random.default_rng(2)
    t_dev = np.arange(0, 20) * 1e5 + 7e8
    t_cam = (t_dev - 7e8) * (1 - 25e-6) + 1234.0 + rng.normal(0, 1, t_dev.shape)
    ts = TriggerSync()
    ts.fit(t_dev, t_cam)
    assert np.max(np.abs(ts.device_to_camera_us(t_dev) - t_cam)) < 5 and ts.residual_us < 2
    with pytest.raises(ValueError, match="same length >= 2"):
        ts.fit(t_dev, t_cam[:-1])


def test_clock_map_inverse():
    m = ClockMap(offset=1e9, drift=-3e-5, ref=5e6)
    x = np.array([0.0, 1e6, 1e8])
    assert np.allclose(m.inverse(m.forward(x)), x, atol=1e-6)
