"""MAVLink Gimbal Protocol v2, gimbal-device message set, through pymavlink (optional).

The host acts as the gimbal *manager* and talks to the *device* directly (what ArduPilot's
MNT_TYPE 6 driver does): it waits for the device's HEARTBEAT (type 26, MAV_TYPE_GIMBAL),
asks for GIMBAL_DEVICE_INFORMATION with MAV_CMD_REQUEST_MESSAGE (once a second until it
comes), sets the ATTITUDE_STATUS rate with MAV_CMD_SET_MESSAGE_INTERVAL, streams
GIMBAL_DEVICE_SET_ATTITUDE with yaw in the vehicle frame (= the mount base on a tripod),
reads GIMBAL_DEVICE_ATTITUDE_STATUS and syncs clocks with TIMESYNC where the device answers
(else from the status stamps' lower envelope, see :class:`~er_core.gimbal.clock.ClockSync`).
Unhealthy after 1 s without status or when the ENCODER, POWER, MOTOR, SOFTWARE or COMMS
failure flags are set (ArduPilot's rule).

Design notes. Attitudes travel as quaternions (w, x, y, z; FRD/NED, pitch + up, yaw +
right). A 2-DoF gimbal has no roll, so the quaternion is the ZYX one with roll 0 and the
decode uses the 2-DoF-exact formula ``a = atan2(z - x, w + y)``,
``b = atan2(y cos a - x sin a, w cos a + z sin a)``, yaw = 2a, pitch = 2b, which stays
exact at the zenith where the generic Euler decode is singular (valid for pitch in
(-90, +90] deg). Status stamps are milliseconds (``time_boot_ms``): coarse, but mapped
through the TIMESYNC fit like GBL1's microseconds. pymavlink's parser drops the whole
claimed length after a bad frame (no header CRC), so a stray 0xFD costs frames here that
GBL1 would not lose; those show up as ``drops`` and ``crc_errors``, not as a dead link.
"""

from __future__ import annotations

import math
from typing import Any

from er_core.gimbal.link import GimbalLink
from er_core.gimbal.types import DeviceInfo, JointLimits

# GIMBAL_DEVICE_FLAGS
FLAG_RETRACT = 1
FLAG_NEUTRAL = 2
FLAG_YAW_IN_VEHICLE_FRAME = 32
# GIMBAL_DEVICE_CAP_FLAGS
CAP_HAS_PITCH = 32
CAP_HAS_YAW = 256
# GIMBAL_DEVICE_ERROR_FLAGS that make the link unhealthy
FAILURE_FLAGS = {8: "encoder", 16: "power", 32: "motor", 64: "software", 128: "comms"}
MSG_ID_INFORMATION = 283
MSG_ID_ATTITUDE_STATUS = 285
MAV_COMP_ID_ONBOARD_COMPUTER = 191
STATUS_TIMEOUT_S = 1.0


def import_mavlink() -> Any:
    """pymavlink's MAVLink 2 ``common`` dialect, or an ImportError saying what to install."""
    try:
        from pymavlink.dialects.v20 import common
    except ImportError as exc:
        raise ImportError(
            "the MAVLink gimbal protocol needs pymavlink: pip install 'eventradar[mavlink]' "
            "(or: pip install 'pymavlink>=2.4,<2.5')"
        ) from exc
    return common


def yaw_pitch_to_quat(yaw_rad: float, pitch_rad: float) -> tuple[float, float, float, float]:
    """(w, x, y, z) of the ZYX rotation with roll 0 (ArduPilot's ``from_euler(0, p, y)``)."""
    ca, sa = math.cos(0.5 * yaw_rad), math.sin(0.5 * yaw_rad)
    cb, sb = math.cos(0.5 * pitch_rad), math.sin(0.5 * pitch_rad)
    return (ca * cb, -sa * sb, ca * sb, sa * cb)


