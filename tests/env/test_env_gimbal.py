"""The gimbal backend against the device emulator in another process (GBL1 over a pty), and
the sim event source (hardware in the loop) against the synthetic world itself."""

from __future__ import annotations

import math

import numpy as np
import pytest
import torch

from er_core.gimbal import TargetError
from er_core.sim import SyntheticWorld
from er_core.sim.gimbal import FollowedGimbal
from er_env import ScanEnv
from er_env.sources import SimSource, open_source
from tests.gimbal.gimbal_emulator_proc import EmulatorProc

torch.set_num_threads(1)


@pytest.fixture(scope="module")
def emu(tmp_path_factory):
    proc = EmulatorProc(tmp_path_factory.mktemp("emu"), "gbl1")
    yield proc
    proc.close()


def test_the_world_renders_the_same_events_for_a_followed_gimbal():
    """A world whose gimbal follows the true angles of another world's gimbal model emits
    exactly that world's events (the encoder noise has its own stream)."""
    a, b = SyntheticWorld("default", rng=0), SyntheticWorld("default", rng=0)
    a.reset(11)
    b.reset(11)
    b.gimbal = FollowedGimbal(a.gimbal.period_us, *a.gimbal.angles)
    a.command(math.radians(3.0), math.radians(2.0))
    for _ in range(3):
        sa = a.step(100_000)
        b.gimbal.follow(sa.record.true_angles_rad)
        sb = b.step(100_000)
        np.testing.assert_array_equal(sa.events, sb.events)
        np.testing.assert_array_equal(sb.feedback_rad, sa.record.true_angles_rad)
    assert sa.events.size > 1000


def test_the_gimbal_env_closes_the_loop_through_the_device(emu):
    env = ScanEnv("scan", binning=4, backend="gimbal", protocol="gbl1", port=emu.port)
    try:
        obs, _ = env.reset(seed=3)
        tile = 10
        for _ in range(8):
            obs, _, _, trunc, info = env.step(tile)
            assert not trunc and info["link"]["healthy"]
            assert env.observation_space.contains(obs)
        target = env.action.target(tile, env.gimbal)
        truth = emu.truth()
        assert truth["yaw"] == pytest.approx(target[0], abs=math.radians(0.1))
        assert truth["pitch"] == pytest.approx(target[1], abs=math.radians(0.1))
        frame = env.last_frame
        assert frame.events.size > 0 and frame.t1_us - frame.t0_us == 100_000
        assert env.gimbal.yaw_rad == pytest.approx(target[0], abs=math.radians(0.1))
        assert info["link"]["crc_errors"] == 0 and info["link"]["late_ms"] >= 0
        with pytest.raises(TargetError):
            env.backend.command(math.nan, 0.0)
        with pytest.raises(TargetError):
            env.backend.command(math.radians(400.0), 0.0)
        # the device stops answering: the window of the fault truncates the episode
        emu.request("stall 1.0")
        for _ in range(15):
            _, _, _, trunc, info = env.step(tile)
            if trunc:
                break
        assert trunc and info["stop"] == "link: feedback_timeout"
    finally:
        env.close()


def test_sources_name_what_is_wrong():
    with pytest.raises(ValueError, match=r"source 'tv': expected sim, replay:REC or camera"):
        open_source("tv")
    with pytest.raises(ImportError, match=r"camera:metavision needs the Metavision SDK"):
        open_source("camera:metavision", hfov_deg=10.0)
    with pytest.raises(ValueError, match=r"camera plugin 'webcam' is not one of"):
        open_source("camera:webcam")
    assert isinstance(open_source("sim", binning=4), SimSource)
