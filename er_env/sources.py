"""Event sources for a real gimbal: where a window's events come from when the attitude comes
from a device (the ``gimbal`` backend and ``eventradar drive``).

One interface, :class:`EventSource`: ``reset(seed, yaw, pitch)``, then per window
``window(t0_us, t1_us, t_fb_us, angles_rad) -> SourceWindow`` with the attitudes the device
reported over the window (on the episode clock, at the world's feedback instants), and
``close()``. Times are microseconds on the episode clock (0 at reset).

* ``sim`` (:class:`SimSource`): hardware in the loop. The synthetic world renders the events
  for the attitude the gimbal *reports* (:class:`er_core.sim.gimbal.FollowedGimbal`), with
  the scenario's scene, drones and intruders and their truth, so a real or emulated gimbal
  is closed-loop tested without a camera.
* ``replay:REC`` (:class:`ReplaySource`): a recording's events in its own time; as recorded
  (open loop), or with ``crop=(w, h)`` re-projected into a virtual camera that points where
  the gimbal reports (as the replay backend's crop mode, with the device as the gimbal).
* ``camera:metavision[:SERIAL]`` / ``camera:dv[:NAME]`` (:class:`CameraSource`): a live camera
  through a plugin (:data:`CAMERA_PLUGINS`): Prophesee cameras through the Metavision SDK's
  Python bindings, iniVation cameras through ``dv-processing``; each is imported only when
  used, with an error naming what to install when it is absent. The camera's clock is mapped
  onto the episode clock by the offset at its first packet (a constant; the camera's trigger
  input and the gimbal's SYNC_PULSE refine it, ``er_core.gimbal.TriggerSync``).
"""

from __future__ import annotations

import dataclasses
import threading
import time
from collections.abc import Callable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Protocol

import numpy as np

from er_core.camera import CameraModel
from er_core.events import EVENTS_DTYPE
from er_core.pose import PoseTrack, gimbal_quat_xyzw, ray_of_bearing
from er_core.reproject import crop_camera, reproject_events
from er_core.sim.gimbal import FollowedGimbal
from er_env.synthetic import SyntheticBackend
from er_env.types import Truth


@dataclass
class SourceWindow:
    """One window of a source: events on the episode clock, truth where known."""

    events: np.ndarray  # (n,) EVENTS_DTYPE, time-sorted, t in [t0_us, t1_us)
    truth: Truth | None = None
    labels: Callable[[], np.ndarray] | None = None


class EventSource(Protocol):
    camera: CameraModel

    def reset(self, seed: int, yaw_rad: float, pitch_rad: float) -> None: ...

    def window(
        self, t0_us: int, t1_us: int, t_fb_us: np.ndarray, angles_rad: np.ndarray
    ) -> SourceWindow: ...

    def close(self) -> None: ...


