"""Backends: where a window's events, pose track and (optional) ground truth come from.

Design notes. The env talks to every source through one small protocol, :class:`Backend`:
``reset(seed)``, ``command(yaw, pitch)``, ``read(window_us) -> Frame``, ``close()``. A
command is a *request*: the backend decides when it takes effect, so a real gimbal with link
latency and a clock offset maps its own feedback onto the event clock inside ``read`` and
returns the attitude it really had (``Frame.gimbal``); a replay ignores commands
(``follows_commands = False``) and plays the recording; the synthetic backend runs the
world's gimbal model, so a far target costs real slew time during which the camera sees
scan clutter. Ground truth is optional (``Frame.truth is None`` on a real gimbal) and is
only ever put in ``info``, never in the observation. The synthetic world computes its truth
(the drones at each window's midpoint) and the backend passes it on. The intruders come from
an injected :class:`~er_core.sim.DroneGenerator` (the sampler of the scenario's random
targets too); the world adds its draws at reset, with the backend's own stream. The value
types (``Frame``, ``GimbalState``, ``GimbalLimits``, ``Truth``) are in :mod:`er_env.types`.
"""

from __future__ import annotations

from typing import Any, Protocol

from er_core.camera import CameraModel
from er_env.gimbal_backend import GimbalBackend
from er_env.replay import ReplayBackend
from er_env.synthetic import SyntheticBackend
from er_env.types import Frame, GimbalLimits, GimbalState, Truth

# the value types live in er_env.types; importing them from here keeps working
__all__ = [
    "BACKENDS",
    "Backend",
    "Frame",
    "GimbalBackend",
    "GimbalLimits",
    "GimbalState",
    "ReplayBackend",
    "SyntheticBackend",
    "Truth",
]


class Backend(Protocol):
    camera: CameraModel
    limits: GimbalLimits
    follows_commands: bool

    def reset(self, seed: int | None = None) -> GimbalState: ...

    def command(self, yaw_rad: float, pitch_rad: float) -> None: ...

    def read(self, window_us: int) -> Frame: ...

    def close(self) -> None: ...


BACKENDS: dict[str, Any] = {
    "synthetic": SyntheticBackend,
    "replay": ReplayBackend,
    "gimbal": GimbalBackend,
}
"""Backends by ``type``; each takes its own keyword arguments."""
