"""The host link against the device emulator in its own process, on a real pseudo-terminal,
for GBL1 and (where pymavlink is installed) MAVLink: handshake, closed-loop raster
tracking, time sync against the injected clock, each fault with its expected outcome,
unplug -> reconnect, host limits, park and relax on close and on SIGINT.

One emulator per protocol serves the whole module (its start-up costs seconds); each test
makes its own link. Waits are bounded; nothing asserts how fast anything is. The device
watchdog runs at 5 s here, not the protocol's 500 ms default: a loaded CI host once left the
link silent for longer than 500 ms, and the trip is a test of its own (shortened on purpose).
"""

from __future__ import annotations

import concurrent.futures
import importlib.util
import math
import signal
import time

import numpy as np
import pytest
from gimbal_emulator_proc import EmulatorProc

from er_core.gimbal import JointLimits, LinkSettings, LinkUnhealthy, TargetError, gbl1, open_link
from er_core.gimbal.clock import TriggerSync

HAVE_MAVLINK = importlib.util.find_spec("pymavlink") is not None
PROTOCOLS = [
    "gbl1",
    pytest.param(
        "mavlink",
        marks=pytest.mark.skipif(
            not HAVE_MAVLINK, reason="pymavlink not installed (pip install 'eventradar[mavlink]')"
        ),
    ),
]
DRIFT_PPM, OFFSET_S = 40.0, 1234.5678
WATCHDOG_MS = 5000.0
RASTER_DEG = [(-20.0, 0.0), (0.0, 0.0), (20.0, 0.0), (20.0, 15.0), (0.0, 15.0), (-20.0, 15.0)]
TOL_DEG = 0.1


