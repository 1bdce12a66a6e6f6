"""The GBL1 host link: :class:`~er_core.gimbal.link.GimbalLink` speaking the native protocol.

Health per the protocol: unhealthy when no FEEDBACK arrived for max(3 feedback periods,
100 ms) or when FEEDBACK flags 2 (encoder error), 3 (motor error) or 6 (watchdog tripped)
are set. With a finite host ``max_rate_rad_s`` the handshake also asks the device to cap its
own rate (SET_CONFIG key 2); the host's setpoint ramp enforces it either way.
"""

from __future__ import annotations

import math
import time

from er_core.gimbal import gbl1
from er_core.gimbal.link import GimbalLink
from er_core.gimbal.types import DeviceInfo, JointLimits

STATES = {
    gbl1.STATE_IDLE: "idle",
    gbl1.STATE_ACTIVE: "active",
    gbl1.STATE_FAULT: "fault",
    gbl1.STATE_RELAXED: "relaxed",
}
MODES = {
    "angle": gbl1.MODE_ANGLE,
    "angle_ff": gbl1.MODE_ANGLE_FF,
    "stop": gbl1.MODE_RATE,
    "relax": gbl1.MODE_RELAX,
}


class Gbl1Link(GimbalLink):
    """A GBL1 gimbal (see :class:`~er_core.gimbal.link.GimbalLink` for the arguments)."""

    PROTOCOL = "gbl1"

    def __init__(self, port: str, **kwargs) -> None:
        super().__init__(port, **kwargs)
        self.decoder = gbl1.FrameDecoder()
        self.encoder = gbl1.Encoder()
        self.config_acks: dict[int, int] = {}  # key -> CONFIG_ACK status
        self._cmd_seq = 0
        self._feedback_hz = 0.0

    # encoding ------------------------------------------------------------------------
    def send(self, msg: gbl1.Message) -> None:
        """Frame and send one message (the seq counter is this link's)."""
        with self._write_lock:  # seq order on the wire = encoding order
            self._write(self.encoder.encode(msg))

    def _send_setpoint(
        self, mode: str, angle: tuple[float, float], ff: tuple[float, float]
    ) -> None:
        nan = math.nan
        if mode == "angle":
            ff = (nan, nan)
        elif mode in ("stop", "relax"):
            angle = (nan, nan)
            ff = (0.0, 0.0) if mode == "stop" else (nan, nan)
        self._cmd_seq = (self._cmd_seq + 1) & 0xFFFF
        self.send(gbl1.SetTarget(self._cmd_seq, MODES[mode], *angle, *ff))

    def _send_heartbeat(self) -> None:
        st = self.decoder.stats
        self.send(
            gbl1.Heartbeat(
                self.host_time_us(),
                gbl1.STATE_ACTIVE,
                min(st.crc_errors, 0xFFFF),
                min(st.drops, 0xFFFF),
            )
        )

    def _send_info_request(self) -> None:
        self.send(gbl1.InfoRequest())

    def _send_time_request(self, req_id: int, t0_ns: int) -> None:
        self.send(gbl1.TimeReq(req_id, t0_ns))

    def set_config(self, key: int, value: float) -> None:
        """Send SET_CONFIG; the device's CONFIG_ACK lands in :attr:`config_acks`."""
        self.config_acks.pop(key, None)
        self.send(gbl1.SetConfig(key, value))

    @staticmethod
    def host_time_us() -> int:
        return time.monotonic_ns() // 1000

    # decoding ------------------------------------------------------------------------
    def _on_open(self) -> None:
        self.decoder.reset()

    def _handle(self, data: bytes, t_rx_ns: int) -> None:
        for _, msg in self.decoder.messages(data):
            if isinstance(msg, gbl1.Feedback):
                self._on_feedback(
                    (
                        msg.t_sample_us,
                        t_rx_ns,
                        msg.yaw,
                        msg.pitch,
                        msg.yaw_rate,
                        msg.pitch_rate,
                        msg.flags,
                    )
                )
            elif isinstance(msg, gbl1.TimeResp):
                self._on_time_response(msg.req_id, msg.t1_rx_us, msg.t2_tx_us, t_rx_ns)
            elif isinstance(msg, gbl1.Heartbeat):
                self._on_device_state(
                    STATES.get(msg.state, "unknown"), msg.rx_crc_errors, msg.rx_drops
                )
            elif isinstance(msg, gbl1.Info):
                self._on_info_msg(msg)
            elif isinstance(msg, gbl1.SyncPulse):
                self.pulses.append((msg.pulse_index, msg.t_edge_us, msg.polarity))
            elif isinstance(msg, gbl1.ConfigAck):
                self.config_acks[msg.key] = msg.status

    def _on_info_msg(self, msg: gbl1.Info) -> None:
        if msg.proto_ver != gbl1.PROTO_VERSION:
            self._port_error = f"device speaks GBL proto_ver {msg.proto_ver}, host knows 1"
            return
        self._feedback_hz = float(msg.feedback_hz)
        limits = JointLimits((msg.yaw_min, msg.yaw_max), (msg.pitch_min, msg.pitch_max))
        self._on_info(DeviceInfo("gbl1", limits, float(msg.feedback_hz), msg.fw_ver, msg.caps))

    def _after_handshake(self) -> None:
        if self.host_limits is not None and math.isfinite(self.host_limits.max_rate_rad_s):
            self.set_config(gbl1.CFG_MAX_RATE, self.host_limits.max_rate_rad_s)

    def _fault_reason(self, flags: int) -> str | None:
        for bit, name in gbl1.FAULT_FLAGS.items():
            if flags & bit:
                return name
        return None

    def _feedback_timeout_s(self) -> float:
        hz = self._feedback_hz
        return max(3.0 / hz, 0.1) if hz > 0 else 0.1

    def _decoder_counts(self) -> dict[str, int]:
        st = self.decoder.stats
        return dict(
            frames_rx=st.frames,
            bytes_rx=st.bytes,
            crc_errors=st.crc_errors,
            resync_bytes=st.resync_bytes,
            drops=st.drops,
            unknown=st.unknown,
        )