def quat_to_yaw_pitch(w: float, x: float, y: float, z: float) -> tuple[float, float]:
    """Yaw, pitch [rad] of a roll-free (w, x, y, z), exact up to the zenith (2-DoF decode)."""
    a = math.atan2(z - x, w + y)
    ca, sa = math.cos(a), math.sin(a)
    b = math.atan2(y * ca - x * sa, w * ca + z * sa)
    yaw = 2.0 * a
    if yaw > math.pi:  # a quaternion and its negative are one rotation
        yaw -= 2.0 * math.pi
    elif yaw <= -math.pi:
        yaw += 2.0 * math.pi
    return yaw, 2.0 * b


class MavlinkLink(GimbalLink):
    """A MAVLink Gimbal Protocol v2 gimbal device (arguments: :class:`GimbalLink`, plus
    ``status_hz``, the ATTITUDE_STATUS rate asked for, and ``sysid`` of this host).

    Raises:
        ImportError: pymavlink is not installed (the message names the extra).
    """

    PROTOCOL = "mavlink"

    def __init__(self, port: str, *, status_hz: float = 100.0, sysid: int = 1, **kwargs) -> None:
        self.mv = import_mavlink()
        super().__init__(port, **kwargs)
        if not 0 < status_hz <= 1000:
            raise ValueError(f"status_hz={status_hz} must be in (0, 1000]")
        self.status_hz = status_hz
        self.tx = self.mv.MAVLink(None, srcSystem=sysid, srcComponent=MAV_COMP_ID_ONBOARD_COMPUTER)
        self._new_parser()
        self.device: tuple[int, int] | None = None  # (sysid, compid) from its HEARTBEAT
        self._t0_to_req: dict[int, int] = {}
        self._counts_rx = dict(
            frames_rx=0, bytes_rx=0, crc_errors=0, resync_bytes=0, drops=0, unknown=0
        )
        self._seqs: dict[tuple[int, int], int] = {}

    def _new_parser(self) -> None:
        self.rx = self.mv.MAVLink(None, srcSystem=255, srcComponent=0)
        self.rx.robust_parsing = True

    # encoding ------------------------------------------------------------------------
    def send(self, msg: Any) -> None:
        with self._write_lock:  # seq order on the wire = packing order
            data = msg.pack(self.tx)
            self.tx.seq = (self.tx.seq + 1) % 256  # pymavlink counts in send(), not pack()
            self._write(data)

    def _target(self) -> tuple[int, int]:
        return self.device or (0, 0)

    def _send_setpoint(
        self, mode: str, angle: tuple[float, float], ff: tuple[float, float]
    ) -> None:
        nan = math.nan
        flags = FLAG_YAW_IN_VEHICLE_FRAME
        q: tuple[float, ...] = (nan, nan, nan, nan)
        w = (nan, nan, nan)
        if mode in ("angle", "angle_ff"):
            q = yaw_pitch_to_quat(*angle)
            if mode == "angle_ff":
                w = (0.0, ff[1], ff[0])
        elif mode == "stop":
            w = (0.0, 0.0, 0.0)
        elif mode == "relax":
            flags |= FLAG_RETRACT
        self.send(self.tx.gimbal_device_set_attitude_encode(*self._target(), flags, q, *w))

    def _send_heartbeat(self) -> None:
        mv = self.mv
        self.send(
            self.tx.heartbeat_encode(
                mv.MAV_TYPE_ONBOARD_CONTROLLER, mv.MAV_AUTOPILOT_INVALID, 0, 0, mv.MAV_STATE_ACTIVE
            )
        )

    def _command(self, command: int, p1: float, p2: float = 0.0) -> None:
        self.send(self.tx.command_long_encode(*self._target(), command, 0, p1, p2, 0, 0, 0, 0, 0))

    def _send_info_request(self) -> None:
        if self.device is not None:  # the device's HEARTBEAT first: it says who to ask
            self._command(self.mv.MAV_CMD_REQUEST_MESSAGE, MSG_ID_INFORMATION)

    def _send_time_request(self, req_id: int, t0_ns: int) -> None:
        self._t0_to_req[t0_ns] = req_id
        if len(self._t0_to_req) > 256:
            self._t0_to_req.pop(next(iter(self._t0_to_req)))
        self.send(self.tx.timesync_encode(0, t0_ns))

    def _after_handshake(self) -> None:
        self._command(
            self.mv.MAV_CMD_SET_MESSAGE_INTERVAL, MSG_ID_ATTITUDE_STATUS, 1e6 / self.status_hz
        )

    # decoding ------------------------------------------------------------------------
    def _on_open(self) -> None:
        self._new_parser()
        self._seqs.clear()

    def _handle(self, data: bytes, t_rx_ns: int) -> None:
        c = self._counts_rx
        c["bytes_rx"] += len(data)
        for msg in self.rx.parse_buffer(data) or []:
            kind = msg.get_type()
            if kind == "BAD_DATA":
                c["crc_errors"] += "CRC" in str(getattr(msg, "reason", ""))
                c["resync_bytes"] += len(getattr(msg, "data", b""))
                continue
            c["frames_rx"] += 1
            self._count_seq(msg)
            self._dispatch(kind, msg, t_rx_ns)

    def _count_seq(self, msg: Any) -> None:
        key = (msg.get_srcSystem(), msg.get_srcComponent())
        seq = msg.get_seq()
        last = self._seqs.get(key)
        if last is not None:
            self._counts_rx["drops"] += (seq - last - 1) & 0xFF
        self._seqs[key] = seq

    def _dispatch(self, kind: str, msg: Any, t_rx_ns: int) -> None:
        if kind == "GIMBAL_DEVICE_ATTITUDE_STATUS":
            self._on_status(msg, t_rx_ns)
        elif kind == "HEARTBEAT" and msg.type == self.mv.MAV_TYPE_GIMBAL:
            if self.device is None:
                self.device = (msg.get_srcSystem(), msg.get_srcComponent())
                self._next["info"] = 0
            states = {
                self.mv.MAV_STATE_ACTIVE: "active",
                self.mv.MAV_STATE_STANDBY: "idle",
                self.mv.MAV_STATE_CRITICAL: "fault",
            }
            self._on_device_state(states.get(msg.system_status, "unknown"))
        elif kind == "GIMBAL_DEVICE_INFORMATION":
            self._on_information(msg)
        elif kind == "TIMESYNC" and msg.tc1 != 0:
            req = self._t0_to_req.pop(msg.ts1, None)
            if req is not None:
                t_dev_us = msg.tc1 / 1e3
                self._on_time_response(req, t_dev_us, t_dev_us, t_rx_ns)
        elif kind.startswith("UNKNOWN"):
            self._counts_rx["unknown"] += 1

    def _on_status(self, msg: Any, t_rx_ns: int) -> None:
        q = list(msg.q)
        if not all(math.isfinite(v) for v in q):
            return
        yaw, pitch = quat_to_yaw_pitch(*q)
        wy, wz = msg.angular_velocity_y, msg.angular_velocity_z
        t_dev_us = int(msg.time_boot_ms) * 1000
        flags = int(msg.failure_flags) | (int(msg.flags) << 16)
        self._on_feedback(
            (
                t_dev_us,
                t_rx_ns,
                yaw,
                pitch,
                wz if math.isfinite(wz) else 0.0,
                wy if math.isfinite(wy) else 0.0,
                flags,
            )
        )
        self.clock.add_one_way(t_dev_us, t_rx_ns / 1e3)

    def _on_information(self, msg: Any) -> None:
        def rng(lo: float, hi: float, default: float) -> tuple[float, float]:
            ok = math.isfinite(lo) and math.isfinite(hi) and lo < hi
            return (lo, hi) if ok else (-default, default)

        limits = JointLimits(
            rng(msg.yaw_min, msg.yaw_max, math.pi), rng(msg.pitch_min, msg.pitch_max, math.pi / 2)
        )
        name = msg.model_name if isinstance(msg.model_name, str) else msg.model_name.decode()
        self._on_info(
            DeviceInfo(
                "mavlink",
                limits,
                self.status_hz,
                int(msg.firmware_version),
                int(msg.cap_flags),
                name,
            )
        )

    def _fault_reason(self, flags: int) -> str | None:
        names = [n for bit, n in FAILURE_FLAGS.items() if flags & bit]
        return "failure:" + ",".join(names) if names else None

    def _feedback_timeout_s(self) -> float:
        return STATUS_TIMEOUT_S

    def _decoder_counts(self) -> dict[str, int]:
        return dict(self._counts_rx)
