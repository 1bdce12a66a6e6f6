"""The protocol halves of the device emulator (:mod:`er_core.gimbal.emulator`).

:class:`Gbl1Device` implements the device side of GBL1 as the protocol page prescribes:
INFO on boot and on an empty INFO, HEARTBEAT at 10 Hz, FEEDBACK at every dynamics sample
(stamped with the sample's device time), TIME_RESP with t1 at reception and t2 at
transmission, SYNC_PULSE edges, SET_CONFIG, the watchdog flag and state.
:class:`MavlinkDevice` is a MAVLink Gimbal Protocol v2 *gimbal device* (component 154):
HEARTBEAT at 1 Hz, GIMBAL_DEVICE_INFORMATION on REQUEST_MESSAGE, SET_MESSAGE_INTERVAL for
the status, GIMBAL_DEVICE_SET_ATTITUDE in (angle or rates, RETRACT relaxes),
GIMBAL_DEVICE_ATTITUDE_STATUS out, and TIMESYNC answers.
"""

from __future__ import annotations

import math
from typing import Any, TextIO

import numpy as np

from er_core.gimbal import gbl1
from er_core.gimbal.emulator import Emulator, EmulatorConfig, Faults
from er_core.gimbal.mavlink import (
    CAP_HAS_PITCH,
    CAP_HAS_YAW,
    FLAG_RETRACT,
    FLAG_YAW_IN_VEHICLE_FRAME,
    import_mavlink,
    quat_to_yaw_pitch,
    yaw_pitch_to_quat,
)

MAV_COMP_ID_GIMBAL = 154


class Gbl1Device:
    sof = gbl1.SOF

    def __init__(self, emu: Emulator) -> None:
        self.emu = emu
        self.decoder = gbl1.FrameDecoder()
        self.encoder = gbl1.Encoder()
        self.next_heartbeat_us = 0

    def frame(self, msg: gbl1.Message) -> bytes:
        return self.encoder.encode(msg)

    def info(self) -> gbl1.Info:
        lim = self.emu.drive.limits
        caps = gbl1.CAP_YAW | gbl1.CAP_PITCH | (gbl1.CAP_TRIGGER_OUT if self.emu.cfg.sync_hz else 0)
        return gbl1.Info(
            gbl1.PROTO_VERSION,
            0x0100,
            int(self.emu.cfg.feedback_hz),
            *(float(v) for v in lim.ravel()),
            caps,
        )

    def boot(self) -> None:
        self.emu.send(self.frame(self.info()))

    def on_bytes(self, data: bytes) -> None:
        t1 = self.emu.clock.now_us()
        for _, msg in self.decoder.messages(data):
            self.handle(msg, t1)

    def handle(self, msg: gbl1.Message, t1_us: int) -> None:
        emu = self.emu
        if isinstance(msg, gbl1.SetTarget):
            self.set_target(msg)
        elif isinstance(msg, gbl1.Heartbeat):
            emu.host_alive()
        elif isinstance(msg, gbl1.InfoRequest):
            emu.send(self.frame(self.info()))
        elif isinstance(msg, gbl1.TimeReq):
            t2 = emu.clock.now_us()
            emu.send(self.frame(gbl1.TimeResp(msg.req_id, msg.t0_host_ns, t1_us, t2)))
        elif isinstance(msg, gbl1.SetConfig):
            emu.send(self.frame(gbl1.ConfigAck(msg.key, self.set_config(msg.key, msg.value))))

    def set_target(self, msg: gbl1.SetTarget) -> None:
        emu = self.emu
        if msg.mode in (gbl1.MODE_ANGLE, gbl1.MODE_ANGLE_FF):
            if math.isfinite(msg.yaw) and math.isfinite(msg.pitch):
                mode = "angle" if msg.mode == gbl1.MODE_ANGLE else "angle_ff"
                emu.target_angle(msg.yaw, msg.pitch, msg.cmd_seq, mode)
        elif msg.mode == gbl1.MODE_RATE:
            emu.target_rate(msg.yaw_rate, msg.pitch_rate, msg.cmd_seq)
        elif msg.mode == gbl1.MODE_RELAX:
            emu.relax(msg.cmd_seq)

    def set_config(self, key: int, value: float) -> int:
        m = self.emu.drive.model
        if key == gbl1.CFG_MAX_RATE:
            if not value > 0:
                return gbl1.ACK_OUT_OF_RANGE
            m.vmax = min(value, math.radians(self.emu.cfg.gimbal.max_rate_deg_s))
        elif key == gbl1.CFG_MAX_ACCEL:
            if not value > 0:
                return gbl1.ACK_OUT_OF_RANGE
            m.amax = value
        elif key == gbl1.CFG_WATCHDOG_MS:
            if not 50 <= value <= 10_000:
                return gbl1.ACK_OUT_OF_RANGE
            self.emu.watchdog_ms = value
        else:  # feedback_hz is fixed by the dynamics' sample rate here
            return gbl1.ACK_UNKNOWN_KEY
        return gbl1.ACK_OK

    def flags(self, fb: np.ndarray) -> int:
        st, lim = self.emu.state, self.emu.drive.limits
        eps = 1e-4
        f = 0
        if fb[0] <= lim[0, 0] + eps or fb[0] >= lim[0, 1] - eps:
            f |= gbl1.FLAG_AT_YAW_LIMIT
        if fb[1] <= lim[1, 0] + eps or fb[1] >= lim[1, 1] - eps:
            f |= gbl1.FLAG_AT_PITCH_LIMIT
        if st.tripped:
            f |= gbl1.FLAG_WATCHDOG_TRIPPED
        if st.clamped:
            f |= gbl1.FLAG_TARGET_CLAMPED
        return f

    def on_sample(self, t_dev_us: int, fb: np.ndarray, rates: np.ndarray) -> None:
        if self.emu.stalled():
            return  # a stalled device makes no frames (no seq gap either)
        st = self.emu.state
        msg = gbl1.Feedback(
            t_dev_us,
            float(fb[0]),
            float(fb[1]),
            float(rates[0]),
            float(rates[1]),
            st.last_cmd_seq,
            self.flags(fb),
        )
        self.emu.send(self.frame(msg))

    def periodic(self, t_dev_us: int) -> None:
        if t_dev_us < self.next_heartbeat_us:
            return
        self.next_heartbeat_us = t_dev_us + 100_000
        st = self.emu.state
        state = (
            gbl1.STATE_RELAXED
            if st.tripped or st.mode == "relaxed"
            else (gbl1.STATE_ACTIVE if st.armed else gbl1.STATE_IDLE)
        )
        ds = self.decoder.stats
        self.emu.send(
            self.frame(
                gbl1.Heartbeat(t_dev_us, state, min(ds.crc_errors, 0xFFFF), min(ds.drops, 0xFFFF))
            )
        )

    def on_pulse(self, index: int, t_dev_us: int) -> None:
        self.emu.send(self.frame(gbl1.SyncPulse(index, t_dev_us, 1)))


