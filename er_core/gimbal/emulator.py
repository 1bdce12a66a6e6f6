"""A gimbal device emulator on a pseudo-terminal, for GBL1 and MAVLink, with fault injection.

The emulator is the device side of the link, run as its own process
(``eventradar gimbal-emulator``): it owns the master end of an ``os.openpty()`` pair (slave
in raw mode) and the host opens the slave path (or a stable symlink to it, ``link``) with
pyserial, exactly as it would open ``/dev/ttyACM0``. One single-threaded ``select`` loop
reads host bytes, advances the dynamics to the device clock's present in whole feedback
periods and writes the protocol's frames without ever blocking (a host that does not read
loses bytes, as on a real UART).

Design notes. The dynamics are the simulator's own gimbal model
(:class:`er_core.sim.gimbal.GimbalModel`: rate and acceleration limits, a second-order
settling response, joint limits, encoder noise and quantisation), driven at the feedback
rate; rate commands become a target at the limit with the rate as the model's rate cap. The
device clock runs ``(1 + drift)`` times the host's ``CLOCK_MONOTONIC`` from a configurable
reading at start-up, so the truth of the time-sync test is exact. Faults act on the byte
stream of whole frames (flip a byte, insert a stray start byte, delete a byte, cut writes
at random points) or on the device (stop feedback for a while, "unplug": close the pty and
remove the symlink, then re-create both). Everything random comes from one seeded
generator. The protocol parts are in :mod:`er_core.gimbal.devices`
(:func:`er_core.gimbal.devices.make_emulator` puts the two together).
"""

from __future__ import annotations

import contextlib
import dataclasses
import errno
import json
import math
import os
import select
import time
import tty
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol, TextIO

import numpy as np

from er_core.sim.config import GimbalConfig
from er_core.sim.gimbal import GimbalModel


@dataclass
class Faults:
    """Fault injection, changeable while running (``set key=value`` on the control input)."""

    crc_flip: float = 0.0  # probability per frame of one flipped byte [0..1]
    stray_sof: float = 0.0  # probability per frame of a stray start byte before it [0..1]
    byte_drop: float = 0.0  # probability per frame of one deleted byte [0..1]
    chunking: bool = False  # cut writes at up to 3 random points, pauses of up to 0.2 ms
    stall_until_ns: int = 0  # no feedback until this host monotonic_ns
    unplug_until_ns: int = 0  # port closed until this host monotonic_ns

    def set(self, key: str, value: str) -> None:
        if key not in ("crc_flip", "stray_sof", "byte_drop", "chunking"):
            raise ValueError(
                f"unknown fault {key!r} (valid: crc_flip, stray_sof, byte_drop, chunking)"
            )
        if key == "chunking":
            self.chunking = value.lower() in ("1", "true", "yes", "on")
            return
        p = float(value)
        if not 0.0 <= p <= 1.0:
            raise ValueError(f"{key}={p} must be a probability in [0, 1]")
        setattr(self, key, p)


@dataclass(frozen=True)
class EmulatorConfig:
    """What the emulated device is."""

    protocol: str  # "gbl1" | "mavlink"
    gimbal: GimbalConfig  # limits and dynamics (a scenario's ``gimbal:`` section)
    feedback_hz: float = 500.0  # GBL1 FEEDBACK rate; the dynamics' sample rate [Hz]
    status_hz: float = 10.0  # MAVLink ATTITUDE_STATUS rate until the host sets one [Hz]
    clock_offset_s: float = 1000.0  # device clock reading at start-up [s]
    clock_drift_ppm: float = 0.0  # device clock rate error [ppm]
    watchdog_ms: float = 500.0  # hold after this long without SET_TARGET/HEARTBEAT [ms]
    sync_hz: float = 0.0  # SYNC_PULSE edges per second (0: none) [Hz]
    timesync: bool = True  # MAVLink: answer TIMESYNC (False: a device that does not)
    seed: int = 0

    def __post_init__(self) -> None:
        if self.protocol not in ("gbl1", "mavlink"):
            raise ValueError(f"protocol={self.protocol!r} must be 'gbl1' or 'mavlink'")
        if not 100 <= self.feedback_hz <= 2000 or 1e6 % self.feedback_hz:
            raise ValueError(f"feedback_hz={self.feedback_hz} must divide 1e6, in [100, 2000]")
        if not abs(self.clock_drift_ppm) < 1000 or self.clock_offset_s < 0:
            raise ValueError(
                f"clock_drift_ppm={self.clock_drift_ppm} must be within +-1000 and "
                f"clock_offset_s={self.clock_offset_s} >= 0"
            )


