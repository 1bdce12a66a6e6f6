"""The demo (``eventradar demo``, what ``make demo`` runs): scan policies compared on the
default task, :func:`demo` of a :class:`DemoConfig`.

On ``EventRadar/Scan-v0`` (the embedded default scenario: two intruders approaching a site
with three protected sectors), the raster sweep, the greedy heuristic and the shipped
pre-trained policy (``pretrained``: ``agents/pretrained/ppo_scan.zip``, trained by
``eventradar train``; its command is in ``ppo_scan.yaml`` beside it) each play the same
first ``episodes`` held-out scenario seeds. The demo prints the per-sector table
(detection probability, Kaplan-Meier median latency with its 95 % seed-bootstrap CI, p90,
breaches, false tracks per minute), writes it with the latency CDF plot under ``out``
(the files of ``eventradar evaluate``), and renders a short clip of the pre-trained policy
(``clip.mp4``). No network; a few minutes on two cores. For normalised scores and the
random / oracle references, run ``eventradar evaluate`` or ``eventradar benchmark``.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

DEFAULT_POLICIES = ("raster", "greedy", "pretrained")


@dataclass(frozen=True)
class DemoConfig:
    """The demo's options.

    Args:
        env_id: the env id.
        policies: policy specs, as for :class:`agents.evaluate.EvaluateConfig`; the clip
            plays the last one.
        episodes: held-out seeds per policy.
        workers: parallel episode processes.
        clip_steps: windows in ``clip.mp4`` (0: no clip).
        max_steps: cap on the episode length [windows] (quick checks); None: the id's.
        reps: bootstrap replications.
        out: output directory.
    """

    env_id: str = "EventRadar/Scan-v0"
    policies: tuple[str, ...] = DEFAULT_POLICIES
    episodes: int = 3
    workers: int = 2
    clip_steps: int = 150
    max_steps: int | None = None
    reps: int = 1000
    out: Path = Path("demo_out")

    def __post_init__(self) -> None:
        object.__setattr__(self, "out", Path(self.out))
        if self.clip_steps < 0:
            raise ValueError(f"clip_steps={self.clip_steps} must be >= 0")

    def evaluation(self) -> Any:
        """The :class:`agents.evaluate.EvaluateConfig` of the demo's table (no normalised
        scores)."""
        from agents.evaluate import EvaluateConfig

        return EvaluateConfig(
            self.policies, env_id=self.env_id, episodes=self.episodes, max_steps=self.max_steps,
            reps=self.reps, workers=self.workers, normalise=False, out=self.out,
        )  # fmt: skip


def demo(cfg: DemoConfig, command: Sequence[str] = ()) -> dict[str, Any]:
    """Run the demo: the evaluation's table (printed, and written under ``cfg.out``), then
    the clip. Returns the evaluation's run record (``command`` goes into it).

    Raises:
        ValueError, FileNotFoundError, gymnasium.error.Error: as
            :func:`agents.evaluate.evaluate`.
    """
    import er_core

    t0 = time.perf_counter()
    print(f"EventRadar {er_core.__version__} demo: {','.join(cfg.policies)} on {cfg.env_id}, "
          f"{cfg.episodes} held-out seeds, {cfg.workers} workers", flush=True)  # fmt: skip
    from agents.evaluate import evaluate

    record = evaluate(cfg.evaluation(), command)
    if cfg.clip_steps > 0:
        _clip(cfg)
    print(f"demo done in {time.perf_counter() - t0:.0f} s; tables and plots in {cfg.out}/")
    return record


def _clip(cfg: DemoConfig) -> None:
    """``clip.mp4``: the last policy on the first held-out seed."""
    import gymnasium as gym
    import torch

    import er_env
    from agents.policies import load_policy
    from er_env.render import record_clip

    torch.set_num_threads(1)
    spec = cfg.policies[-1]
    env = gym.make(cfg.env_id, render_mode="rgb_array")
    n = record_clip(env, load_policy(spec, env, seed=0), cfg.out / "clip.mp4",
                    steps=cfg.clip_steps, seed=er_env.TEST_SEEDS[0])  # fmt: skip
    env.close()
    print(f"clip: {cfg.out / 'clip.mp4'} ({n} frames of {spec})")