class MavlinkDevice:
    sof = 0xFD  # MAVLink 2 start byte

    def __init__(self, emu: Emulator) -> None:
        self.emu = emu
        self.mavlink = import_mavlink()
        self.out = self.mavlink.MAVLink(None, srcSystem=1, srcComponent=MAV_COMP_ID_GIMBAL)
        self.parser = self.mavlink.MAVLink(None, srcSystem=1, srcComponent=MAV_COMP_ID_GIMBAL)
        self.parser.robust_parsing = True
        self.status_interval_us = 1e6 / emu.cfg.status_hz
        self.next_status_us = 0.0
        self.next_heartbeat_us = 0
        self.host: tuple[int, int] = (0, 0)

    def send(self, msg: Any, *, feedback: bool = False) -> None:
        if feedback and self.emu.stalled():
            return  # a stalled device makes no frames (no seq gap either)
        data = msg.pack(self.out)
        self.out.seq = (self.out.seq + 1) % 256  # pymavlink counts in send(), not pack()
        self.emu.send(data)

    def boot(self) -> None:
        self.periodic(self.emu.clock.now_us())

    def info(self) -> Any:
        lim = self.emu.drive.limits
        return self.out.gimbal_device_information_encode(
            self.emu.clock.now_us() // 1000,
            b"EventRadar",
            b"gimbal-emulator",
            b"",
            0x0100,
            0x0100,
            1,
            CAP_HAS_YAW | CAP_HAS_PITCH,
            0,
            0.0,
            0.0,
            float(lim[1, 0]),
            float(lim[1, 1]),
            float(lim[0, 0]),
            float(lim[0, 1]),
        )

    def on_bytes(self, data: bytes) -> None:
        t_us = self.emu.clock.now_us()
        for msg in self.parser.parse_buffer(data) or []:
            self.handle(msg, t_us)

    def handle(self, msg: Any, t_us: int) -> None:
        kind = msg.get_type()
        if kind == "HEARTBEAT":
            self.host = (msg.get_srcSystem(), msg.get_srcComponent())
            self.emu.host_alive()
        elif kind == "COMMAND_LONG":
            self.command(msg)
        elif kind == "GIMBAL_DEVICE_SET_ATTITUDE":
            self.set_attitude(msg)
        elif kind == "TIMESYNC" and msg.tc1 == 0 and self.emu.cfg.timesync:
            self.send(self.out.timesync_encode(self.emu.clock.now_us() * 1000, msg.ts1))

    def command(self, msg: Any) -> None:
        mv = self.mavlink
        ok = mv.MAV_RESULT_ACCEPTED
        if msg.command == mv.MAV_CMD_REQUEST_MESSAGE and int(msg.param1) == 283:
            self.send(self.out.command_ack_encode(msg.command, ok))
            self.send(self.info())
        elif msg.command == mv.MAV_CMD_SET_MESSAGE_INTERVAL and int(msg.param1) == 285:
            if msg.param2 > 0:
                self.status_interval_us = max(float(msg.param2), 1e6 / self.emu.cfg.feedback_hz)
            self.send(self.out.command_ack_encode(msg.command, ok))
        else:
            self.send(self.out.command_ack_encode(msg.command, mv.MAV_RESULT_UNSUPPORTED))

    def set_attitude(self, msg: Any) -> None:
        emu = self.emu
        emu.state.last_cmd_seq = (emu.state.last_cmd_seq + 1) & 0xFFFF
        seq = emu.state.last_cmd_seq
        if msg.flags & FLAG_RETRACT:
            emu.relax(seq)
            return
        q = list(msg.q)
        if all(math.isfinite(v) for v in q):
            yaw, pitch = quat_to_yaw_pitch(*q)
            emu.target_angle(yaw, pitch, seq)
        else:
            wy, wz = msg.angular_velocity_y, msg.angular_velocity_z
            if math.isfinite(wy) or math.isfinite(wz):
                emu.target_rate(
                    wz if math.isfinite(wz) else 0.0, wy if math.isfinite(wy) else 0.0, seq
                )

    def on_sample(self, t_dev_us: int, fb: np.ndarray, rates: np.ndarray) -> None:
        if t_dev_us < self.next_status_us:
            return
        self.next_status_us = max(self.next_status_us + self.status_interval_us, t_dev_us)
        st = self.emu.state
        flags = FLAG_YAW_IN_VEHICLE_FRAME | (FLAG_RETRACT if st.mode == "relaxed" else 0)
        q = yaw_pitch_to_quat(float(fb[0]), float(fb[1]))
        msg = self.out.gimbal_device_attitude_status_encode(
            self.host[0],
            self.host[1],
            (t_dev_us // 1000) & 0xFFFFFFFF,
            flags,
            q,
            0.0,
            float(rates[1]),
            float(rates[0]),
            0,
            math.nan,
            math.nan,
            0,
        )
        self.send(msg, feedback=True)

    def periodic(self, t_dev_us: int) -> None:
        if t_dev_us < self.next_heartbeat_us:
            return
        self.next_heartbeat_us = t_dev_us + 1_000_000
        mv = self.mavlink
        self.send(
            self.out.heartbeat_encode(
                mv.MAV_TYPE_GIMBAL, mv.MAV_AUTOPILOT_INVALID, 0, 0, mv.MAV_STATE_ACTIVE
            )
        )

    def on_pulse(self, index: int, t_dev_us: int) -> None:
        pass  # MAVLink has no trigger-edge message


DEVICES: dict[str, Any] = {"gbl1": Gbl1Device, "mavlink": MavlinkDevice}
"""Protocol halves by name."""


def make_emulator(
    cfg: EmulatorConfig,
    link: str | None = None,
    faults: Faults | None = None,
    out: TextIO | None = None,
) -> Emulator:
    """An emulator speaking ``cfg.protocol`` (see :class:`~er_core.gimbal.emulator.Emulator`).

    Raises:
        ImportError: MAVLink without pymavlink installed.
    """
    return Emulator(cfg, DEVICES[cfg.protocol], link=link, faults=faults, out=out)
