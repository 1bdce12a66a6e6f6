"""The host side of a gimbal link, protocol-independent: port, threads, health, safety.

A :class:`GimbalLink` owns one serial port (``serial.serial_for_url``: a device path, a pty,
``socket://``, ``loop://``) and two threads. The *reader* blocks on the port, stamps every
read with ``time.monotonic_ns()`` and hands the bytes to the protocol's decoder; when the
port raises it closes it and re-opens it with exponential backoff. The *control* thread
ticks every 5 ms: it evaluates the health, streams the current setpoint at ``control_hz``,
sends heartbeats, asks for the device's INFO until it has it, and runs the time-sync bursts.
The protocol subclasses (:mod:`er_core.gimbal.gbl1_link`, :mod:`er_core.gimbal.mavlink`)
only encode, decode and say what their flags mean.

Design notes (safety). Nothing reaches the wire unchecked: :meth:`GimbalLink.command_angles`
and :meth:`GimbalLink.command_rates` refuse a NaN or a value outside the effective limits
(the host's ``limits`` intersected with the device's) with a :class:`TargetError` before
anything is sent, and refuse any motion while the link is unhealthy
(:class:`LinkUnhealthy`). Rates never go to the device as bare rates: the host integrates
them into an angle setpoint clamped to the limits (sent with the rate as feed-forward), and
with a finite host ``max_rate_rad_s`` an angle goal is approached by a setpoint ramp at that
rate, so the host's limits hold whatever the device does with its own. When the health
turns bad, the same control tick that sees it sends one *stop* (hold where you are) and
drops the setpoint: motion resumes only when the caller commands again, after fresh
feedback. Heartbeats continue while unhealthy so the device's watchdog only trips when the
host is really gone; a tripped watchdog is re-armed with a stop, never with the old target.
"""

from __future__ import annotations

import contextlib
import math
import signal
import threading
import time
from collections import deque
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from typing import Any, ClassVar, Literal

import numpy as np

from er_core.gimbal.clock import ClockSync, SyncSample
from er_core.gimbal.types import (
    DeviceInfo,
    FeedbackBuffer,
    FeedbackSamples,
    Health,
    JointLimits,
    LinkError,
    LinkStats,
    LinkUnhealthy,
)

TICK_S = 0.005  # control-thread period [s]
Shutdown = Literal["park", "relax"]


@dataclass(frozen=True)
class LinkSettings:
    """Timing and shutdown behaviour of a link (all have working defaults)."""

    baudrate: int = 115_200  # ignored by ptys, sockets and USB CDC
    control_hz: float = 50.0  # setpoint stream rate [Hz]
    heartbeat_hz: float = 10.0  # [Hz]
    sync_period_s: float = 1.0  # one time-sync burst per period [s]
    sync_burst: int = 8  # exchanges per burst
    connect_timeout_s: float = 5.0  # handshake (INFO + first feedback + first burst) [s]
    backoff_s: tuple[float, float] = (0.05, 2.0)  # reconnect delay: first, cap [s]
    shutdown: Shutdown = "park"  # on close / SIGINT / SIGTERM: park (hold at park_rad) or relax
    park_rad: tuple[float, float] = (0.0, 0.0)  # park attitude (clipped into the limits) [rad]
    park_timeout_s: float = 10.0  # [s]

    def __post_init__(self) -> None:
        for name in ("control_hz", "heartbeat_hz", "sync_period_s", "connect_timeout_s"):
            if not getattr(self, name) > 0:
                raise ValueError(f"{name}={getattr(self, name)} must be > 0")
        if self.shutdown not in ("park", "relax"):
            raise ValueError(f"shutdown={self.shutdown!r} must be 'park' or 'relax'")
        if self.sync_burst < 1:
            raise ValueError(f"sync_burst={self.sync_burst} must be >= 1")


@dataclass
class Setpoint:
    """What the control thread streams: a goal, the ramped angle sent, a feed-forward rate."""

    kind: Literal["angle", "rate"]
    goal: tuple[float, float]  # angle goal [rad] or rates [rad/s]
    angle: tuple[float, float]  # the setpoint sent now [rad]
    ff: tuple[float, float] = (0.0, 0.0)  # feed-forward rate sent with it [rad/s]
    t_ns: int = 0  # when ``angle`` was last advanced