class DeviceClock:
    """The device's microsecond clock: ``offset + (1 + drift) * (host time since boot)``."""

    def __init__(self, offset_s: float, drift_ppm: float, boot_ns: int | None = None) -> None:
        self.boot_ns = time.monotonic_ns() if boot_ns is None else boot_ns
        self.offset_us = offset_s * 1e6
        self.rate = 1.0 + drift_ppm * 1e-6

    def at(self, mono_ns: int) -> int:
        """Device microseconds at a host ``monotonic_ns``."""
        return int(self.offset_us + (mono_ns - self.boot_ns) * 1e-3 * self.rate)

    def now_us(self) -> int:
        return self.at(time.monotonic_ns())

    def mono_ns(self, t_dev_us: float) -> int:
        """Host ``monotonic_ns`` at a device instant."""
        return int(self.boot_ns + (t_dev_us - self.offset_us) / self.rate * 1e3)


class Drive:
    """The two-axis dynamics (the simulator's gimbal model) with angle, rate and hold."""

    def __init__(self, gimbal: GimbalConfig, feedback_hz: float, rng: np.random.Generator) -> None:
        cfg = dataclasses.replace(gimbal, feedback_hz=feedback_hz)
        self.model = GimbalModel(cfg, rng)
        self.limits = self.model.limits  # (2, 2) [rad]
        self.dt_s = self.model.period_us * 1e-6
        # compile (or load) the dynamics kernel now, not at the first move: a device that
        # goes silent for a second at its first command would look like a stall
        yaw, pitch = self.model.angles
        self.model.command(float(yaw) + 1e-3, float(pitch))
        self.model.advance(1)
        self.model.reset(float(yaw), float(pitch))

    def angle(self, yaw_rad: float, pitch_rad: float) -> bool:
        """Angle target; True if it had to be clamped to the joint limits."""
        clamped = not (self.limits[0, 0] <= yaw_rad <= self.limits[0, 1]) or not (
            self.limits[1, 0] <= pitch_rad <= self.limits[1, 1]
        )
        self.model.command(yaw_rad, pitch_rad)
        return clamped

    def rate(self, yaw_rate: float, pitch_rate: float) -> None:
        """Per-axis rates [rad/s]: a target at the limit, capped at the rate; 0 stops (at
        the stopping point of the current motion)."""
        m = self.model
        target, cap = np.empty(2), np.empty(2)
        for ax, r in enumerate((yaw_rate, pitch_rate)):
            ref, ref_rate = m.state[ax, 0], m.state[ax, 1]
            if r == 0 or not math.isfinite(r):
                target[ax] = ref + ref_rate * abs(ref_rate) / (2 * m.amax)
                cap[ax] = m.vmax
            else:
                target[ax] = self.limits[ax, 1] if r > 0 else self.limits[ax, 0]
                cap[ax] = min(abs(r), m.vmax)
        m.target = np.clip(target, self.limits[:, 0], self.limits[:, 1])
        m.rate_cap = cap

    def hold(self) -> None:
        self.rate(0.0, 0.0)

    def advance(self, n: int) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
        """``n`` periods: (n, 2) true angles, (n, 2) encoder readings [rad], (n, 2) rates."""
        true = self.model.advance(n)
        fb = self.model.feedback_samples(true)
        rates = np.diff(true, axis=0) / self.dt_s
        return true[1:], fb[1:], rates


