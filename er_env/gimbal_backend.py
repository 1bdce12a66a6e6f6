"""The real-gimbal backend: a device over a serial port moves the camera, an event source
gives the events (``backend: gimbal``).

Per window ``[t0, t1)`` on the episode clock (host ``monotonic_ns`` since reset, in us):
the backend waits until the window has ended in real time, takes the device's feedback
samples of the window (device stamps mapped to the host clock by the link's clock sync,
``er_core.gimbal.clock``), resamples them onto the world's 1 kHz feedback instants, asks the
event source for the window's events given that attitude (``er_env.sources``), and returns
them with the attitude track the detector anchors them by. Commands go to the link, which
refuses NaN or out-of-limit targets (``TargetError``, a ``ValueError``) before anything is
sent; the host limits (``limits={"yaw_deg": ..., "pitch_deg": ..., "max_rate_deg_s": ...}``)
are enforced below the device's.

Real time, stated rule: the loop never queues windows. When ``read`` is called after its
window has ended by more than a whole window (processing was slow), the windows that ended
meanwhile are skipped: the next window is the most recent complete one, the skipped count
is in ``info["link"]["skipped_windows"]``, the lateness of every window (how long after its
end ``read`` got to it) in ``info["link"]["late_ms"]`` and the time ``read`` slept waiting
for the window to end in ``info["link"]["wait_ms"]``.

Faults: when the link turns unhealthy (no feedback for the protocol's timeout, a device
fault flag, the port gone) the link itself stops commanding motion; the window in which it
happened is returned with ``Frame.stop = "link: <reason>"`` and the env truncates the
episode (``info["stop"]``). A window without feedback is never made up.
"""

from __future__ import annotations

import contextlib
import math
import time
from typing import Any, ClassVar

import numpy as np

from er_core.events import EVENTS_DTYPE
from er_core.gimbal import JointLimits, LinkUnhealthy, open_link
from er_core.pose import PoseTrack, gimbal_quat_xyzw
from er_env.sources import EventSource, open_source
from er_env.types import Frame, GimbalLimits, GimbalState

FEEDBACK_PERIOD_US = 1000
"""The attitude track's sampling on the episode clock (the world's feedback rate)."""


def joint_limits(spec: dict[str, Any] | JointLimits | None) -> JointLimits | None:
    """Host limits from a config's ``limits:`` mapping (degrees), or as given."""
    if spec is None or isinstance(spec, JointLimits):
        return spec
    unknown = set(spec) - {"yaw_deg", "pitch_deg", "max_rate_deg_s"}
    if unknown:
        raise ValueError(
            f"limits: unknown keys {sorted(unknown)} (valid: yaw_deg, pitch_deg, max_rate_deg_s)"
        )
    return JointLimits.from_degrees(
        tuple(spec["yaw_deg"]), tuple(spec["pitch_deg"]), spec.get("max_rate_deg_s", math.inf)
    )


