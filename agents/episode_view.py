"""One scan episode shown two ways: the env's panel of its first windows as a clip, and a
figure of the whole episode (where the gimbal looked, where the drones were, when each was
watched, detected or breached), both written by :class:`EpisodeRecorder`, the
``on_step`` hook of :func:`agents.evaluate.run_episode`.

The clip needs an env made with ``render_mode="rgb_array"`` (rendering reads the env's
state and changes nothing in the episode); the figure needs only ``info``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np


@dataclass
class DroneTrace:
    """One drone's true bearing over the episode, and its events [s from the start]."""

    t_s: list[float] = field(default_factory=list)
    az_deg: list[float] = field(default_factory=list)
    el_deg: list[float] = field(default_factory=list)
    watched_s: float | None = None
    detected_s: float | None = None
    breached_s: float | None = None


class EpisodeRecorder:
    """Collects an episode step by step (call it as ``on_step(env, info)``), then
    :meth:`close` writes the figure.

    Args:
        mp4: the clip's path (None: no clip).
        png: the figure's path.
        steps: windows in the clip (its first ones).
        title: the figure's title (policy, env, seed).
    """

    def __init__(self, mp4: Path | None, png: Path, *, steps: int, title: str) -> None:
        if steps < 0:
            raise ValueError(f"steps={steps} must be >= 0")
        self.mp4, self.png, self.steps, self.title = mp4, Path(png), steps, title
        self.clip = None
        self.t_s: list[float] = []
        self.gimbal_deg: list[tuple[float, float]] = []
        self.drones: dict[int, DroneTrace] = {}
        self.sectors: list[Any] = []
        self.hfov_deg = self.vfov_deg = 0.0

    def __call__(self, env: Any, info: dict) -> None:
        u = env.unwrapped
        if not self.t_s:
            self._start(env)
        t = info["t_us"] * 1e-6
        self.t_s.append(t)
        yaw, pitch = (math.degrees(float(v)) for v in info["gimbal_rad"])
        self.gimbal_deg.append((yaw, pitch))
        truth = info.get("truth")
        if truth is not None:
            for k, tid in enumerate(truth["track_id"]):
                d = self.drones.setdefault(int(tid), DroneTrace())
                d.t_s.append(t)
                d.az_deg.append(math.degrees(float(truth["az_rad"][k])))
                d.el_deg.append(math.degrees(float(truth["el_rad"][k])))
                if truth["breached"][k] and d.breached_s is None:
                    d.breached_s = t
        for tid, st in u.task.targets.items():
            d = self.drones.setdefault(int(tid), DroneTrace())
            if st.watched_us is not None:
                d.watched_s = st.watched_us * 1e-6
            if st.detected_us is not None:
                d.detected_s = st.detected_us * 1e-6
        if self.clip is not None and self.clip.frames < self.steps:
            self.clip.write(env.render())

    def _start(self, env: Any) -> None:
        u = env.unwrapped
        self.sectors = list(u.task.sectors)
        cam = u.backend.camera
        self.hfov_deg, self.vfov_deg = math.degrees(cam.hfov_rad), math.degrees(cam.vfov_rad)
        if self.mp4 is not None and self.steps > 0:
            from er_env.render import ClipWriter

            self.clip = ClipWriter(self.mp4, env.metadata.get("render_fps", 10))

    @property
    def frames(self) -> int:
        """Frames written into the clip."""
        return 0 if self.clip is None else self.clip.frames

    def close(self) -> list[str]:
        """Finish the clip and write the figure; returns its legend's labels."""
        if self.clip is not None:
            self.clip.close()
        return plot_episode(self, self.png)


SECTOR_COLOURS = ("tab:green", "tab:purple", "tab:olive", "tab:cyan", "tab:pink")


def plot_episode(rec: EpisodeRecorder, path: Path) -> list[str]:
    """Azimuth and elevation against time: the protected sectors (bands), the gimbal's
    pointing and field of view, each drone's true bearing with its watched / detected /
    breached instants; a legend names every mark (its labels are returned)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, axes = plt.subplots(2, 1, figsize=(9, 5.6), sharex=True, height_ratios=(2, 1))
    t = np.array(rec.t_s)
    g = np.array(rec.gimbal_deg).reshape(-1, 2)
    colours = plt.get_cmap("tab10").colors
    for ax, i, fov, name in ((axes[0], 0, rec.hfov_deg, "azimuth"),
                             (axes[1], 1, rec.vfov_deg, "elevation")):  # fmt: skip
        for k, s in enumerate(rec.sectors if i == 0 else rec.sectors[:1]):
            lo, hi = (math.degrees(v) for v in (s.az_rad if i == 0 else s.el_rad))
            ax.axhspan(lo, hi, color=SECTOR_COLOURS[k % len(SECTOR_COLOURS)], alpha=0.15, lw=0,
                       label=f"sector {s.name}" if i == 0 else None)  # fmt: skip
        if t.size:
            ax.fill_between(t, g[:, i] - fov / 2, g[:, i] + fov / 2, color="0.6", alpha=0.35,
                            lw=0, label="field of view" if i == 0 else None)  # fmt: skip
            ax.plot(t, g[:, i], color="0.25", lw=0.8, label="gimbal pointing" if i == 0 else None)
        for k, (tid, d) in enumerate(sorted(rec.drones.items())):
            _plot_drone(ax, d, i, colours[k % 10], f"drone {tid}" if i == 0 else None)
        ax.set_ylabel(f"{name} [deg]")
        ax.grid(alpha=0.25)
    for marker, label in MARKS:
        axes[0].plot([], [], marker, color="0.7", mec="k", mew=0.6, ls="none", label=label)
    axes[1].set_xlabel("time [s]")
    detected = sum(d.detected_s is not None for d in rec.drones.values())
    axes[0].set_title(f"{rec.title}: {detected} of {len(rec.drones)} drones detected", fontsize=10)
    legend = axes[0].legend(fontsize=7, loc="upper left", bbox_to_anchor=(1.01, 1.0))
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return [t.get_text() for t in legend.get_texts()]


MARKS = (
    ("o", "watched (in a sector's watch volume)"),
    ("*", "confirmed track (detected)"),
    ("X", "breach (reached the site)"),
)
"""The marks of a drone's instants, in :class:`DroneTrace` field order."""


def _plot_drone(ax: Any, d: DroneTrace, i: int, colour: Any, label: str | None) -> None:
    """One drone's bearing line (azimuth ``i=0`` / elevation ``i=1``) and its instants."""
    if not d.t_s:
        return
    t = np.array(d.t_s)
    y = np.array(d.az_deg if i == 0 else d.el_deg)
    ax.plot(t, y, color=colour, lw=1.6, label=None if label is None else f"{label} (truth)")
    for when, (marker, _) in zip((d.watched_s, d.detected_s, d.breached_s), MARKS, strict=True):
        if when is None or when < t[0]:
            continue
        k = min(int(np.searchsorted(t, when)), t.size - 1)
        ax.plot(t[k], y[k], marker, color=colour, ms=10 if marker == "*" else 6, mec="k",
                mew=0.6, ls="none")  # fmt: skip
