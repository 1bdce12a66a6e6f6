"""The ``eventradar`` command line, above the three library packages.

Layers import one way: ``eventradar`` (this package) -> ``agents`` -> ``er_env`` -> ``er_core``.
Each module here holds one group of sub-commands (``cmd_sim``, ``cmd_detector``,
``cmd_agents``, ``cmd_bench``) as a ``COMMANDS`` mapping; :mod:`eventradar.cli` dispatches.
"""

from er_core import __version__

__all__ = ["__version__"]
