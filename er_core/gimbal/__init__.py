"""Gimbal link: the host side of GBL1 (the native protocol) and MAVLink Gimbal Protocol v2,
one interface for both, plus a device emulator on a pseudo-terminal.

```python
from er_core.gimbal import open_link, JointLimits
link = open_link("gbl1", "/dev/ttyACM0", limits=JointLimits.from_degrees((-90, 90), (0, 60), 90))
info = link.connect()                  # handshake, first feedback, first clock-sync burst
link.command_angles(0.2, 0.3)          # [rad]; TargetError outside limits, LinkUnhealthy
fb = link.feedback_between(t0_ns, t1_ns)   # samples in a host-clock window
t_ns = link.to_host_ns(fb.t_dev_us)        # device stamps on the host clock
link.status()                          # health + stats, flat (the env's info["link"])
link.close()                           # parks (or relaxes) first
```
The modules: :mod:`~er_core.gimbal.gbl1` (codec), :mod:`~er_core.gimbal.crc`,
:mod:`~er_core.gimbal.link` (threads, health, safety), :mod:`~er_core.gimbal.gbl1_link`,
:mod:`~er_core.gimbal.mavlink` (pymavlink, imported when used),
:mod:`~er_core.gimbal.clock` (offset and drift), :mod:`~er_core.gimbal.emulator` and
:mod:`~er_core.gimbal.devices` (the device side).
"""

from __future__ import annotations

from typing import Any

from er_core.gimbal.clock import ClockMap, ClockSync, TriggerSync
from er_core.gimbal.gbl1_link import Gbl1Link
from er_core.gimbal.link import GimbalLink, LinkSettings
from er_core.gimbal.mavlink import MavlinkLink
from er_core.gimbal.types import (
    DeviceInfo,
    FeedbackSamples,
    Health,
    JointLimits,
    LinkError,
    LinkStats,
    LinkUnhealthy,
    TargetError,
)

__all__ = [
    "LINKS",
    "ClockMap",
    "ClockSync",
    "DeviceInfo",
    "FeedbackSamples",
    "Gbl1Link",
    "GimbalLink",
    "Health",
    "JointLimits",
    "LinkError",
    "LinkSettings",
    "LinkStats",
    "LinkUnhealthy",
    "MavlinkLink",
    "TargetError",
    "TriggerSync",
    "open_link",
]

LINKS: dict[str, type[GimbalLink]] = {"gbl1": Gbl1Link, "mavlink": MavlinkLink}
"""Link classes by protocol name."""


def open_link(protocol: str, port: str, **kwargs: Any) -> GimbalLink:
    """A link (not yet connected) for ``protocol`` ("gbl1" | "mavlink") on ``port``;
    ``kwargs`` go to the class (``limits``, ``settings``, ``on_fault``; MAVLink also
    ``status_hz``, ``sysid``)."""
    if protocol not in LINKS:
        raise ValueError(f"protocol={protocol!r} is not one of {sorted(LINKS)}")
    return LINKS[protocol](port, **kwargs)
