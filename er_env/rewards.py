"""Rewards: named components with config weights; the env sums them and puts each one,
weighted, in ``info["rewards"]``."""

from __future__ import annotations

import math

from er_env.config import RewardConfig
from er_env.types import StepOutcome


class WeightedReward:
    """``first_detection``: + w x priority x exp(-latency / latency_tau_s) per drone first
    confirmed; ``false_track``: - w per confirmed track near no drone; ``breach``: - w x
    priority per drone crossing the perimeter undetected; ``slew``: - w per degree the
    commanded attitude moved (energy and wear)."""

    components = ("first_detection", "false_track", "breach", "slew")

    def __init__(self, cfg: RewardConfig) -> None:
        if cfg.latency_tau_s <= 0:
            raise ValueError(f"reward.latency_tau_s={cfg.latency_tau_s} must be > 0")
        self.cfg = cfg

    def __call__(self, events: StepOutcome, slew_rad: float) -> dict[str, float]:
        c = self.cfg
        det = sum(p * math.exp(-lat / c.latency_tau_s) for _, p, lat in events.detections)
        return {
            "first_detection": c.first_detection * det,
            "false_track": -c.false_track * events.false_tracks,
            "breach": -c.breach * sum(p for _, p in events.breaches),
            "slew": -c.slew * math.degrees(slew_rad),
        }


REWARDS = {"weighted": WeightedReward}
"""Reward types by ``type``."""
