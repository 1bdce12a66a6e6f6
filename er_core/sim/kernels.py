"""Compiled hot paths of the simulator, each with a plain numpy/Python reference for tests.

Design notes. The kernels take *pre-drawn* random bits (``Generator.bit_generator.random_raw``)
instead of drawing inside numba: all randomness stays in the one seeded
``np.random.Generator`` (numba's own RNG would be a second, global stream), and the numpy
references produce bit-identical output from the same bits, so a test can compare them
exactly. One 64-bit word per edge event is split into 16-bit uniforms (along-edge
position, time, threshold acceptance) and two 8-bit ones whose sum gives a triangular
across-edge blur (same variance as the Gaussian PSF, no transcendental call): 1/65536 is
0.001 px on a 64 px segment; 1/65536 of a sub-step stays below the 1 us quantisation for
sub-steps up to 65 ms (longer ones, in slow linear motion, resolve 1.5 us).
"""

from __future__ import annotations

import numpy as np

from er_core.sim.edges import edge_events_kernel, silhouette_kernel
from er_core.sim.pulses import pulse_kernel
from er_core.sim.readout import counting_sort, refractory_pack_kernel
from er_core.sim.sensor import noise_kernel


def warm_up() -> None:
    """Compile (or load from cache) every kernel on tiny inputs."""
    acc = np.full((2, 2), 65536, np.uint32)
    z = np.zeros(1)
    one = np.zeros(1, np.uint64)
    edge_events_kernel(
        np.zeros((1, 8)), z, z, np.zeros(1, np.int64), np.zeros(1, np.uint8), z,
        np.zeros(1, np.uint8), np.zeros(0, np.uint64), acc, acc, one, np.zeros(1, np.int64),
    )  # fmt: skip
    noise_kernel(
        np.zeros((1, 2), np.uint64), np.ones(1), np.zeros(1, np.int64), np.zeros(1, np.int64),
        np.ones(1, np.int64), np.zeros(1, np.int64), 0, np.zeros(1, np.uint32), 10, one,
    )  # fmt: skip
    silhouette_kernel(
        np.zeros((1, 8)), np.zeros(1, np.uint8), np.zeros(1, np.uint8), np.zeros(1, np.int64),
        z, np.zeros(0, np.uint64), acc, acc, one, np.zeros(1, np.int64),
    )  # fmt: skip
    pulse_kernel(
        z, np.zeros(1, np.int64), np.zeros(1, np.int64), np.zeros((1, 6)), np.zeros(1, np.uint8),
        np.zeros(1, np.int64), np.zeros((1, 2, 2)), np.array([0.0, 1.0]), 1.0, 1.0, 0, 1, 2, 2,
        np.zeros((0, 4), np.uint64), one, np.zeros(1, np.int64),
    )  # fmt: skip
    keys = counting_sort(one, 4, np.zeros(5, np.int32))
    o = [
        np.zeros(1, np.int64),
        np.zeros(1, np.uint16),
        np.zeros(1, np.uint16),
        np.zeros(1, np.uint8),
    ]
    refractory_pack_kernel(keys, 0, 1, 2, np.full(4, -(2**62), np.int64), *o)
