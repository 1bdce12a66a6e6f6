"""Property-based fuzzing shared by the event-file decoder tests."""

from __future__ import annotations

from collections.abc import Callable
from pathlib import Path

import pytest

from er_core.events import validate_events
from er_core.io import RecordingError
from er_core.io.stream import EventStream


def fuzz_decoder(
    good: bytes, path: Path, open_stream: Callable[[Path], EventStream], examples: int
) -> None:
    """Up to 6 flipped bytes of ``good`` and a cut at any length, written to ``path`` and
    opened with ``open_stream``: each must raise a ``RecordingError`` naming a byte offset
    or decode to events valid in the stream's geometry."""
    hypothesis = pytest.importorskip("hypothesis")
    st = hypothesis.strategies

    @hypothesis.settings(max_examples=examples, deadline=None)
    @hypothesis.given(
        st.lists(st.tuples(st.integers(0, len(good) - 1), st.integers(0, 255)), max_size=6),
        st.integers(0, len(good)),
    )
    def check(flips, cut):
        b = bytearray(good[:cut])
        for i, v in flips:
            if i < len(b):
                b[i] = v
        path.write_bytes(bytes(b))
        try:
            s = open_stream(path)
            ev = s.read_all()
        except RecordingError as e:
            assert "byte" in str(e)
            return
        validate_events(ev, s.width, s.height)

    check()
