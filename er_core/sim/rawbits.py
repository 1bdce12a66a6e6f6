"""Pre-drawn random words: how the simulator's compiled samplers get their randomness.

Design notes. The kernels take *pre-drawn* random bits (``Generator.bit_generator.random_raw``)
instead of drawing inside numba: all randomness stays in the one seeded
``np.random.Generator`` (numba's own RNG would be a second, global stream), and the numpy
references produce bit-identical output from the same bits, so a test can compare them
exactly. Each kernel slices its 64-bit words into fixed-width uniforms with the constants
below (an edge event's word: :mod:`er_core.sim.edges`).
"""

from __future__ import annotations

import numpy as np

U16 = 1.0 / 65536.0  # a 16-bit slice k -> uniform (k + 0.5) * U16 in (0, 1)
U8 = 1.0 / 256.0
# uint64 constants: numba promotes uint64 (op) int64 to float64, so keep the bit arithmetic
# in uint64 throughout
M8 = np.uint64(0xFF)
M11 = np.uint64(0x7FF)
M16 = np.uint64(0xFFFF)
M32 = np.uint64(0xFFFFFFFF)
S11 = np.uint64(11)
S16 = np.uint64(16)
S32 = np.uint64(32)
S40 = np.uint64(40)
S48 = np.uint64(48)
