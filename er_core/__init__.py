"""EventRadar core algorithms: events, camera geometry, poses, SAGE, CHG-LISTA.

This package never imports gymnasium or stable-baselines3: the detector runs, tests and
benchmarks on its own.
"""

__version__ = "0.1.0"
