"""The oracle: points at the true drones (ground truth; the upper bound of normalised scores)."""

from __future__ import annotations

from typing import Any

import numpy as np

from agents.baselines.common import ScanPolicy


class OraclePolicy(ScanPolicy):
    """Upper bound for normalised scores: points at the true drones. **Evaluation only;
    reads ground truth** (``env.unwrapped.truth`` and the task book), which no deployable
    policy has.

    Among the drones not yet resolved (detected or breached), those within the task's
    watch range rank by the priority of the sector containing them (the task's
    ``unsectored_priority`` outside every sector), then by range (nearest to the perimeter
    first); the policy points at the first and stays on it until it is resolved, switching
    only to a drone of a higher rank class (watched, priority). With none within the watch
    range it pre-positions on the nearest unresolved drone; with none left (or no ground
    truth, as on a real gimbal) it holds its last action.
    """

    name = "oracle"

    def _reset(self) -> None:
        self._target: int | None = None  # track id
        self._last: np.ndarray | None = None

    def _rank(self, truth: Any, k: int) -> tuple[bool, float]:
        task = self.env.task
        watched = bool(truth.range_m[k] <= task.cfg.watch_range_m)
        if not watched:
            return False, 0.0
        sec = task.sector_of(float(truth.az_rad[k]), float(truth.el_rad[k]))
        prio = {s.name: s.priority for s in task.sectors}.get(sec, task.cfg.unsectored_priority)
        return True, float(prio)

    def choose(self) -> int | None:
        """Index into ``env.unwrapped.truth`` of the drone to look at, or None."""
        truth, targets = self.env.truth, self.env.task.targets
        if truth is None:
            return None
        open_ = [
            k
            for k, tid in enumerate(truth.track_id.tolist())
            if tid not in targets or not targets[tid].resolved
        ]
        if not open_:
            self._target = None
            return None
        best = max(open_, key=lambda k: (*self._rank(truth, k), -float(truth.range_m[k]), -k))
        ids = truth.track_id.tolist()
        if self._target in ids:
            cur = ids.index(self._target)
            if cur in open_ and self._rank(truth, cur) == self._rank(truth, best):
                return cur
        self._target = int(ids[best])
        return best

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        k = self.choose()
        if k is not None:
            truth = self.env.truth
            self._last = self.aim(float(truth.az_rad[k]), float(truth.el_rad[k]))
        elif self._last is None:
            self._last = self.aim(*self.bearing(*obs["gimbal"][:2]))
        return self._last.copy()
