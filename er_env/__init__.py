"""Gymnasium glue for EventRadar: the scan-scheduling env, its parts and registration.

``import er_env`` registers the ids below (idempotent: subprocess workers re-import):

===============================  ===========================================================
``EventRadar/ScanEasy-v0``       one slow intruder, day, no distractors
``EventRadar/Scan-v0``           the default task: two intruders, day
``EventRadar/ScanHard-v0``       four faster intruders, night, birds, a kite, insects
``EventRadar/<Task>-Fast-v0``    the same three at 320x180 (camera binning 4, same FOV)
===============================  ===========================================================
"""

from __future__ import annotations

import gymnasium as gym

from er_env.config import load_env_config
from er_env.scan_env import TEST_SEEDS, TRAIN_SEEDS, VAL_SEEDS, ScanEnv

__all__ = ["ENV_IDS", "TEST_SEEDS", "TRAIN_SEEDS", "VAL_SEEDS", "ScanEnv", "register_envs"]

_TASKS = {"ScanEasy": "scan_easy", "Scan": "scan", "ScanHard": "scan_hard"}
ENV_IDS = tuple(f"EventRadar/{name}{suffix}-v0" for suffix in ("", "-Fast") for name in _TASKS)


def register_envs() -> None:
    """Register every id (once)."""
    if ENV_IDS[0] in gym.registry:
        return
    for name, cfg in _TASKS.items():
        for suffix, extra in (("", {}), ("-Fast", {"binning": 4})):
            gym.register(
                f"EventRadar/{name}{suffix}-v0",
                entry_point="er_env.scan_env:ScanEnv",
                max_episode_steps=load_env_config(cfg).max_episode_steps,
                kwargs={"config": cfg, **extra},
            )


register_envs()