class PtyPort:
    """The master end of a raw pty pair; ``link`` is a symlink kept pointing at the slave."""

    def __init__(self, link: str | None = None) -> None:
        self.link = link
        self.master = self.slave = -1
        self.path = ""
        self.open()

    def open(self) -> None:
        self.master, self.slave = os.openpty()
        tty.setraw(self.slave)
        os.set_blocking(self.master, False)
        self.path = os.ttyname(self.slave)
        if self.link:
            tmp = f"{self.link}.tmp{os.getpid()}"
            with contextlib.suppress(FileNotFoundError):
                os.unlink(tmp)
            os.symlink(self.path, tmp)
            os.replace(tmp, self.link)

    def close(self) -> None:
        if self.link:
            with contextlib.suppress(FileNotFoundError):
                os.unlink(self.link)
        for fd in (self.master, self.slave):
            if fd >= 0:
                with contextlib.suppress(OSError):
                    os.close(fd)
        self.master = self.slave = -1

    @property
    def name(self) -> str:
        """What a host opens."""
        return self.link or self.path


class FaultyWriter:
    """Non-blocking frame writer that injects the byte-level faults."""

    def __init__(self, port: PtyPort, faults: Faults, sof: int, rng: np.random.Generator) -> None:
        self.port, self.faults, self.sof, self.rng = port, faults, sof, rng
        self.counts = dict(frames=0, lost_bytes=0, crc_flips=0, stray=0, byte_drops=0)

    def frame(self, frame: bytes) -> bytes:
        """One frame with the faults applied (what goes on the wire)."""
        f, rng, c = self.faults, self.rng, self.counts
        b = bytearray(frame)
        if f.crc_flip and rng.random() < f.crc_flip:
            b[int(rng.integers(len(b)))] ^= 1 << int(rng.integers(8))
            c["crc_flips"] += 1
        if f.byte_drop and rng.random() < f.byte_drop:
            del b[int(rng.integers(len(b)))]
            c["byte_drops"] += 1
        if f.stray_sof and rng.random() < f.stray_sof:
            b.insert(0, self.sof)
            c["stray"] += 1
        return bytes(b)

    def write(self, frames: list[bytes]) -> None:
        if not frames or self.port.master < 0:
            return
        data = b"".join(self.frame(fr) for fr in frames)
        self.counts["frames"] += len(frames)
        if not self.faults.chunking:
            self._put(data)
            return
        cuts = np.sort(self.rng.integers(0, len(data), size=min(3, len(data))))
        for piece in np.split(np.frombuffer(data, np.uint8), cuts):
            self._put(piece.tobytes())
            time.sleep(float(self.rng.uniform(0, 2e-4)))

    def _put(self, data: bytes) -> None:
        try:
            n = os.write(self.port.master, data)
        except BlockingIOError:
            n = 0
        except OSError as exc:
            if exc.errno not in (errno.EIO, errno.EAGAIN):
                raise
            n = 0
        self.counts["lost_bytes"] += len(data) - n


class Device(Protocol):
    """The protocol half of the emulator (:mod:`er_core.gimbal.devices`)."""

    sof: int

    def boot(self) -> None: ...

    def on_bytes(self, data: bytes) -> None: ...

    def on_sample(self, t_dev_us: int, fb: np.ndarray, rates: np.ndarray) -> None: ...

    def periodic(self, t_dev_us: int) -> None: ...

    def on_pulse(self, index: int, t_dev_us: int) -> None: ...


@dataclass
class DeviceState:
    """What the device does, common to both protocols."""

    mode: str = "idle"  # idle | angle | rate | relaxed
    armed: bool = False  # the host has spoken: the watchdog is running
    tripped: bool = False  # watchdog fired: holding until the next command
    clamped: bool = False  # the last target was clamped to the limits
    last_cmd_seq: int = 0
    last_host_ns: int = 0
    rx_targets: int = 0
    target: tuple[float, float] = (math.nan, math.nan)
    history: list[str] = field(default_factory=list)  # the modes received, newest last