# --------------------------------------------------------------------------- sim
class SimSource:
    """The synthetic world rendered for the reported attitude (hardware in the loop).

    Args:
        scenario, intruders, binning: as for :class:`er_env.backends.SyntheticBackend`.
    """

    def __init__(self, scenario: Any = "default", *, intruders: Any = None, binning: int = 0):
        self._world_backend = SyntheticBackend(scenario, intruders=intruders, binning=binning)
        self.world = self._world_backend.world
        self.camera = self.world.camera

    @property
    def period_us(self) -> int:
        return self.world.gimbal.period_us

    def reset(self, seed: int, yaw_rad: float, pitch_rad: float) -> None:
        self._world_backend.reset(seed)
        self.world.gimbal = FollowedGimbal(self.world.gimbal.period_us, yaw_rad, pitch_rad)

    def window(self, t0_us, t1_us, t_fb_us, angles_rad) -> SourceWindow:
        w = self.world
        while w.t_us < t0_us:  # windows skipped by a late loop: the world still lives them
            gap = min(t1_us - t0_us, t0_us - w.t_us)
            w.gimbal.follow(np.repeat(angles_rad[:1], gap // self.period_us + 1, axis=0))
            w.step(gap)
        if w.t_us != t0_us:
            raise RuntimeError(f"the world is at {w.t_us} us, the window starts at {t0_us} us")
        w.gimbal.follow(angles_rad)
        step = w.step(t1_us - t0_us)
        return SourceWindow(step.events, step.truth, lambda: step.record.labels)

    def close(self) -> None:
        pass


# --------------------------------------------------------------------------- replay
class ReplaySource:
    """A recording's events in its own time, as recorded or through a virtual camera that
    points where the gimbal reports (``crop=(w, h)``).

    Args:
        recording: a recording directory or an event file (``er_env.replay.Session``).
        crop: the virtual camera's size [px] (None: the recording as is, open loop).
        hfov_deg: a bare event file's horizontal field of view.
    """

    def __init__(
        self, recording: str | Path, *, crop: tuple[int, int] | None = None, hfov_deg=None
    ) -> None:
        from er_env.replay import Session

        self.session = Session.open(recording, hfov_deg=hfov_deg)
        self.crop = crop
        rec = self.session.camera
        self.camera = rec if crop is None else crop_camera(rec, *crop)

    def reset(self, seed: int, yaw_rad: float, pitch_rad: float) -> None:
        s = self.session
        s.windows.restart()
        self._start = s.start_us(100_000)

    def window(self, t0_us, t1_us, t_fb_us, angles_rad) -> SourceWindow:
        s, start = self.session, self._start
        src = s.windows.take(start + t0_us, start + t1_us)
        truth = s.truth_in(start + t0_us, start + t1_us)
        if truth is not None:
            truth = dataclasses.replace(truth, t_us=truth.t_us - start)
        if self.crop is None:
            events = src.copy()
            events["t"] -= start
            return SourceWindow(events, truth)
        seen = PoseTrack(t_fb_us + start, gimbal_quat_xyzw(angles_rad[:, 0], angles_rad[:, 1]))
        events = reproject_events(
            src, start + t0_us, start + t1_us, s.camera, s.poses, self.camera, seen
        )
        events["t"] -= start
        if truth is not None and truth.track_id.size:
            R = seen.at(truth.t_us + start)[0]
            _, _, valid = self.camera.ray_to_pixel(ray_of_bearing(truth.az_rad, truth.el_rad) @ R)
            truth = dataclasses.replace(truth, in_view=np.asarray(valid, bool))
        return SourceWindow(events, truth)

    def close(self) -> None:
        self.session.windows.close()


# --------------------------------------------------------------------------- cameras
def _metavision(device: str) -> tuple[Iterator[np.ndarray], tuple[int, int], Callable[[], None]]:
    try:
        from metavision_core.event_io import EventsIterator
    except ImportError as exc:
        raise ImportError(
            "camera:metavision needs the Metavision SDK's Python bindings (metavision_core): "
            "install Prophesee's Metavision SDK or OpenEB and put its Python modules on "
            f"PYTHONPATH ({exc})"
        ) from exc
    it = EventsIterator(input_path=device, mode="delta_t", delta_t=1000)
    h, w = it.get_size()

    def batches() -> Iterator[np.ndarray]:
        for ev in it:
            out = np.empty(ev.size, EVENTS_DTYPE)
            out["t"], out["x"], out["y"], out["p"] = ev["t"], ev["x"], ev["y"], ev["p"]
            yield out

    return batches(), (w, h), lambda: None


def _dv(device: str) -> tuple[Iterator[np.ndarray], tuple[int, int], Callable[[], None]]:
    try:
        import dv_processing as dv
    except ImportError as exc:
        raise ImportError(
            f"camera:dv needs iniVation's dv-processing (pip install dv-processing) ({exc})"
        ) from exc
    cam = dv.io.CameraCapture(device) if device else dv.io.CameraCapture()
    w, h = cam.getEventResolution()

    def batches() -> Iterator[np.ndarray]:
        while cam.isRunning():
            batch = cam.getNextEventBatch()
            if batch is None:
                time.sleep(0.0005)
                continue
            ev = batch.numpy()
            out = np.empty(ev.size, EVENTS_DTYPE)
            out["t"], out["x"], out["y"] = ev["timestamp"], ev["x"], ev["y"]
            out["p"] = ev["polarity"]
            yield out

    return batches(), (int(w), int(h)), lambda: None


CAMERA_PLUGINS: dict[str, Callable[[str], tuple[Iterator[np.ndarray], tuple[int, int], Any]]] = {
    "metavision": _metavision,
    "dv": _dv,
}
"""Live camera plugins by name: ``open(device) -> (batches, (width, height), close)``."""


class CameraSource:
    """A live camera (``camera:PLUGIN[:DEVICE]``): a reader thread buffers its event batches;
    a window waits (up to ``timeout_s``) until the camera's clock has passed its end.

    Args:
        plugin: a name of :data:`CAMERA_PLUGINS`.
        device: the plugin's device (a serial number, a camera name; empty: the first).
        calibration: the camera's calibration (``CameraModel``); default a pinhole of
            ``hfov_deg`` over the sensor's size.
    """

    def __init__(
        self,
        plugin: str,
        device: str = "",
        *,
        calibration: CameraModel | None = None,
        hfov_deg: float | None = None,
        timeout_s: float = 1.0,
    ) -> None:
        if plugin not in CAMERA_PLUGINS:
            raise ValueError(f"camera plugin {plugin!r} is not one of {sorted(CAMERA_PLUGINS)}")
        batches, (w, h), self._close = CAMERA_PLUGINS[plugin](device)
        if calibration is None:
            if hfov_deg is None:
                raise ValueError(f"camera:{plugin}: give its calibration or hfov_deg")
            calibration = CameraModel.pinhole(w, h, hfov_deg)
        self.camera, self.timeout_s = calibration, timeout_s
        self._batches = batches
        self._buf: list[np.ndarray] = []
        self._lock = threading.Lock()
        self._offset_us: int | None = None  # episode = camera + offset
        self._latest = -(2**62)
        self._t0_ns = time.monotonic_ns()
        self._running = True
        self._thread = threading.Thread(target=self._read, name="camera", daemon=True)
        self._thread.start()

    def _read(self) -> None:
        for ev in self._batches:
            if not self._running:
                break
            if not ev.size:
                continue
            with self._lock:
                if self._offset_us is None:
                    now_us = (time.monotonic_ns() - self._t0_ns) // 1000
                    self._offset_us = int(now_us - ev["t"][0])
                ev = ev.copy()
                ev["t"] += self._offset_us
                self._buf.append(ev)
                self._latest = int(ev["t"][-1])

    def reset(self, seed: int, yaw_rad: float, pitch_rad: float) -> None:
        with self._lock:
            self._buf.clear()
            self._t0_ns = time.monotonic_ns()
            self._offset_us = None

    def window(self, t0_us, t1_us, t_fb_us, angles_rad) -> SourceWindow:
        deadline = time.monotonic() + self.timeout_s
        while self._latest < t1_us and time.monotonic() < deadline:
            time.sleep(0.001)
        with self._lock:
            buf = np.concatenate(self._buf) if self._buf else np.zeros(0, EVENTS_DTYPE)
            keep = buf["t"] >= t1_us
            self._buf = [buf[keep]]
        ev = buf[(buf["t"] >= t0_us) & (buf["t"] < t1_us)]
        return SourceWindow(ev[np.argsort(ev["t"], kind="stable")])

    def close(self) -> None:
        self._running = False
        self._close()


def open_source(spec: str, **kwargs: Any) -> EventSource:
    """The source of a ``--source`` spec: ``sim``, ``replay:REC``, ``camera:PLUGIN[:DEVICE]``.
    ``kwargs``: the sim source's ``scenario``, ``intruders``, ``binning``; a replay's
    ``crop``, ``hfov_deg``; a camera's ``calibration``, ``hfov_deg``."""
    kind, _, rest = spec.partition(":")
    take = lambda *names: {k: kwargs[k] for k in names if kwargs.get(k) is not None}  # noqa: E731
    if kind == "sim" and not rest:
        return SimSource(**take("scenario", "intruders", "binning"))
    if kind == "replay" and rest:
        return ReplaySource(rest, **take("crop", "hfov_deg"))
    if kind == "camera" and rest:
        plugin, _, device = rest.partition(":")
        return CameraSource(plugin, device, **take("calibration", "hfov_deg"))
    raise ValueError(
        f"source {spec!r}: expected sim, replay:REC or camera:PLUGIN[:DEVICE] "
        f"(plugins: {', '.join(CAMERA_PLUGINS)})"
    )