class GimbalBackend:
    """A gimbal over ``port`` speaking ``protocol``, events from ``source``.

    Args:
        protocol: ``gbl1`` or ``mavlink`` (``er_core.gimbal.LINKS``).
        port: a pyserial URL or device path.
        source: an :class:`~er_env.sources.EventSource` or a spec for
            :func:`~er_env.sources.open_source` (``sim``, ``replay:REC``, ``camera:...``).
        limits: host limits (degrees), enforced below the device's.
        link: an already made link (tests, ``eventradar drive``); ``protocol``/``port`` unused.
        settings: ``er_core.gimbal.LinkSettings`` of the link made here.
        source_options: keyword arguments of :func:`open_source` (the env passes the
            scenario, intruders and binning of its config for the ``sim`` source).
    """

    follows_commands: ClassVar[bool] = True

    def __init__(
        self,
        protocol: str = "gbl1",
        port: str | None = None,
        *,
        source: EventSource | str = "sim",
        limits: dict[str, Any] | JointLimits | None = None,
        link: Any = None,
        settings: Any = None,
        **source_options: Any,
    ) -> None:
        if link is None:
            if not port:
                raise ValueError("backend='gimbal' needs port= (a device path or pyserial URL)")
            link = open_link(protocol, port, limits=joint_limits(limits), settings=settings)
        self.link = link
        self.source = open_source(source, **source_options) if isinstance(source, str) else source
        self.camera = self.source.camera
        self._connected = getattr(link, "info", None) is not None
        self.connect()  # the env's spaces need the device's limits
        self._t0_ns = 0
        self._t_us = 0
        self.skipped = 0

    @property
    def limits(self) -> GimbalLimits:
        lim = self.link.limits or self.link.host_limits
        if lim is None:
            raise RuntimeError("the gimbal's limits are known after connect (reset)")
        rate = lim.max_rate_rad_s if math.isfinite(lim.max_rate_rad_s) else math.pi
        return GimbalLimits(tuple(lim.yaw_rad), tuple(lim.pitch_rad), rate)

    def connect(self) -> None:
        """Handshake with the device (at construction: the limits come from it)."""
        if not self._connected:
            self.link.connect()
            self._connected = True

    def reset(self, seed: int | None = None) -> GimbalState:
        self.connect()
        fb = self.link.latest()
        if not len(fb):
            raise LinkUnhealthy("no feedback after connecting")
        yaw, pitch = float(fb.yaw_rad[0]), float(fb.pitch_rad[0])
        self.source.reset(0 if seed is None else seed, yaw, pitch)
        self._t0_ns = time.monotonic_ns()
        self._t_us = 0
        self.skipped = 0
        self._last, self._last_t1 = (yaw, pitch), 0
        return GimbalState(yaw, pitch, 0.0, 0.0)

    def command(self, yaw_rad: float, pitch_rad: float) -> None:
        # unhealthy: the link stopped on its own; read() reports it and ends the episode
        with contextlib.suppress(LinkUnhealthy):
            self.link.command_angles(yaw_rad, pitch_rad)

    def _wait_for(self, t1_us: int) -> float:
        """Sleep until the window ending at ``t1_us`` has passed; its lateness [s]."""
        end_ns = self._t0_ns + t1_us * 1000
        now = time.monotonic_ns()
        if now < end_ns:
            time.sleep((end_ns - now) * 1e-9)
            self._waited_s += (time.monotonic_ns() - now) * 1e-9
            now = time.monotonic_ns()
        return (now - end_ns) * 1e-9

    def _attitude(self, t0_us: int, t1_us: int) -> tuple[np.ndarray, np.ndarray] | None:
        """The device's attitudes over the window at the 1 kHz instants t0..t1 (None: no
        feedback sample inside the window)."""
        margin = 20 * FEEDBACK_PERIOD_US
        lo_ns = self._t0_ns + (t0_us - margin) * 1000
        fb = self.link.feedback_between(lo_ns, self._t0_ns + (t1_us + margin) * 1000)
        if not len(fb):
            return None
        t_ep = (self.link.to_host_ns(fb.t_dev_us) - self._t0_ns) / 1000.0
        inside = (t_ep >= t0_us) & (t_ep <= t1_us)
        if not inside.any():
            return None
        t = t0_us + FEEDBACK_PERIOD_US * np.arange((t1_us - t0_us) // FEEDBACK_PERIOD_US + 1)
        ang = np.stack([np.interp(t, t_ep, fb.yaw_rad), np.interp(t, t_ep, fb.pitch_rad)], 1)
        return t.astype(np.int64), ang

    def read(self, window_us: int) -> Frame:
        self._waited_s = 0.0
        t0 = self._t_us
        late = self._wait_for(t0 + window_us)
        behind = int(late * 1e6) // window_us
        if behind >= 1:  # whole windows ended meanwhile: skip them, never queue
            self.skipped += behind
            t0 += behind * window_us
            late = self._wait_for(t0 + window_us)
        t1 = t0 + window_us
        self._t_us = t1
        health = self.link.health()
        att = self._attitude(t0, t1) if health.healthy else None
        stop = None if health.healthy else f"link: {health.reason}"
        if att is None:
            stop = stop or "link: no feedback in the window"
            t_fb = np.array([t0, t1], np.int64)
            ang = np.array([self._last, self._last])
        else:
            t_fb, ang = att
            if t0 == self._last_t1:  # one attitude per instant: the shared boundary sample
                ang[0] = self._last
        self._last = (float(ang[-1, 0]), float(ang[-1, 1]))
        self._last_t1 = t1
        poses = PoseTrack(t_fb, gimbal_quat_xyzw(ang[:, 0], ang[:, 1]))
        if att is None:
            events, truth, labels = np.zeros(0, EVENTS_DTYPE), None, None
        else:
            w = self.source.window(t0, t1, t_fb, ang)
            events, truth, labels = w.events, w.truth, w.labels
        status = self.link.status()
        status.update(
            late_ms=late * 1e3, wait_ms=self._waited_s * 1e3, skipped_windows=self.skipped
        )
        return Frame(
            events, poses, t0, t1, GimbalState.from_feedback(t_fb, ang), truth,
            feedback=(t_fb, ang), labels=labels, info={"link": status}, stop=stop,
        )  # fmt: skip

    def close(self) -> None:
        self.source.close()
        self.link.close()