class Emulator:
    """The device loop. ``control`` (a text stream, e.g. stdin) takes one command a line:
    ``set KEY=VALUE ...`` (a :class:`Faults` field), ``stall SECONDS``, ``unplug SECONDS``,
    ``truth`` (prints one JSON line of ground truth to ``out``), ``quit``."""

    def __init__(
        self,
        cfg: EmulatorConfig,
        device: Callable[[Emulator], Device],
        link: str | None = None,
        faults: Faults | None = None,
        out: TextIO | None = None,
    ) -> None:
        self.cfg = cfg
        self.rng = np.random.default_rng(cfg.seed)
        rng_drive, rng_faults, self.rng_device = self.rng.spawn(3)
        self.clock = DeviceClock(cfg.clock_offset_s, cfg.clock_drift_ppm)
        self.drive = Drive(cfg.gimbal, cfg.feedback_hz, rng_drive)
        self.state = DeviceState()
        self.faults = faults or Faults()
        self.port = PtyPort(link)
        self.out = out
        self.device = device(self)
        self.writer = FaultyWriter(self.port, self.faults, self.device.sof, rng_faults)
        self.period_us = self.drive.model.period_us
        self.next_sample_us = self.clock.now_us() + self.period_us
        self.next_pulse_us = self.next_sample_us if cfg.sync_hz > 0 else math.inf
        self.pulse_index = 0
        self.running = True
        self.plugged = True
        self.watchdog_ms = cfg.watchdog_ms  # SET_CONFIG may change it
        self.outbox: list[bytes] = []

    # called by the protocol devices ----------------------------------------------------
    def send(self, *frames: bytes) -> None:
        """Queue frames; they go out together at the end of the loop step (one write, so
        that chunking cuts a realistic burst rather than every frame)."""
        if self.plugged:
            self.outbox.extend(frames)

    def flush(self) -> None:
        if self.outbox:
            self.writer.write(self.outbox)
            self.outbox = []

    def stalled(self) -> bool:
        """Feedback is stalled now (the ``stall`` fault)."""
        return time.monotonic_ns() < self.faults.stall_until_ns

    def host_alive(self) -> None:
        self.state.armed = True
        self.state.last_host_ns = time.monotonic_ns()

    def target_angle(self, yaw_rad: float, pitch_rad: float, cmd_seq: int, mode: str = "angle"):
        self._commanded(cmd_seq, mode)
        self.state.clamped = self.drive.angle(yaw_rad, pitch_rad)
        self.state.target = (yaw_rad, pitch_rad)

    def target_rate(self, yaw_rate: float, pitch_rate: float, cmd_seq: int) -> None:
        self._commanded(cmd_seq, "rate")
        self.state.clamped = False
        self.drive.rate(yaw_rate, pitch_rate)

    def relax(self, cmd_seq: int) -> None:
        self._commanded(cmd_seq, "relaxed")
        self.drive.hold()

    def _commanded(self, cmd_seq: int, mode: str) -> None:
        self.host_alive()
        st = self.state
        st.tripped, st.mode, st.last_cmd_seq = False, mode, cmd_seq
        st.rx_targets += 1
        if not st.history or st.history[-1] != mode:
            st.history.append(mode)

    # the loop ------------------------------------------------------------------------
    def run(
        self,
        control: TextIO | None = None,
        duration_s: float = math.inf,
        schedule: list[tuple[float, str]] | None = None,
    ) -> None:
        """Serve until ``quit``, end of ``control`` input or ``duration_s``; ``schedule``
        holds (seconds after start, control line) pairs, in time order."""
        self.announce()
        self.device.boot()
        self.flush()
        start = time.monotonic()
        end = start + duration_s
        todo = list(schedule or [])
        ctl = [control] if control is not None else []
        while self.running and time.monotonic() < end:
            while todo and time.monotonic() - start >= todo[0][0]:
                self.control(todo.pop(0)[1])
            now_us = self.clock.now_us()
            wait = min(max(0.0, (self.next_sample_us - now_us) * 1e-6), 0.005)
            fds: list[Any] = [*ctl] + ([self.port.master] if self.plugged else [])
            ready = select.select(fds, [], [], wait)[0]
            if self.plugged and self.port.master in ready:
                self._read_host()
                self.flush()  # answers (TIME_RESP: t2 was stamped just now) go out first
            if control is not None and control in ready:
                self.control(control.readline())
            self._advance(self.clock.now_us())
            self.flush()
            self._watchdog()
            self._plug()
        self.port.close()

    def _read_host(self) -> None:
        try:
            data = os.read(self.port.master, 4096)
        except (BlockingIOError, InterruptedError):
            return
        except OSError:  # EIO: the host closed the slave; keep serving
            return
        if data:
            self.device.on_bytes(data)

    def _advance(self, now_us: int) -> None:
        n = int((now_us - self.next_sample_us) // self.period_us) + 1
        if n <= 0:
            return
        _, fb, rates = self.drive.advance(n)
        for i in range(n):
            t = self.next_sample_us + i * self.period_us
            while self.next_pulse_us <= t:
                self.device.on_pulse(self.pulse_index, int(self.next_pulse_us))
                self.pulse_index += 1
                self.next_pulse_us += 1e6 / self.cfg.sync_hz
            self.device.on_sample(int(t), fb[i], rates[i])
        self.next_sample_us += n * self.period_us
        self.device.periodic(now_us)

    def _watchdog(self) -> None:
        st = self.state
        silent_ms = (time.monotonic_ns() - st.last_host_ns) / 1e6
        if st.armed and not st.tripped and silent_ms > self.watchdog_ms:
            st.tripped = True
            st.mode = "relaxed"
            self.drive.hold()

    def _plug(self) -> None:
        now = time.monotonic_ns()
        if self.plugged and now < self.faults.unplug_until_ns:
            self.port.close()
            self.plugged = False
            self.emit({"event": "unplugged"})
        elif not self.plugged and now >= self.faults.unplug_until_ns:
            self.port.open()
            self.plugged = True
            self.emit({"event": "plugged", "port": self.port.name})

    # control -------------------------------------------------------------------------
    def control(self, line: str) -> None:
        words = line.split()
        if not words:
            if line == "":  # EOF: the controlling process went away
                self.running = False
            return
        cmd, args = words[0], words[1:]
        try:
            if cmd == "set":
                for kv in args:
                    key, _, value = kv.partition("=")
                    self.faults.set(key, value)
            elif cmd in ("stall", "unplug"):
                until = time.monotonic_ns() + int(float(args[0]) * 1e9)
                setattr(self.faults, f"{cmd}_until_ns", until)
            elif cmd == "truth":
                self.emit(self.truth())
                return
            elif cmd == "quit":
                self.running = False
            else:
                raise ValueError(f"unknown control command {cmd!r}")
        except (ValueError, IndexError) as exc:
            self.emit({"error": str(exc)})
            return
        self.emit({"ok": cmd})

    def truth(self) -> dict[str, Any]:
        m = self.drive.model
        st = self.state
        return {
            "mono_ns": time.monotonic_ns(),
            "boot_ns": self.clock.boot_ns,
            "offset_us": self.clock.offset_us,
            "drift_ppm": (self.clock.rate - 1) * 1e6,
            "yaw": float(m.angles[0]),
            "pitch": float(m.angles[1]),
            "at_rest": m.at_rest,
            "mode": st.mode,
            "tripped": st.tripped,
            "rx_targets": st.rx_targets,
            "last_cmd_seq": st.last_cmd_seq,
            "history": st.history[-20:],
            "writer": self.writer.counts,
            "port": self.port.name,
        }

    def announce(self) -> None:
        self.emit({"port": self.port.name, "protocol": self.cfg.protocol})

    def emit(self, obj: dict[str, Any]) -> None:
        if self.out is not None:
            self.out.write(json.dumps(obj) + "\n")
            self.out.flush()
