"""Episode recordings: every episode of an env written as a recording that the replay backend
plays back (``ScanEnv(..., record_to=DIR)``).

One directory per episode, ``DIR/episode_0000``, ``episode_0001``, ... (numbering continues
after the ones already there), through :class:`er_core.io.RecordingWriter` (atomic: a
half-written episode never appears under its final name):

* ``events.npy``, ``poses.csv`` (the gimbal's joint feedback, ``t_us,yaw_rad,pitch_rad``,
  where the backend has it; attitudes otherwise), ``labels.csv`` (every object, where the
  backend labels its windows), ``meta.yaml`` (camera, seed, the env's name, window, field
  of regard);
* ``truth.csv``: the env's own per-window :class:`~er_env.types.Truth` (what the task book
  scored against), so a replay scores exactly as the live episode did;
* ``actions.csv``: per step, the action as given (``a0..ak``), the gimbal target it became,
  and the reward;
* ``detections.csv``: the detector's verified candidates of every window (``info["detections"]``).

An episode ends at the next ``reset`` or at ``close``. Replaying it in ``follow`` mode with
the same env config feeds the detector the same events and attitude samples window by
window, so it gives the same detections (``tests/env/test_env_replay.py``).
"""

from __future__ import annotations

import re
from pathlib import Path
from typing import Any

import numpy as np

from er_core.io import RecordingWriter
from er_core.io.recording import POSE_YP_DTYPE
from er_env.types import TRUTH_DTYPE, Frame, GimbalState, truth_rows

DETECTION_DTYPE = np.dtype(
    [("t_us", "<i8"), ("track_id", "<i8"), ("x0", "<i4"), ("y0", "<i4"), ("x1", "<i4"),
     ("y1", "<i4"), ("az_rad", "<f8"), ("el_rad", "<f8"), ("freq_hz", "<f8"),
     ("confidence", "<f8"), ("support", "<i8"), ("accepted", "u1")]
)  # fmt: skip
"""Rows of ``detections.csv``: one per verified candidate, ``t_us`` the window's end."""


def _next_index(root: Path) -> int:
    names = (re.fullmatch(r"episode_(\d+)", p.name) for p in root.glob("episode_*"))
    taken = [int(m.group(1)) for m in names if m]
    return max(taken, default=-1) + 1


class EpisodeRecorder:
    """Writes the episodes of one env under ``root``.

    Args:
        root: the directory of the episodes (created if absent).
        meta: what every episode's ``meta.yaml`` carries (camera, env name, window, field).
    """

    def __init__(self, root: str | Path, meta: dict[str, Any]) -> None:
        self.root = Path(root)
        self.root.mkdir(parents=True, exist_ok=True)
        self.meta = dict(meta)
        self._writer: RecordingWriter | None = None
        self.written: list[Path] = []

    def begin(self, seed: int | None, backend_seed: int, gimbal: GimbalState) -> None:
        """Start an episode (ends the one before): the reset's seeds and gimbal state."""
        self.end()
        path = self.root / f"episode_{_next_index(self.root):04d}"
        start = {"seed": seed, "backend_seed": backend_seed}
        start["gimbal_rad"] = [gimbal.yaw_rad, gimbal.pitch_rad]
        meta = {**self.meta, "reset": start}
        self._writer = RecordingWriter(path, meta).__enter__()
        self._truth: list[np.ndarray] = []
        self._has_truth = False
        self._actions: list[tuple] = []
        self._detections: list[tuple] = []

    def add(
        self,
        frame: Frame,
        action: Any,
        target: tuple[float, float],
        reward: float,
        detections: list[dict[str, Any]] = (),
    ) -> None:
        """One window, the action that led to it and the detections made in it."""
        w = self._writer
        if w is None:
            return
        if frame.feedback is not None:
            t, ang = frame.feedback
            poses = np.zeros(t.size, POSE_YP_DTYPE)
            poses["t_us"], poses["yaw_rad"], poses["pitch_rad"] = t, ang[:, 0], ang[:, 1]
        else:
            poses = frame.poses
        w.append(frame.events, poses, frame.labels() if frame.labels is not None else None)
        if frame.truth is not None:
            self._has_truth = True
            self._truth.append(truth_rows(frame.truth))
        for d in detections:
            x0, y0, x1, y1 = d["bbox"]
            self._detections.append(
                (frame.t1_us, d["track_id"], x0, y0, x1, y1, d["az_rad"], d["el_rad"],
                 d["freq_hz"], d["confidence"], d["support"], d["accepted"])
            )  # fmt: skip
        a = np.asarray(action, dtype=np.float64).ravel()
        self._actions.append((len(self._actions), frame.t1_us, a, *target, reward))

    def _action_rows(self) -> np.ndarray:
        k = max((r[2].size for r in self._actions), default=1)
        dtype = np.dtype(
            [("step", "<i8"), ("t_us", "<i8")]
            + [(f"a{i}", "<f8") for i in range(k)]
            + [("target_yaw_rad", "<f8"), ("target_pitch_rad", "<f8"), ("reward", "<f8")]
        )
        rows = np.zeros(len(self._actions), dtype)
        for j, (step, t_us, a, yaw, pitch, reward) in enumerate(self._actions):
            rows[j] = (step, t_us, *a, yaw, pitch, reward)
        return rows

    def end(self) -> Path | None:
        """Close the current episode (nothing happens without one, or before its first
        step: an episode of no windows is not written). Returns its path."""
        w, self._writer = self._writer, None
        if w is None:
            return None
        if w.n_poses == 0:
            w.abort()
            return None
        if self._has_truth:
            truth = np.concatenate(self._truth) if self._truth else np.zeros(0, TRUTH_DTYPE)
            w.write_table("truth.csv", truth)
        w.write_table("actions.csv", self._action_rows())
        w.write_table("detections.csv", np.array(self._detections, DETECTION_DTYPE))
        w.close()
        self.written.append(w.path)
        return w.path