class GimbalLink:
    """A gimbal over a serial port; subclasses speak one protocol.

    Args:
        port: a pyserial URL (``/dev/ttyACM0``, a pty path, ``socket://host:port``...).
        limits: host limits, enforced below the device's (``None``: the device's only).
        settings: timing and shutdown; :class:`LinkSettings` defaults otherwise.
        on_fault: called (from the control thread) with the reason of every healthy ->
            unhealthy transition, after the stop was sent.
    """

    PROTOCOL: ClassVar[str] = ""

    def __init__(
        self,
        port: str,
        *,
        limits: JointLimits | None = None,
        settings: LinkSettings | None = None,
        on_fault: Callable[[str], None] | None = None,
    ) -> None:
        if not isinstance(port, str) or not port:
            raise ValueError(f"port={port!r} must be a non-empty pyserial URL or path")
        self.port = port
        self.host_limits = limits
        self.settings = settings or LinkSettings()
        self.on_fault = on_fault
        self.info: DeviceInfo | None = None
        self.limits: JointLimits | None = limits  # effective, once the device told its own
        self.buffer = FeedbackBuffer()
        self.clock = ClockSync()
        self.pulses: deque[tuple[int, int, int]] = deque(maxlen=10_000)  # SYNC_PULSE edges
        self.serial: Any = None
        self._write_lock = threading.RLock()  # re-entrant: a signal handler may write
        self._lock = threading.RLock()
        self._stop = threading.Event()
        self._threads: list[threading.Thread] = []
        self._closed = False
        self._handshaken = False
        self._fresh_after_ns = 0
        self._last_fb_ns = 0
        self._last_flags = 0
        self._device_state = "unknown"
        self._device_rx = (0, 0)
        self._setpoint: Setpoint | None = None
        self._reason = ("connecting", time.monotonic_ns())
        self._was_healthy = False
        self._counts = dict(
            frames_tx=0, feedback=0, reconnects=0, unhealthy_events=0, internal_errors=0
        )
        self.last_error = ""  # the newest exception a link thread survived
        self._last_fault = ""
        self._stop_latency_s = float("nan")
        self._next = dict(stream=0, heartbeat=0, info=0, sync=0, rearm=0)
        self._burst: dict[int, int] = {}  # req_id -> t0 host ns of the burst in flight
        self._burst_deadline = 0
        self._burst_sending = False
        self._req_id = 0
        self._open_error = ""
        self._port_error = ""

    # ------------------------------------------------------------------ protocol hooks
    def _handle(self, data: bytes, t_rx_ns: int) -> None:
        raise NotImplementedError

    def _send_setpoint(
        self, mode: str, angle: tuple[float, float], ff: tuple[float, float]
    ) -> None:
        """``mode``: "angle" (ff unused), "angle_ff", "stop" (hold where you are), "relax"."""
        raise NotImplementedError

    def _send_heartbeat(self) -> None:
        raise NotImplementedError

    def _send_info_request(self) -> None:
        raise NotImplementedError

    def _send_time_request(self, req_id: int, t0_ns: int) -> None:
        raise NotImplementedError

    def _fault_reason(self, flags: int) -> str | None:
        raise NotImplementedError

    def _feedback_timeout_s(self) -> float:
        raise NotImplementedError

    def _decoder_counts(self) -> dict[str, int]:
        """frames_rx, bytes_rx, crc_errors, resync_bytes, drops, unknown."""
        raise NotImplementedError

    def _on_open(self) -> None:
        """A port was (re)opened: reset the decoder."""

    def _after_handshake(self) -> None:
        """The device's INFO arrived (first time or after a reconnect)."""

    # ------------------------------------------------------------------ called by subclasses
    def _write(self, frame: bytes) -> None:
        with self._write_lock:
            ser = self.serial
            if ser is None:
                return
            try:
                ser.write(frame)
            except (OSError, ValueError, TypeError, AttributeError) as exc:
                self._port_failed(exc)
                return
            self._counts["frames_tx"] += 1

    def _on_info(self, info: DeviceInfo) -> None:
        with self._lock:
            self.info = info
            self.limits = (
                info.limits if self.host_limits is None else self.host_limits.intersect(info.limits)
            )
            first = not self._handshaken
            self._handshaken = True
        if first:
            self._after_handshake()
            self._next["sync"] = 0  # a burst right away

    def _on_feedback(self, row: tuple[int, int, float, float, float, float, int]) -> None:
        self.buffer.append(row)
        with self._lock:
            self._last_fb_ns = row[1]
            self._last_flags = row[6]
            self._counts["feedback"] += 1

    def _on_device_state(self, state: str, rx_crc_errors: int = 0, rx_drops: int = 0) -> None:
        self._device_state = state
        self._device_rx = (rx_crc_errors, rx_drops)

    def _on_time_response(
        self, req_id: int, t1_dev_us: float, t2_dev_us: float, t3_ns: int
    ) -> None:
        with self._lock:
            t0_ns = self._burst.pop(req_id, None)
            done = not self._burst and not self._burst_sending
        if t0_ns is None:
            return
        self.clock.add(SyncSample(t0_ns / 1e3, t1_dev_us, t2_dev_us, t3_ns / 1e3))
        if done:
            self.clock.end_burst()

    def _next_req_id(self) -> int:
        self._req_id = (self._req_id + 1) & 0xFFFF
        return self._req_id

    # ------------------------------------------------------------------ public API
    def connect(self) -> DeviceInfo:
        """Open the port, start the threads, wait for INFO, fresh feedback and a first
        clock-sync burst (``settings.connect_timeout_s``).

        Raises:
            LinkError: the port cannot be opened or no device answered in time.
        """
        if self._threads:
            raise LinkError(f"{self.port}: already connected")
        if not self._open():
            raise LinkError(f"cannot open gimbal port {self.port!r}: {self._open_error}")
        for target, name in ((self._read_loop, "reader"), (self._control_loop, "control")):
            t = threading.Thread(target=target, name=f"gimbal-{name}", daemon=True)
            t.start()
            self._threads.append(t)
        start = time.monotonic()
        deadline = start + self.settings.connect_timeout_s
        while time.monotonic() < deadline:
            h = self.health()
            # a two-way sync, or (a device that answers no time requests) the one-way
            # estimate after 2 s of waiting for one
            c = self.clock
            synced = c.source == "two_way" or (c.synced and time.monotonic() - start > 2.0)
            if h.reason not in ("connecting", "port_failed") and synced:
                assert self.info is not None
                with self._lock:
                    self._was_healthy = h.healthy
                return self.info
            time.sleep(0.01)
        what = "INFO" if self.info is None else "feedback" if self._last_fb_ns == 0 else "TIME_RESP"
        self.close(shutdown=None)
        raise LinkError(
            f"no {what} from a {self.PROTOCOL} gimbal on {self.port!r} within "
            f"{self.settings.connect_timeout_s} s (is the device there and speaking "
            f"{self.PROTOCOL}?)"
        )

    def command_angles(self, yaw_rad: float, pitch_rad: float) -> None:
        """Point at (yaw, pitch) [rad]; returns at once (the device moves on its own).

        Raises:
            TargetError: NaN/inf or outside the effective limits (nothing sent).
            LinkUnhealthy: the link is not healthy (nothing sent).
        """
        limits = self._require_limits()
        limits.check_angles(yaw_rad, pitch_rad)
        self._set(Setpoint("angle", (float(yaw_rad), float(pitch_rad)), self._start_angle()))

    def command_rates(self, yaw_rate_rad_s: float, pitch_rate_rad_s: float) -> None:
        """Move at these rates [rad/s] until the next command; stops at the limits.

        Raises:
            TargetError: NaN/inf or above the rate limit (nothing sent).
            LinkUnhealthy: the link is not healthy.
        """
        self._require_limits().check_rates(yaw_rate_rad_s, pitch_rate_rad_s)
        self._set(
            Setpoint("rate", (float(yaw_rate_rad_s), float(pitch_rate_rad_s)), self._start_angle())
        )

    def stop(self) -> None:
        """Hold where the gimbal is now (allowed when unhealthy: it is not motion)."""
        with self._lock:
            self._setpoint = None
        self._send_setpoint("stop", (math.nan, math.nan), (0.0, 0.0))

    def health(self) -> Health:
        now = time.monotonic_ns()
        with self._lock:
            reason = self._reason_now(now)
            since = self._reason[1] if reason == self._reason[0] else now
            age = (now - self._last_fb_ns) / 1e9 if self._last_fb_ns else math.inf
            return Health(reason == "ok", reason, age, since, self._device_state)

    def stats(self) -> LinkStats:
        d = self._decoder_counts()
        c = self.clock
        synced = c.synced
        return LinkStats(
            frames_rx=d["frames_rx"],
            frames_tx=self._counts["frames_tx"],
            bytes_rx=d["bytes_rx"],
            crc_errors=d["crc_errors"],
            resync_bytes=d["resync_bytes"],
            drops=d["drops"],
            unknown=d["unknown"],
            feedback=self._counts["feedback"],
            reconnects=self._counts["reconnects"],
            unhealthy_events=self._counts["unhealthy_events"],
            internal_errors=self._counts["internal_errors"],
            last_fault=self._last_fault,
            stop_latency_s=self._stop_latency_s,
            rtt_s=c.last_rtt_us * 1e-6,
            clock_offset_us=c.offset_us() if synced else math.nan,
            clock_drift_ppm=c.drift_ppm if synced else math.nan,
            clock_residual_us=c.residual_us,
            device_rx_crc_errors=self._device_rx[0],
            device_rx_drops=self._device_rx[1],
        )

    def status(self) -> dict[str, Any]:
        """Health and stats as one flat dict (what an env puts in ``info["link"]``)."""
        h = self.health()
        out: dict[str, Any] = {
            "protocol": self.PROTOCOL,
            "healthy": h.healthy,
            "reason": h.reason,
            "feedback_age_s": h.feedback_age_s,
            "device_state": h.device_state,
        }
        out.update(vars(self.stats()))
        return out

    def feedback(self, count: int | None = None) -> FeedbackSamples:
        """The newest ``count`` feedback samples (default: all kept)."""
        return self.buffer.newest(count)

    def latest(self) -> FeedbackSamples:
        return self.buffer.newest(1)

    def to_host_ns(self, t_dev_us: np.ndarray | float) -> np.ndarray:
        """Host ``monotonic_ns`` (int64) of device instants [us], through the clock sync."""
        return np.round(self.clock.device_to_host_us(t_dev_us) * 1e3).astype(np.int64)

    def to_device_us(self, t_host_ns: np.ndarray | float) -> np.ndarray:
        return self.clock.host_to_device_us(np.asarray(t_host_ns, dtype=np.float64) / 1e3)

    def feedback_between(self, t0_host_ns: int, t1_host_ns: int) -> FeedbackSamples:
        """Samples taken in ``[t0, t1]`` of the host clock (through the clock sync)."""
        lo, hi = self.to_device_us(np.array([t0_host_ns, t1_host_ns]))
        return self.buffer.between(math.floor(lo), math.ceil(hi))

    def wait_at(self, yaw_rad: float, pitch_rad: float, tol_rad: float, timeout_s: float) -> bool:
        """Wait (bounded) until the newest feedback is within ``tol_rad`` of the attitude on
        both axes with rates under ``10 * tol_rad`` per second; False on timeout."""
        deadline = time.monotonic() + timeout_s
        while time.monotonic() < deadline:
            s = self.latest()
            if (
                len(s)
                and abs(s.yaw_rad[0] - yaw_rad) <= tol_rad
                and (
                    abs(s.pitch_rad[0] - pitch_rad) <= tol_rad
                    and abs(s.yaw_rate_rad_s[0]) < 10 * tol_rad
                    and abs(s.pitch_rate_rad_s[0]) < 10 * tol_rad
                )
            ):
                return True
            time.sleep(0.005)
        return False

    def shutdown(self, how: Shutdown | None = None) -> bool:
        """Park (hold at ``settings.park_rad``, waiting until there) or relax; True if it
        was done on a healthy link (a dead link cannot be told anything)."""
        how = how or self.settings.shutdown
        if not self.health().healthy or self.limits is None:
            return False
        if how == "relax":
            with self._lock:
                self._setpoint = None
            self._send_setpoint("relax", (math.nan, math.nan), (0.0, 0.0))
            return True
        (ylo, yhi), (plo, phi) = self.limits.yaw_rad, self.limits.pitch_rad
        yaw = min(max(self.settings.park_rad[0], ylo), yhi)
        pitch = min(max(self.settings.park_rad[1], plo), phi)
        self.command_angles(yaw, pitch)
        ok = self.wait_at(yaw, pitch, math.radians(0.05), self.settings.park_timeout_s)
        with self._lock:  # the device keeps holding the park target; stop streaming
            self._setpoint = None
        return ok

    def close(self, shutdown: Shutdown | Literal["default"] | None = "default") -> None:
        """Park or relax (``settings.shutdown`` by default; ``None``: neither), stop the
        threads and close the port. Idempotent."""
        if self._closed:
            return
        if shutdown is not None and self._threads:
            with contextlib.suppress(LinkError):
                self.shutdown(None if shutdown == "default" else shutdown)
        self._closed = True
        self._stop.set()
        for t in self._threads:
            t.join(timeout=2.0)
        with self._write_lock, self._lock:
            if self.serial is not None:
                with contextlib.suppress(Exception):
                    self.serial.close()
                self.serial = None

    def __enter__(self) -> GimbalLink:
        if not self._threads:
            self.connect()
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @contextlib.contextmanager
    def handling_signals(self) -> Iterator[GimbalLink]:
        """While inside: SIGINT and SIGTERM park or relax the gimbal (``settings.shutdown``),
        close the link, then raise ``KeyboardInterrupt`` / ``SystemExit(143)``. Main thread
        only (Python's rule for signal handlers)."""

        def handler(signum: int, frame: object) -> None:
            self.close()
            if signum == signal.SIGINT:
                raise KeyboardInterrupt
            raise SystemExit(128 + signum)

        old = {s: signal.signal(s, handler) for s in (signal.SIGINT, signal.SIGTERM)}
        try:
            yield self
        finally:
            for s, h in old.items():
                signal.signal(s, h)

    # ------------------------------------------------------------------ internals
    def _require_limits(self) -> JointLimits:
        if self.limits is None:
            raise LinkError(f"{self.port}: not connected (no device limits yet)")
        return self.limits

    def _start_angle(self) -> tuple[float, float]:
        with self._lock:
            if self._setpoint is not None:
                return self._setpoint.angle
        s = self.latest()
        if not len(s):
            raise LinkUnhealthy("connecting")
        return float(s.yaw_rad[0]), float(s.pitch_rad[0])

    def _set(self, sp: Setpoint) -> None:
        h = self.health()
        if not h.healthy:
            raise LinkUnhealthy(h.reason)
        sp.t_ns = time.monotonic_ns()
        with self._lock:
            self._was_healthy = True  # a later fault must be seen as a transition
            self._setpoint = sp
            self._next["stream"] = 0
        self._stream(sp.t_ns)

    def _reason_now(self, now: int) -> str:
        if self._closed:
            return "closed"
        if self.serial is None:
            return "port_failed" if self._threads else "connecting"
        if not self._handshaken or self._last_fb_ns <= self._fresh_after_ns:
            return "connecting"
        if now - self._last_fb_ns > self._feedback_timeout_s() * 1e9:
            return "feedback_timeout"
        return self._fault_reason(self._last_flags) or "ok"

    def _open(self) -> bool:
        import serial

        try:
            ser = serial.serial_for_url(
                self.port, baudrate=self.settings.baudrate, timeout=0.01, write_timeout=0.2
            )
        except (OSError, ValueError) as exc:
            self._open_error = str(exc)
            return False
        with self._write_lock, self._lock:
            self._on_open()
            self._fresh_after_ns = time.monotonic_ns()
            self._handshaken = False
            self._next["info"] = 0
            self._burst = {}
            self.serial = ser
        return True

    def _port_failed(self, exc: BaseException) -> None:
        with self._lock:
            ser, self.serial = self.serial, None
            self._port_error = str(exc)
        if ser is not None:
            with contextlib.suppress(Exception):
                ser.close()

    def _read_loop(self) -> None:
        lo, hi = self.settings.backoff_s
        backoff = lo
        while not self._stop.is_set():
            ser = self.serial
            if ser is None:
                if self._stop.wait(backoff):
                    break
                if self._open():
                    self._counts["reconnects"] += 1
                    backoff = lo
                else:
                    backoff = min(2 * backoff, hi)
                continue
            try:
                data = ser.read(ser.in_waiting or 1)
            except (OSError, ValueError, TypeError, AttributeError) as exc:
                self._port_failed(exc)
                continue
            if data:
                try:
                    self._handle(data, time.monotonic_ns())
                except Exception as exc:  # garbage must never kill the reader
                    self._counts["internal_errors"] += 1
                    self.last_error = f"{type(exc).__name__}: {exc}"

    def _control_loop(self) -> None:
        while not self._stop.wait(TICK_S):
            try:
                self._tick(time.monotonic_ns())
            except Exception as exc:  # the safety thread must outlive any one tick's error
                self._counts["internal_errors"] += 1
                self.last_error = f"{type(exc).__name__}: {exc}"

    def _tick(self, now: int) -> None:
        self._track_health(now)
        if self.serial is None:
            return
        period = lambda hz: int(1e9 / hz)  # noqa: E731
        if not self._handshaken and now >= self._next["info"]:
            self._send_info_request()
            self._next["info"] = now + 1_000_000_000
        if now >= self._next["heartbeat"]:
            self._send_heartbeat()
            self._next["heartbeat"] = now + period(self.settings.heartbeat_hz)
        reason = self._reason[0]
        if reason == "ok" and self._setpoint is not None and now >= self._next["stream"]:
            self._stream(now)
        if reason == "watchdog_tripped" and now >= self._next["rearm"]:
            self._send_setpoint("stop", (math.nan, math.nan), (0.0, 0.0))
            self._next["rearm"] = now + period(self.settings.heartbeat_hz)
        if self._handshaken:
            self._sync_step(now)

    def _track_health(self, now: int) -> None:
        with self._lock:
            reason = self._reason_now(now)
            if reason != self._reason[0]:
                self._reason = (reason, now)
            turned_bad = self._was_healthy and reason != "ok"
            self._was_healthy = reason == "ok"
            if turned_bad:
                self._setpoint = None
                self._counts["unhealthy_events"] += 1
                self._last_fault = reason
        if not turned_bad:
            return
        if self.serial is not None:
            self._send_setpoint("stop", (math.nan, math.nan), (0.0, 0.0))
        onset = now
        if reason == "feedback_timeout":
            onset = self._last_fb_ns + int(self._feedback_timeout_s() * 1e9)
        self._stop_latency_s = (time.monotonic_ns() - min(onset, now)) / 1e9
        if self.on_fault is not None:
            self.on_fault(reason)

    def _stream(self, now: int) -> None:
        with self._lock:
            sp = self._setpoint
            if sp is None:
                return
            angle, ff = self._advance(sp, now)
            sp.angle, sp.ff, sp.t_ns = angle, ff, now
            self._next["stream"] = now + int(1e9 / self.settings.control_hz)
        moving = sp.kind == "rate" or angle != sp.goal
        self._send_setpoint("angle_ff" if moving else "angle", angle, ff)

    def _advance(self, sp: Setpoint, now: int) -> tuple[tuple[float, float], tuple[float, float]]:
        """The next setpoint angle and feed-forward rate, inside the limits."""
        lim = self._require_limits()
        # at most two control ticks per step: after a stalled control thread (a loaded host)
        # the setpoint falls behind rather than jumping, which the device would chase at
        # its own rate, above the host's cap
        dt = min(max(0.0, (now - sp.t_ns) / 1e9), 2.0 / self.settings.control_hz)
        bounds = (lim.yaw_rad, lim.pitch_rad)
        angle, ff = [], []
        for ax in range(2):
            lo, hi = bounds[ax]
            a = sp.angle[ax]
            if sp.kind == "rate":
                nxt = min(max(a + sp.goal[ax] * dt, lo), hi)
                rate = sp.goal[ax] if lo < nxt < hi else 0.0
            elif math.isinf(lim.max_rate_rad_s):
                nxt, rate = sp.goal[ax], 0.0
            else:
                step = lim.max_rate_rad_s * max(dt, 1.0 / self.settings.control_hz)
                nxt = a + min(max(sp.goal[ax] - a, -step), step)
                rate = (
                    0.0
                    if nxt == sp.goal[ax]
                    else math.copysign(lim.max_rate_rad_s, sp.goal[ax] - a)
                )
            angle.append(nxt)
            ff.append(rate)
        return (angle[0], angle[1]), (ff[0], ff[1])

    def _sync_step(self, now: int) -> None:
        if self._burst and now > self._burst_deadline:
            with self._lock:
                self._burst = {}
            self.clock.end_burst()
        if self._burst or now < self._next["sync"]:
            return
        self._burst_sending = True
        for _ in range(self.settings.sync_burst):
            req_id = self._next_req_id()
            t0 = time.monotonic_ns()
            with self._lock:
                self._burst[req_id] = t0
            self._send_time_request(req_id, t0)
            time.sleep(0.0005)  # space the exchanges so they do not queue behind each other
        with self._lock:
            self._burst_sending = False
            answered = not self._burst
        if answered:
            self.clock.end_burst()
        self._burst_deadline = time.monotonic_ns() + 50_000_000
        self._next["sync"] = now + int(self.settings.sync_period_s * 1e9)