@pytest.fixture(scope="module")
def emulators(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("gimbal")
    args = [
        "--clock-drift-ppm",
        str(DRIFT_PPM),
        "--clock-offset-s",
        str(OFFSET_S),
        "--sync-hz",
        "10",
        "--seed",
        "3",
        "--watchdog-ms",
        str(WATCHDOG_MS),
    ]
    emus = {p: EmulatorProc(tmp, p, *args) for p in ["gbl1"] + ["mavlink"] * HAVE_MAVLINK}
    yield emus
    for e in emus.values():
        e.close()


@pytest.fixture(params=PROTOCOLS)
def emu(request, emulators):
    return emulators[request.param]


LINKS = []


@pytest.fixture(autouse=True)
def no_internal_errors():
    """Every link a test made survived no exception in its threads."""
    LINKS.clear()
    yield
    for link in LINKS:
        assert link.stats().internal_errors == 0, link.last_error


def connect(emu, **kwargs):
    link = open_link(emu.protocol, emu.port, **kwargs)
    LINKS.append(link)
    link.connect()
    return link


def wait_for(pred, timeout_s, what):
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        if pred():
            return
        time.sleep(0.01)
    raise AssertionError(f"{what} within {timeout_s} s")


def raster_and_clock(emu) -> dict:
    """Raster until 10 s after connecting; the tracking errors at rest and the clock
    mapping error against the emulator's exact device clock."""
    link = connect(emu)
    t_start = time.monotonic_ns()
    errors, true_errors = [], []
    try:
        k = 0
        while time.monotonic_ns() - t_start < 10e9 or k < len(RASTER_DEG):
            yaw, pitch = (math.radians(v) for v in RASTER_DEG[k % len(RASTER_DEG)])
            link.command_angles(yaw, pitch)
            assert link.wait_at(yaw, pitch, math.radians(0.05), 5.0), link.status()
            time.sleep(0.05)
            fb = link.feedback(5)
            errors.append(max(abs(np.mean(fb.yaw_rad) - yaw), abs(np.mean(fb.pitch_rad) - pitch)))
            truth = emu.truth()
            true_errors.append(max(abs(truth["yaw"] - yaw), abs(truth["pitch"] - pitch)))
            k += 1
        truth = emu.truth()
        hosts = np.linspace(t_start, time.monotonic_ns(), 50)
        mapped = link.to_device_us(hosts)
        exact = np.array([emu.device_us(h, truth) for h in hosts])
        stats = link.stats()
        pulses = list(link.pulses)
    finally:
        link.close()
    return dict(
        track_deg=math.degrees(max(errors)),
        true_deg=math.degrees(max(true_errors)),
        clock_err_us=float(np.max(np.abs(mapped - exact))),
        stats=stats,
        pulses=pulses,
        truth=truth,
        points=k,
    )


def test_handshake_reports_the_device_and_a_healthy_link(emu):
    link = connect(emu)
    try:
        info = link.info
        assert info.protocol == emu.protocol
        assert info.limits.yaw_rad == pytest.approx((-math.radians(170), math.radians(170)))
        assert info.limits.pitch_rad == pytest.approx((math.radians(-20), math.radians(60)))
        h = link.health()
        assert h.healthy and h.reason == "ok" and h.feedback_age_s < 1.5
        st = link.status()
        for key in ("rtt_s", "crc_errors", "resync_bytes", "drops", "clock_residual_us"):
            assert key in st
        assert st["crc_errors"] == st["drops"] == 0 and 0 < st["rtt_s"] < 0.05
    finally:
        link.close(shutdown=None)


def test_raster_tracking_and_time_sync_over_10_s(emulators, capsys):
    """Both protocols at once (one 10 s window for both): at rest within 0.1 deg of every
    raster point, the device clock (40 ppm, 1234.5678 s) within 1 ms after 10 s."""
    with concurrent.futures.ThreadPoolExecutor(len(emulators)) as pool:
        runs = dict(zip(emulators, pool.map(raster_and_clock, emulators.values()), strict=True))
    for proto, r in runs.items():
        s = r["stats"]
        with capsys.disabled():
            print(
                f"\n{proto}: {r['points']} raster points, feedback error {r['track_deg']:.4f} "
                f"deg, true error {r['true_deg']:.4f} deg, clock error {r['clock_err_us']:.1f}"
                f" us, drift {s.clock_drift_ppm:.2f} ppm, residual {s.clock_residual_us:.1f} "
                f"us, rtt {s.rtt_s * 1e6:.0f} us"
            )
        assert r["track_deg"] < TOL_DEG and r["true_deg"] < TOL_DEG
        assert r["clock_err_us"] < 1000.0
        assert abs(s.clock_drift_ppm - DRIFT_PPM) < 20.0
        assert s.unhealthy_events == 0 and s.crc_errors == 0
    pulses = runs["gbl1"]["pulses"]
    assert len(pulses) >= 90 and [p[0] for p in pulses] == list(
        range(pulses[0][0], pulses[0][0] + len(pulses))
    )
    # the camera's trigger input, on its own clock (host clock + 5 s): device -> camera fit
    t = runs["gbl1"]["truth"]
    t_dev = np.array([p[1] for p in pulses], float)
    host_us = t["boot_ns"] / 1e3 + (t_dev - t["offset_us"]) / (1 + t["drift_ppm"] * 1e-6)
    fit = TriggerSync()
    fit.fit(t_dev, host_us + 5e6)
    assert fit.residual_us < 2.0 and abs(fit.map.drift * 1e6 + DRIFT_PPM) < 0.1


@pytest.mark.parametrize(
    "fault", ["crc_flip=0.05", "stray_sof=0.1", "byte_drop=0.05", "chunking=1"]
)
def test_byte_faults_are_counted_and_the_link_stays_up(emu, fault):
    link = connect(emu)
    try:
        before = link.stats()
        emu.request(f"set {fault}")
        time.sleep(1.0)
        link.command_angles(math.radians(5.0), math.radians(3.0))
        assert link.wait_at(math.radians(5.0), math.radians(3.0), math.radians(0.05), 5.0)
        after = link.stats()
    finally:
        emu.request("set crc_flip=0 stray_sof=0 byte_drop=0 chunking=0")
        link.close(shutdown=None)
    d = {
        k: getattr(after, k) - getattr(before, k)
        for k in ("crc_errors", "resync_bytes", "drops", "feedback")
    }
    assert after.unhealthy_events == before.unhealthy_events, after.last_fault
    assert d["feedback"] > 50
    name = fault.split("=")[0]
    if name == "chunking":
        assert d["crc_errors"] == d["resync_bytes"] == d["drops"] == 0
    elif name == "stray_sof":
        assert d["resync_bytes"] > 0
        if emu.protocol == "gbl1":
            assert d["drops"] == 0  # the header CRC: a stray start byte costs no frame
    else:
        assert d["crc_errors"] + d["drops"] > 0


def test_feedback_stall_stops_motion_and_resumes_only_on_command(emu):
    faults = []
    link = connect(emu, on_fault=faults.append)
    stall_s = 0.6 if emu.protocol == "gbl1" else 1.6  # past the protocol's feedback timeout
    try:
        link.command_angles(math.radians(-10.0), 0.0)
        emu.request(f"stall {stall_s}")
        wait_for(lambda: link.health().reason == "feedback_timeout", 3.0, "no feedback_timeout")
        with pytest.raises(LinkUnhealthy, match="feedback_timeout"):
            link.command_angles(0.0, 0.0)
        wait_for(lambda: faults, 1.0, "no fault reported")  # by the control thread
        assert faults == ["feedback_timeout"]
        s = link.stats()
        assert s.unhealthy_events == 1 and math.isfinite(s.stop_latency_s)
        wait_for(lambda: link.health().healthy, 5.0, "not healthy again")
        # a stop was the last command; nothing is streamed until the caller commands again
        n0 = emu.truth()["rx_targets"]
        time.sleep(0.3)
        truth = emu.truth()
        assert truth["rx_targets"] == n0 and truth["history"][-1] == "rate"
        link.command_angles(math.radians(4.0), 0.0)
        assert link.wait_at(math.radians(4.0), 0.0, math.radians(0.05), 5.0)
    finally:
        link.close(shutdown=None)


def test_device_watchdog_holds_and_the_host_rearms_with_a_stop(emulators):
    """GBL1: with the device's watchdog (SET_CONFIG key 4) shorter than the host's message
    period, the device holds and sets flag 6; the link reports watchdog_tripped, drops the
    setpoint and re-arms with a stop, never the old target; motion resumes on command."""
    emu = emulators["gbl1"]
    faults = []
    slow = LinkSettings(control_hz=4.0, heartbeat_hz=4.0)  # a message every 250 ms
    link = connect(emu, settings=slow, on_fault=faults.append)
    try:
        link.command_angles(math.radians(-6.0), 0.0)
        assert link.wait_at(math.radians(-6.0), 0.0, math.radians(0.05), 5.0)
        link.set_config(gbl1.CFG_WATCHDOG_MS, 100.0)
        wait_for(lambda: "watchdog_tripped" in faults, 3.0, "no watchdog_tripped")
        assert faults[0] == "watchdog_tripped" and link.stats().last_fault == "watchdog_tripped"
        link.set_config(gbl1.CFG_WATCHDOG_MS, WATCHDOG_MS)
        wait_for(lambda: link.config_acks.get(gbl1.CFG_WATCHDOG_MS) == gbl1.ACK_OK, 2.0, "no ack")
        wait_for(lambda: link.health().healthy, 3.0, "not healthy again")
        truth = emu.truth()
        assert not truth["tripped"] and truth["history"][-1] == "rate"  # the re-arming stop
        assert abs(truth["yaw"] - math.radians(-6.0)) < math.radians(TOL_DEG)  # held there
        link.command_angles(math.radians(5.0), 0.0)
        assert link.wait_at(math.radians(5.0), 0.0, math.radians(0.05), 5.0)
    finally:
        link.set_config(gbl1.CFG_WATCHDOG_MS, WATCHDOG_MS)
        link.close(shutdown=None)


def test_unplug_reconnects_and_resumes_after_fresh_feedback(emu):
    link = connect(emu, settings=LinkSettings(backoff_s=(0.05, 0.4)))
    try:
        link.command_angles(math.radians(8.0), math.radians(2.0))
        emu.request("unplug 0.8")
        wait_for(lambda: link.health().reason == "port_failed", 3.0, "no port_failed")
        with pytest.raises(LinkUnhealthy, match="port_failed"):
            link.command_angles(0.0, 0.0)
        emu.wait_event("plugged", 5.0)
        wait_for(lambda: link.health().healthy, 10.0, "no reconnect")
        assert link.stats().reconnects == 1 and link.stats().last_fault == "port_failed"
        link.command_angles(math.radians(-6.0), math.radians(1.0))
        assert link.wait_at(math.radians(-6.0), math.radians(1.0), math.radians(0.05), 5.0)
    finally:
        link.close(shutdown=None)


def test_host_limits_are_enforced_below_the_devices(emu):
    limits = JointLimits.from_degrees((-30.0, 30.0), (-5.0, 40.0), 90.0)
    link = connect(emu, limits=limits)
    try:
        assert link.limits.yaw_rad == pytest.approx((math.radians(-30), math.radians(30)))
        with pytest.raises(TargetError, match=r"yaw_rad=0\.698132 is outside the limits"):
            link.command_angles(math.radians(40.0), 0.0)
        with pytest.raises(TargetError, match="must be finite"):
            link.command_angles(math.nan, 0.0)
        with pytest.raises(TargetError, match="exceeds max_rate_rad_s"):
            link.command_rates(math.radians(100.0), 0.0)
        link.command_angles(math.radians(-25.0), 0.0)
        assert link.wait_at(math.radians(-25.0), 0.0, math.radians(0.05), 5.0)
        link.command_rates(math.radians(80.0), 0.0)  # toward the host's +30 deg stop
        wait_for(lambda: link.feedback(1).yaw_rad[0] > math.radians(29.0), 5.0, "no slew")
        time.sleep(0.5)
        fb = link.feedback()
        recent = fb.t_rx_ns > fb.t_rx_ns[-1] - 2e9
        assert np.max(fb.yaw_rad[recent]) < math.radians(30.0 + TOL_DEG)
        assert np.max(np.abs(fb.yaw_rate_rad_s[recent])) < math.radians(90.0) * 1.1
    finally:
        link.close(shutdown=None)


def test_sigint_parks_and_close_can_relax(emu):
    link = connect(emu, settings=LinkSettings(park_rad=(math.radians(3.0), math.radians(2.0))))
    link.command_angles(math.radians(-12.0), math.radians(6.0))
    with pytest.raises(KeyboardInterrupt), link.handling_signals():
        signal.raise_signal(signal.SIGINT)
    truth = emu.truth()
    assert abs(truth["yaw"] - math.radians(3.0)) < math.radians(TOL_DEG)
    assert abs(truth["pitch"] - math.radians(2.0)) < math.radians(TOL_DEG)
    assert link.health().reason == "closed"
    link = connect(emu, settings=LinkSettings(shutdown="relax"))
    link.close()
    wait_for(lambda: emu.truth()["mode"] == "relaxed", 2.0, "not relaxed")
