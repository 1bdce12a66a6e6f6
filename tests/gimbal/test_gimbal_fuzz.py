"""Property tests of the GBL1 stream decoder: arbitrary chunking, stray bytes (start bytes
included), truncated and corrupted frames between valid ones. Every valid frame that
follows a fault is decoded, in order, and garbage never raises.

``GBL_FUZZ_EXAMPLES`` (default 10^4) is the number of cases of the bulk property, whose
case is one seed expanded into a stream of frames, garbage and faults (cheap to draw, so
10^4 cases take seconds); the four structured properties, which shrink a failure to a
readable case, run a fiftieth of it each (4 x 200). The longer run in ``docs/gimbal.md``::

    GBL_FUZZ_EXAMPLES=200000 pytest tests/gimbal/test_gimbal_fuzz.py
"""

from __future__ import annotations

import os

import numpy as np
import pytest

from er_core.gimbal import gbl1

hypothesis = pytest.importorskip("hypothesis")
st = hypothesis.strategies

EXAMPLES = int(os.environ.get("GBL_FUZZ_EXAMPLES", "10000"))
BULK = hypothesis.settings(
    max_examples=EXAMPLES,
    deadline=None,
    suppress_health_check=list(hypothesis.HealthCheck),
    database=None,
    derandomize=True,  # CI sees the same cases every run; GBL_FUZZ_EXAMPLES widens them
)
SETTINGS = hypothesis.settings(BULK, max_examples=max(100, EXAMPLES // 50))

payloads = st.binary(min_size=0, max_size=40)
cmds = st.integers(0, 0xFFFF)
# garbage biased toward start bytes and plausible header bytes
noise = st.lists(
    st.sampled_from([0xA5, 0xA5, 0x00, 0x01, 0x0D, 0xFF]) | st.integers(0, 255), max_size=12
).map(bytes)


def _frame(cmd: int, payload: bytes, seq: int) -> bytes:
    return gbl1.encode_frame(cmd, payload, seq & 0xFF)


def _fault(kind: int, frame: bytes, cut: int, pos: int, bit: int) -> bytes:
    """A damaged copy of ``frame``: truncated, one bit flipped, or one byte deleted."""
    if kind == 0:
        return frame[: cut % len(frame)]
    b = bytearray(frame)
    i = pos % len(b)
    if kind == 1:
        b[i] ^= 1 << bit
    else:
        del b[i]
    return bytes(b)


def _chunks(data: bytes, cuts: list[int]) -> list[bytes]:
    idx = sorted({c % (len(data) + 1) for c in cuts})
    return [data[a:b] for a, b in zip([0, *idx], [*idx, len(data)], strict=True)]


def _decode(chunks: list[bytes]) -> tuple[list[gbl1.Frame], gbl1.FrameDecoder]:
    dec = gbl1.FrameDecoder()
    return [f for c in chunks for f in dec.feed(c)], dec


def _is_subsequence(needles: list, hay: list) -> bool:
    it = iter(hay)
    return all(any(n == h for h in it) for n in needles)


def _lost_only_to_collisions(want: list, out: list) -> bool:
    """Every intact frame decoded, in order, except where a damaged frame passed both CRCs
    by chance (a phantom frame not sent intact: a cut frame whose declared length reaches
    into the next one matches the CRC-16 once in 2^16) and swallowed the frame after it."""
    phantoms = [f for f in out if f not in want]
    lost = [f for f in want if f not in out]
    kept = [f for f in want if f in out]
    return _is_subsequence(kept, out) and len(lost) <= len(phantoms)


@SETTINGS
@hypothesis.given(
    st.lists(st.tuples(cmds, payloads), min_size=1, max_size=6),
    st.lists(st.integers(0, 10_000), max_size=8),
)
def test_any_chunking_decodes_every_frame(msgs, cuts):
    data = b"".join(_frame(c, p, i) for i, (c, p) in enumerate(msgs))
    out, dec = _decode(_chunks(data, cuts))
    assert [(f.cmd, f.payload) for f in out] == msgs
    assert dec.stats.crc_errors == dec.stats.resync_bytes == dec.stats.drops == 0


@SETTINGS
@hypothesis.given(
    st.lists(st.tuples(noise, cmds, payloads), min_size=1, max_size=6),
    noise,
    st.lists(st.integers(0, 10_000), max_size=8),
)
def test_stray_bytes_between_frames_cost_nothing(items, tail, cuts):
    data = b"".join(n + _frame(c, p, i) for i, (n, c, p) in enumerate(items)) + tail
    out, _ = _decode(_chunks(data, cuts))
    want = [(gbl1.Frame(i & 0xFF, c, p)) for i, (_, c, p) in enumerate(items)]
    assert _is_subsequence(want, out)
    # a frame is never lost, and garbage only yields a frame when it *is* one (2^-24)
    assert len(out) - len(want) <= sum(len(n) for n, _, _ in items) // 9 + len(tail) // 9


@SETTINGS
@hypothesis.given(
    st.lists(
        st.tuples(
            st.booleans(),
            st.integers(0, 2),
            st.integers(0, 99),
            st.integers(0, 99),
            st.integers(0, 7),
            cmds,
            payloads,
        ),
        min_size=1,
        max_size=8,
    ),
    st.lists(st.integers(0, 10_000), max_size=8),
)
def test_every_valid_frame_after_a_fault_is_decoded(items, cuts):
    parts, want = [], []
    for i, (damaged, kind, cut, pos, bit, c, p) in enumerate(items):
        fr = _frame(c, p, i)
        if damaged:
            parts.append(_fault(kind, fr, cut, pos, bit))
        else:
            parts.append(fr)
            want.append(gbl1.Frame(i & 0xFF, c, p))
    out, _ = _decode(_chunks(b"".join(parts), cuts))
    assert _is_subsequence(want, out)


@SETTINGS
@hypothesis.given(st.binary(max_size=300), st.lists(st.integers(0, 10_000), max_size=6))
def test_noise_never_raises_and_is_accounted_for(data, cuts):
    out, dec = _decode(_chunks(data, cuts))
    s = dec.stats
    used = sum(len(f.payload) + gbl1.OVERHEAD for f in out)
    assert s.bytes == len(data)
    assert used - s.overlaps + s.resync_bytes + dec.pending == len(data)


def _random_stream(u: np.ndarray, pool: bytes) -> tuple[list[bytes], list[gbl1.Frame]]:
    """Chunks of a stream of up to 8 frames with garbage (start bytes favoured) before any
    of them and about a third damaged, and its intact frames. ``u``: (8, 8) uniforms that
    make every decision, ``pool``: bytes for payloads and garbage (cheap to draw in bulk)."""
    parts, want, at = [], [], 0
    for i in range(1 + int(u[0, 0] * 8)):
        d = u[i]
        if d[1] < 0.5:
            n = 1 + int(d[2] * 12)
            junk = bytearray(pool[at : at + n])
            for k in range(0, n, 2 + int(d[3] * 3)):  # every 2nd to 4th byte a start byte
                junk[k] = gbl1.SOF
            parts.append(bytes(junk))
            at += n
        size = int(d[4] * 41)
        payload, cmd = pool[at : at + size], int(d[5] * 0x10000)
        at += size
        fr = _frame(cmd, payload, i)
        if d[6] < 0.35:
            kind, cut = int(d[7] * 3), int(d[2] * 100)
            parts.append(_fault(kind, fr, cut, int(d[3] * 100), int(d[1] * 16) % 8))
        else:
            parts.append(fr)
            want.append(gbl1.Frame(i, cmd, payload))
    data = b"".join(parts)
    cuts = [int(v * (len(data) + 1)) for v in u[1:, 0][: int(u[0, 1] * 8)]]
    return _chunks(data, cuts), want


STREAMS_PER_EXAMPLE = 20


@hypothesis.settings(BULK, max_examples=max(1, EXAMPLES // STREAMS_PER_EXAMPLE))
@hypothesis.given(st.integers(0, 2**63 - 1))
def test_random_streams_with_faults_lose_no_valid_frame(seed):
    """``GBL_FUZZ_EXAMPLES`` streams in all, 20 per hypothesis example (whose own overhead,
    about a millisecond, would otherwise dominate)."""
    rng = np.random.default_rng(seed)
    us = rng.random((STREAMS_PER_EXAMPLE, 8, 8))
    pools = rng.bytes(STREAMS_PER_EXAMPLE * 8 * 53)
    for k in range(STREAMS_PER_EXAMPLE):
        chunks, want = _random_stream(us[k], pools[k * 424 : (k + 1) * 424])
        out, dec = _decode(chunks)
        assert _lost_only_to_collisions(want, out), f"seed {seed}, stream {k}: lost a frame"
        used = sum(len(f.payload) + gbl1.OVERHEAD for f in out)
        assert used - dec.stats.overlaps + dec.stats.resync_bytes + dec.pending == sum(
            map(len, chunks)
        )
