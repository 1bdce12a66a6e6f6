"""Property-based fuzzing shared by the event-file decoder tests.

Every decoder is fed ``FUZZ_CASES`` mutated copies of a small valid file (default 10^4 per
format); ``ER_FUZZ_CASES=N`` sets N for a longer run, which then also draws fresh random
cases (the default run is derandomized: the same cases every time)::

    ER_FUZZ_CASES=100000 pytest tests/io -k fuzz -s     # -s prints the per-format counts

A case is one mutated file (a cut and up to six overwritten bytes) decoded and checked.

Design notes. hypothesis costs about 0.4 ms per example whatever it draws, ten times what
decoding a small file costs, so one example is a fixed-size byte string holding ``BATCH``
case specifications (:func:`mutate`): 10^4 cases are 1250 examples. A failing example still
shrinks well: a spec of zeros is the unchanged file, so shrinking zeroes the specs that do
not matter and lowers the offsets of the one that does. The mutated bytes are written with
``pwrite`` + ``ftruncate`` into one open file (rewriting it through ``open(..., "wb")`` costs
0.2 ms on ext4, which flushes a file truncated to zero when it is closed). A watchdog
(``faulthandler``) ends the run with every thread's traceback if a case hangs, and a case
slower than ``SLOW_CASE_S`` fails.
"""

from __future__ import annotations

import faulthandler
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from er_core.events import validate_events
from er_core.io import RecordingError
from er_core.io.stream import EventStream

FUZZ_CASES = int(os.environ.get("ER_FUZZ_CASES", "10000"))
"""Cases per format (``ER_FUZZ_CASES``)."""
BATCH = 8
"""Cases per hypothesis example."""
SPEC_BYTES = 3 + 3 * 6  # edit count and cut (3 bytes), six (offset 2 bytes, value) edits
SLOW_CASE_S = 2.0
"""A case taking longer fails (a decoder must not spin on a mutated file)."""
HANG_S = 120.0
"""The watchdog, re-armed every ``_REARM`` cases, ends the process after this long."""
_REARM = 256


def mutate(good: bytes, spec: bytes) -> bytes:
    """``good`` changed by one ``SPEC_BYTES``-long ``spec``: ``(spec[0] >> 1) % 7`` edits,
    3-byte groups from ``spec[3]`` on, each setting the byte at its big-endian offset (mod
    the size) to its third byte; then, if ``spec[0]`` is odd, a cut to the length in
    ``spec[1:3]`` (mod size + 1). A spec of zeros leaves ``good`` unchanged."""
    data = bytearray(good)
    for k in range(3, 3 + 3 * ((spec[0] >> 1) % 7), 3):
        data[int.from_bytes(spec[k : k + 2], "big") % len(data)] = spec[k + 2]
    if spec[0] & 1:
        del data[int.from_bytes(spec[1:3], "big") % (len(data) + 1) :]
    return bytes(data)


def fuzz_decoder(
    name: str,
    good: bytes,
    path: Path,
    open_stream: Callable[[Path], EventStream],
    *,
    cases: int = FUZZ_CASES,
    located: bool = True,
    reference: Callable[[Path], np.ndarray] | None = None,
) -> None:
    """Mutations of ``good`` written to ``path`` and read with ``open_stream``: each must
    raise a ``RecordingError`` naming the file (and a byte offset if ``located``) or decode
    to sorted events valid in the stream's geometry; any other exception fails. Where a
    ``reference`` decoder is given it must agree: the same events or the same message."""
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies
    path.write_bytes(good)
    with open_stream(path) as stream:  # the seed decodes, and compiled kernels are warm
        assert stream.read_all().size
    if reference is not None:
        assert reference(path).size
    fd = os.open(path, os.O_RDWR)
    counts = {"cases": 0, "decoded": 0, "errors": 0}

    @hypothesis.settings(
        max_examples=-(-cases // BATCH),
        deadline=None,
        database=None,
        derandomize="ER_FUZZ_CASES" not in os.environ,
        phases=(hypothesis.Phase.generate, hypothesis.Phase.shrink),
        suppress_health_check=list(hypothesis.HealthCheck),
    )
    @hypothesis.given(st.binary(min_size=BATCH * SPEC_BYTES, max_size=BATCH * SPEC_BYTES))
    def check(specs):
        for k in range(0, len(specs), SPEC_BYTES):
            one_case(mutate(good, specs[k : k + SPEC_BYTES]))

    def one_case(data: bytes) -> None:
        if counts["cases"] % _REARM == 0:
            faulthandler.dump_traceback_later(HANG_S, exit=True)
        counts["cases"] += 1
        os.pwrite(fd, data, 0)
        os.ftruncate(fd, len(data))
        start = time.perf_counter()
        try:
            with open_stream(path) as stream:
                events = stream.read_all()
        except RecordingError as error:
            counts["errors"] += 1
            assert str(path) in str(error)
            assert not located or "byte " in str(error), str(error)
            if reference is not None:
                with pytest.raises(RecordingError) as ref_error:
                    reference(path)
                assert str(ref_error.value) == str(error)
            return
        finally:
            took = time.perf_counter() - start
            assert took < SLOW_CASE_S, f"{took:.1f} s for one case"
        counts["decoded"] += 1
        validate_events(events, stream.width, stream.height)
        if reference is not None:
            np.testing.assert_array_equal(reference(path), events)

    start, cpu = time.perf_counter(), time.process_time()
    try:
        check()
    finally:
        faulthandler.cancel_dump_traceback_later()
        os.close(fd)
    took, cpu = time.perf_counter() - start, time.process_time() - cpu
    print(f"fuzz {name}: {counts['cases']} cases ({counts['decoded']} decoded, "
          f"{counts['errors']} RecordingError) in {took:.1f} s ({cpu:.1f} s CPU)")  # fmt: skip
    assert counts["cases"] >= cases
