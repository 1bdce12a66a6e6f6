"""The greedy heuristic: verify the best candidate, else look where it has been dark longest."""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from agents.baselines.common import ScanPolicy, angle_diff, positive_int, tile_cells
from er_env.observations import CANDIDATE_COLUMNS, MEMORY_CHANNELS

_VALID, _AZ, _EL, _CONF = (CANDIDATE_COLUMNS.index(c) for c in ("valid", "az", "el", "confidence"))
_CONFIRMED = CANDIDATE_COLUMNS.index("confirmed")
_SINCE = MEMORY_CHANNELS.index("since_observed")
_MEM_CONFIRMED = MEMORY_CHANNELS.index("confirmed")


class GreedyPolicy(ScanPolicy):
    """Verify the best candidate, else look where it has been dark longest (weighted).

    From the observation only. If the candidate table holds a valid, unconfirmed
    candidate with normalised confidence above ``min_confidence`` (not at a confirmed
    track of the memory, not recently rejected), the policy points at the best one (nearest
    tile / absolute action) and dwells on it, following its bearing, until it is confirmed
    (its ``confirmed`` column or the memory's ``confirmed`` channel) or rejected: absent
    from the table for ``patience`` windows in a row, or pointed at for ``max_dwell``
    windows. A rejected bearing is ignored for ``cooldown_steps``. A *new* candidate is
    taken only from a window in which the gimbal moved less than ``still_deg`` (from the
    gimbal of the previous observation): in the env, a slewing window's table is mostly scan
    clutter, often above the verifier's threshold. While following, a ``discrete_grid``
    policy stays on its tile as long as the tile's FOV contains the candidate, so bearing
    jitter at a tile edge does not slew back and forth. A candidate seen before at the same
    place in the image (within ``match_deg``) while the camera looked elsewhere moves with
    the camera (a hot pixel) and is ignored; sightings are kept ``cooldown_steps``.
    Otherwise it goes to the
    tile with the largest priority x ``since_observed`` (mean over the memory cells inside
    the tile's FOV; priority of the sector containing the tile centre, the task's
    ``unsectored_priority`` elsewhere) and dwells there ``dwell_steps`` windows. Ties go to
    the lowest tile index (row-major from the top-left) / the first table row.

    Args:
        dwell_steps: windows per chosen tile.
        min_confidence: candidate confidence floor on the observation's scale (0.5 = the
            verifier's threshold).
        patience: windows a followed candidate may be missing before it is rejected.
        max_dwell: windows at most on one candidate.
        match_deg: a table row this close to the followed bearing is the same candidate,
            and a candidate this close to a rejected bearing is ignored [deg].
        cooldown_steps: windows a rejected bearing stays ignored.
        still_deg: largest gimbal motion between two observations whose window may
            start a new candidate [deg].
        still_rate_deg_s: > 0: a window after more motion still counts as still when the
            gimbal's end-of-window rate is below this [deg/s]. For a policy that observes
            every k-th window (``repeat=k``, or behind ``er_env.wrappers.ActionRepeat``),
            whose observations are k windows apart: the motion between them says nothing
            about the last window, which a slew of less than k - 1 windows leaves still.
        max_stay: > 0: after this many actions in a row on the same tile / attitude, the
            followed candidate is rejected and the policy goes to the best other tile
            (no new candidate that call). A still camera sees a steady trickle of clutter
            candidates above the floor, each at a new bearing: without a cap greedy can
            chase them on one tile until the episode ends. 0: no cap.
    """

    name = "greedy"

    def __init__(
        self,
        env: Any,
        *,
        seed: int = 0,
        dwell_steps: int = 6,
        min_confidence: float = 0.25,
        patience: int = 5,
        max_dwell: int = 20,
        match_deg: float = 1.5,
        cooldown_steps: int = 50,
        still_deg: float = 0.5,
        still_rate_deg_s: float = 0.0,
        max_stay: int = 0,
    ) -> None:
        self.dwell_steps = positive_int("dwell_steps", dwell_steps)
        if isinstance(max_stay, bool) or not isinstance(max_stay, int) or max_stay < 0:
            raise ValueError(f"max_stay={max_stay!r} must be an integer >= 0")
        self.max_stay = max_stay
        self.patience = positive_int("patience", patience)
        self.max_dwell = positive_int("max_dwell", max_dwell)
        self.cooldown_steps = positive_int("cooldown_steps", cooldown_steps)
        if not 0.0 <= min_confidence < 1.0:
            raise ValueError(f"{min_confidence=} must be in [0, 1)")
        if match_deg <= 0:
            raise ValueError(f"{match_deg=} must be > 0")
        if still_deg < 0 or still_rate_deg_s < 0:
            raise ValueError(f"{still_deg=} and {still_rate_deg_s=} must be >= 0")
        self.min_confidence, self.match_rad = float(min_confidence), math.radians(match_deg)
        self.still_rad = math.radians(still_deg)
        self.still_rate = math.radians(still_rate_deg_s)
        super().__init__(env, seed=seed)

    def _build(self) -> None:
        u = self.env
        self.tiles = self.tile_grid()
        if self.action_type == "discrete_grid":
            self._tile_actions = [self.tile_action(int(k)) for k in np.flatnonzero(self.admissible)]
        else:
            self._tile_actions = [self.aim(*t) for t in self.tiles]
        unsectored = u.task.cfg.unsectored_priority
        by_name = {s.name: s.priority for s in u.task.sectors}
        self.tile_priority = np.array(  # (n_tiles,)
            [by_name.get(u.task.sector_of(*t), unsectored) for t in self.tiles]
        )
        masks = tile_cells(u.observation.grid, self.tiles, self.hfov_rad, self.vfov_rad)
        self._masks = masks.reshape(len(self.tiles), -1).astype(np.float64)  # (n_tiles, n_cells)
        self._cells = self._masks.sum(axis=1)  # (n_tiles,)

    def _reset(self) -> None:
        self._cand: tuple[float, float] | None = None  # followed bearing [rad]
        self._cand_steps = 0
        self._absent = 0
        self._rejected: list[tuple[float, float, int]] = []  # (az, el, until step)
        # candidates of still windows: (offset from the optical axis, bearing, until step)
        self._sightings: list[tuple[tuple[float, float], tuple[float, float], int]] = []
        self._tile: int | None = None
        self._tile_left = 0
        self._gimbal: tuple[float, float] | None = None  # of the previous observation [rad]
        self._aimed: np.ndarray | None = None  # action while following
        self._last: np.ndarray | None = None  # the previous action
        self._stay = 0  # actions in a row equal to it

    # -- observation reading
    def tile_scores(self, memory: np.ndarray) -> np.ndarray:
        """Priority x mean ``since_observed`` of each tile, (n_tiles,) float64."""
        since = memory[_SINCE].astype(np.float64).ravel()
        return self.tile_priority * (self._masks @ since) / self._cells

    def _rows(self, cand: np.ndarray) -> list[tuple[int, float, float]]:
        return [
            (i, *self.bearing(cand[i, _AZ], cand[i, _EL]))
            for i in range(cand.shape[0])
            if cand[i, _VALID] >= 0.5
        ]

    def _near(self, a: tuple[float, float], b: tuple[float, float]) -> bool:
        return self._distance(a, b) <= self.match_rad

    def _confirmed_cell(self, memory: np.ndarray, az: float, el: float) -> bool:
        idx = int(self.env.observation.grid.index(np.array([az]), np.array([el]))[0])
        return idx >= 0 and memory[_MEM_CONFIRMED].ravel()[idx] >= 0.5

    def best_candidate(self, obs: dict[str, np.ndarray]) -> tuple[float, float] | None:
        """Bearing [rad] of the most confident candidate worth verifying, or None."""
        cand, mem = obs["candidates"], obs["memory"]
        self._rejected = [r for r in self._rejected if r[2] > self.steps]
        best, best_conf = None, -1.0
        for i, az, el in self._rows(cand):
            conf = float(cand[i, _CONF])
            if (
                conf <= self.min_confidence
                or cand[i, _CONFIRMED] >= 0.5
                or conf <= best_conf
                or self._confirmed_cell(mem, az, el)
                or any(self._near((az, el), r[:2]) for r in self._rejected)
                or self._camera_fixed(az, el)
            ):
                continue
            best, best_conf = (az, el), conf
        return best

    def _offset(self, az: float, el: float) -> tuple[float, float]:
        """Bearing relative to the optical axis of the latest observation [rad]."""
        assert self._gimbal is not None
        yaw, pitch = self._gimbal
        return float(angle_diff(az, yaw)) * math.cos(el), el - pitch

    def _camera_fixed(self, az: float, el: float) -> bool:
        """Seen before at the same place in the image but elsewhere in the world: an
        artefact that moves with the camera (a hot pixel), not a target."""
        off = self._offset(az, el)
        return any(
            math.dist(off, o) <= self.match_rad and not self._near((az, el), b)
            for o, b, _ in self._sightings
        )

    def _sight(self, cand: np.ndarray) -> None:
        """Remember this (still) window's candidates above the floor."""
        until = self.steps + self.cooldown_steps
        kept = [s for s in self._sightings if s[2] > self.steps]
        for i, az, el in self._rows(cand):
            if cand[i, _CONF] <= self.min_confidence:
                continue
            off = self._offset(az, el)
            kept = [
                s for s in kept if not (math.dist(off, s[0]) <= 1e-3 and self._near((az, el), s[1]))
            ]
            kept.append((off, (az, el), until))
        self._sightings = kept

    # -- decision
    def _follow(self, obs: dict[str, np.ndarray]) -> None:
        """Update the followed candidate from this window's table; drop it when done."""
        assert self._cand is not None
        cand, mem = obs["candidates"], obs["memory"]
        hits = [(i, az, el) for i, az, el in self._rows(cand) if self._near((az, el), self._cand)]
        if hits:
            i, az, el = min(hits, key=lambda h: self._distance(h[1:], self._cand))
            self._cand, self._absent = (az, el), 0
            if cand[i, _CONFIRMED] >= 0.5 or self._confirmed_cell(mem, az, el):
                self._cand = None  # confirmed: done
                return
        else:
            self._absent += 1
        if self._absent >= self.patience or self._cand_steps >= self.max_dwell:
            self._reject()

    def _still(self, obs: dict[str, np.ndarray]) -> bool:
        """Whether the gimbal moved less than ``still_deg`` over the observed window."""
        g = obs["gimbal"]
        now = self.bearing(*g[:2])
        prev, self._gimbal = self._gimbal, now
        if prev is None or self._distance(now, prev) <= self.still_rad:
            return True
        rate = math.hypot(float(g[2]), float(g[3])) * self.env.observation.max_rate
        return self.still_rate > 0 and rate <= self.still_rate

    @staticmethod
    def _distance(a: tuple[float, float], b: tuple[float, float]) -> float:
        daz = float(angle_diff(a[0], b[0])) * math.cos(0.5 * (a[1] + b[1]))
        return math.hypot(daz, a[1] - b[1])

    def _aim_at(self, az: float, el: float) -> np.ndarray:
        if self.action_type == "discrete_grid" and self._aimed is not None:
            yaw, pitch = self._grid[int(self._aimed)]
            if (
                abs(float(angle_diff(az, yaw))) <= 0.5 * self.hfov_rad
                and abs(el - pitch) <= 0.5 * self.vfov_rad
            ):
                return self._aimed.copy()
        self._aimed = self.aim(az, el)
        return self._aimed.copy()

    def _act(self, obs: dict[str, np.ndarray], deterministic: bool) -> np.ndarray:
        a = self._decide(obs)
        if self.max_stay and self._last is not None and np.array_equal(a, self._last):
            self._stay += 1
            if self._stay > self.max_stay:
                a = self._leave(obs, a)
        if self._last is None or not np.array_equal(a, self._last):
            self._stay = 1
        self._last = a.copy()
        return a

    def _decide(self, obs: dict[str, np.ndarray]) -> np.ndarray:
        """The action before the ``max_stay`` cap: the followed candidate, else a tile."""
        self._update_candidate(obs)
        if self._cand is not None:
            self._cand_steps += 1
            self._tile, self._tile_left = None, 0
            return self._aim_at(*self._cand)
        return self._dwell_on_tile(obs["memory"])

    def _update_candidate(self, obs: dict[str, np.ndarray]) -> None:
        """Follow the current candidate, or take a new one from a still window; remember
        a still window's sightings."""
        still = self._still(obs)
        if self._cand is not None:
            self._follow(obs)
        if self._cand is None:
            self._cand = self.best_candidate(obs) if still else None
            self._cand_steps, self._absent, self._aimed = 0, 0, None
        if still:
            self._sight(obs["candidates"])

    def _dwell_on_tile(self, memory: np.ndarray) -> np.ndarray:
        """The current tile for ``dwell_steps`` windows, then the best-scoring one."""
        if self._tile is None or self._tile_left <= 0:
            self._tile = int(np.argmax(self.tile_scores(memory)))
            self._tile_left = self.dwell_steps
        self._tile_left -= 1
        return self._tile_actions[self._tile].copy()

    def _reject(self) -> None:
        """Drop the followed candidate and ignore its bearing for ``cooldown_steps``."""
        assert self._cand is not None
        self._rejected.append((*self._cand, self.steps + self.cooldown_steps))
        self._cand = None

    def _leave(self, obs: dict[str, np.ndarray], stayed: np.ndarray) -> np.ndarray:
        """After ``max_stay`` actions in a row equal to ``stayed``: reject the followed
        candidate and go to the best other tile (``dwell_steps`` windows, this one included)."""
        if self._cand is not None:
            self._reject()
            self._aimed = None
        scores = self.tile_scores(obs["memory"])
        same = [np.array_equal(t, stayed) for t in self._tile_actions]
        self._tile = int(np.argmax(np.where(same, -np.inf, scores)))
        self._tile_left = self.dwell_steps - 1
        return self._tile_actions[self._tile].copy()
