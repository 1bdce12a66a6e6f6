"""SAGE: scene-anchored geometry evidence (bearing memory and candidate proposal)."""

from er_core.sage.config import (
    GridConfig,
    HotPixelConfig,
    PersistenceConfig,
    ProposalConfig,
    SageConfig,
)
from er_core.sage.memory import Candidate, SceneMemory
from er_core.sage.readout import READOUT_CHANNELS

__all__ = [
    "READOUT_CHANNELS",
    "Candidate",
    "GridConfig",
    "HotPixelConfig",
    "PersistenceConfig",
    "ProposalConfig",
    "SageConfig",
    "SceneMemory",
]
