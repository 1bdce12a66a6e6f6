"""CHG-LISTA: comb-guided harmonic-group LISTA verifier for ROI event trains.

``from er_core.chg import HarmonicVerifier``; see :mod:`er_core.chg.verifier` for the
interface, :mod:`er_core.chg.train` and :mod:`er_core.chg.evaluate` for the commands.
"""

from er_core.chg.config import ChgConfig, load_config
from er_core.chg.verifier import SCORERS, HarmonicVerifier, VerifyResult, make_scorer

__all__ = ["SCORERS", "ChgConfig", "HarmonicVerifier", "VerifyResult", "load_config", "make_scorer"]
