"""Progress of the episodes of an evaluation: one bar over their env steps, with an
estimate of the time left, and one line per finished episode above it.

Design notes: episodes end early (every drone resolved) or at the step cap, so their
length is known only at the end. The bar's total starts at ``episodes x cap`` and drops
by what each finished episode did not use, so the estimate of the time left is an upper
bound that tightens as episodes finish (the bar says ``at most``). With worker processes
the steps arrive through a shared counter that the main process reads
(:meth:`StepBar.set_steps`); in one process every step calls :meth:`StepBar.add_steps`.
"""

from __future__ import annotations

import sys

BAR_FORMAT = (
    "{desc}: {percentage:3.0f}%|{bar}| {n_fmt}/{total_fmt} steps "
    "[{elapsed}, at most {remaining} left, {rate_fmt}]{postfix}"
)


class StepBar:
    """The bar of ``episodes`` episodes of at most ``cap`` steps each (on stderr).

    Args:
        episodes: episodes to run.
        cap: the step cap of one episode (the env's TimeLimit).
        desc: the bar's label.
    """

    def __init__(self, episodes: int, cap: int, *, desc: str = "episodes") -> None:
        from tqdm import tqdm

        if episodes < 0:
            raise ValueError(f"episodes={episodes} must be >= 0")
        if cap < 1:
            raise ValueError(f"cap={cap} must be >= 1")
        self.cap = int(cap)
        self.episodes = int(episodes)
        self.finished = 0
        self.bar = tqdm(
            total=self.episodes * self.cap, unit="step", desc=desc, bar_format=BAR_FORMAT,
            file=sys.stderr, mininterval=0.5, dynamic_ncols=True,
        )  # fmt: skip
        self._postfix()

    def _postfix(self) -> None:
        self.bar.set_postfix_str(f"episodes {self.finished}/{self.episodes}", refresh=False)

    def add_steps(self, n: int = 1) -> None:
        """``n`` more steps were played."""
        self.bar.update(n)

    def set_steps(self, n: int) -> None:
        """``n`` steps were played in all (a shared counter's value)."""
        if n > self.bar.n:
            self.bar.update(n - self.bar.n)

    def finish_episode(self, steps: int, line: str = "") -> None:
        """An episode ended after ``steps`` steps: its unused steps leave the total, and
        ``line`` (its result) is written above the bar."""
        self.finished += 1
        self.bar.total = max(self.bar.n, self.bar.total - max(0, self.cap - int(steps)))
        self._postfix()
        if line:
            self.bar.write(line, file=sys.stderr)
        self.bar.refresh()

    def close(self) -> None:
        self.bar.close()

    def __enter__(self) -> StepBar:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
