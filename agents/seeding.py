"""Scenario seeds for training, model selection and evaluation.

Design notes. A scenario seed fixes a whole episode (``reset(seed=s)``: intruders, sensor
noise, encoder noise). Training, validation and test draw from the disjoint ranges
``er_env.TRAIN_SEEDS``, ``VAL_SEEDS`` and ``TEST_SEEDS``. Vector envs autoreset with
``seed=None`` and SB3's ``VecEnv.seed(s)`` hands sub-env i the seed ``s + i`` (which would
overlap between runs with neighbouring ``--seed``), so the seeds are owned by a wrapper,
:class:`ScenarioSeeds`, that replaces whatever seed ``reset`` receives:

* training worker i of run ``--seed S`` is seeded once with ``S * 1000 + i``
  (:func:`train_seeds`), and its later episodes continue that generator (the Gymnasium
  convention: seed once), so runs with different ``S`` never share an episode;
* the evaluation env during training cycles through a fixed list of ``VAL_SEEDS``
  (:func:`val_seeds`), rewound before every evaluation, so every evaluation (and every
  run) sees the same scenarios and ``best_model.zip`` is chosen on a fixed benchmark.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Any

import gymnasium as gym

MAX_ENVS_PER_RUN = 1000  # training seeds of a run: S * 1000 + i, i < 1000


def _ranges():
    import er_env

    return er_env.TRAIN_SEEDS, er_env.VAL_SEEDS, er_env.TEST_SEEDS


def train_seeds(seed: int, n_envs: int) -> list[int]:
    """Seeds of the training workers of run ``seed``: ``seed * 1000 + i`` (in TRAIN_SEEDS)."""
    train, _, _ = _ranges()
    if not 1 <= n_envs <= MAX_ENVS_PER_RUN:
        raise ValueError(f"{n_envs=} must be in [1, {MAX_ENVS_PER_RUN}]")
    seeds = [seed * MAX_ENVS_PER_RUN + i for i in range(n_envs)]
    if seeds[0] not in train or seeds[-1] not in train:
        top = (train.stop - 1) // MAX_ENVS_PER_RUN
        raise ValueError(f"{seed=} must be in [0, {top}] (worker seeds come from TRAIN_SEEDS)")
    return seeds


def val_seeds(n: int) -> list[int]:
    """The first ``n`` VAL_SEEDS (the scenarios of every evaluation during training)."""
    _, val, _ = _ranges()
    if not 1 <= n <= len(val):
        raise ValueError(f"n={n} validation episodes must be in [1, {len(val)}]")
    return list(val[:n])


def held_out_seeds(n: int) -> list[int]:
    """The first ``n`` TEST_SEEDS (the default held-out evaluation scenarios)."""
    _, _, test = _ranges()
    if not 1 <= n <= len(test):
        raise ValueError(f"n={n} episodes must be in [1, {len(test)}]")
    return list(test[:n])


def parse_seeds(text: str) -> list[int]:
    """``"5,7,9"`` or ranges ``"1000000000-1000000009"`` (inclusive), mixed freely.

    Raises:
        ValueError: a part is not an integer or range, a seed is negative, or repeats.
    """
    seeds: list[int] = []
    for part in (p.strip() for p in text.split(",")):
        m = re.fullmatch(r"(\d+)(?:-(\d+))?", part)
        if m is None:
            raise ValueError(f"seeds={text!r}: {part!r} is not a non-negative integer or a-b")
        lo = int(m.group(1))
        hi = int(m.group(2)) if m.group(2) is not None else lo
        if hi < lo:
            raise ValueError(f"seeds={text!r}: range {part!r} decreases")
        seeds.extend(range(lo, hi + 1))
    if len(set(seeds)) != len(seeds):
        raise ValueError(f"seeds={text!r} repeats a seed (evaluation pairs episodes by seed)")
    return seeds


class ScenarioSeeds(gym.Wrapper):
    """Resets with seeds from a list instead of the one passed to ``reset``.

    Args:
        env: the env to wrap.
        seeds: scenario seeds, used in order, one per reset.
        repeat: True = cycle through ``seeds`` forever (evaluation); False = use them once,
            then reset with ``seed=None`` so the env's generator continues (training).

    ``options`` are forwarded unchanged. :meth:`rewind` restarts the list.
    """

    def __init__(self, env: gym.Env, seeds: Sequence[int], *, repeat: bool) -> None:
        super().__init__(env)
        if not seeds:
            raise ValueError("seeds must not be empty")
        self.seeds, self.repeat = [int(s) for s in seeds], repeat
        self._next = 0

    def rewind(self) -> None:
        self._next = 0

    def reset(self, *, seed: int | None = None, options: dict[str, Any] | None = None):
        if self._next < len(self.seeds):
            seed = self.seeds[self._next]
            self._next = (self._next + 1) % len(self.seeds) if self.repeat else self._next + 1
        else:
            seed = None
        return self.env.reset(seed=seed, options=options)
