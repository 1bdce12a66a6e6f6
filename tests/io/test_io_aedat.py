"""iniVation AEDAT4: faery-written files read by ours and by ``aedat``, other streams skipped,
compression, bad input, a fuzz, bounded chunks and the format dispatch."""

from __future__ import annotations

import struct

import numpy as np
import pytest
from io_fuzz import FUZZ_CASES, fuzz_decoder

from er_core.events import EVENTS_DTYPE, make_events
from er_core.io import FORMATS, detect_format, open_events, read_events
from er_core.io.aedat import MAGIC, open_aedat, sniff
from er_core.io.recording import RecordingError

W, H = 346, 260
faery = pytest.importorskip("faery")
fa = pytest.importorskip("faery.extension").aedat


def sample(n: int, seed: int = 0, t0: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = t0 + np.sort(rng.integers(0, 5_000_000, n))
    return make_events(t, rng.integers(0, W, n), rng.integers(0, H, n), rng.integers(0, 2, n))


def to_faery(ev: np.ndarray) -> np.ndarray:
    out = np.zeros(ev.size, faery.EVENTS_DTYPE)
    out["t"], out["x"], out["y"], out["on"] = ev["t"], ev["x"], ev["y"], ev["p"]
    return out


def _node(i: int, kind: str, compression: str, dims=None):
    a, n = fa.DescriptionAttribute, fa.DescriptionNode
    info = {} if dims is None else {"sizeX": a("int", dims[0]), "sizeY": a("int", dims[1])}
    attrs = {"compression": a("string", compression), "typeIdentifier": a("string", kind)}
    return n(str(i), f"/o/{i}/", attrs, [n("info", f"/o/{i}/info/", info, [])])


def write_faery(path, packets, compression=None, triggers=True):
    """``packets``: EVENTS_DTYPE arrays, one AEDAT4 packet each, written by faery's encoder
    with a trigger stream (id 1) and a second camera (id 2) between them."""
    name = "NONE" if compression is None else compression[0].upper()
    streams = [
        _node(0, "EVTS", name, (W, H)),
        _node(1, "TRIG", name),
        _node(2, "EVTS", name, (8, 8)),
    ]
    desc = [fa.DescriptionNode("outInfo", "/o/", {}, streams)]
    with fa.Encoder(path, desc, compression) as enc:
        for ev in packets:
            enc.write(0, to_faery(ev))
            if triggers and ev.size:
                tr = np.zeros(2, [("t", "<u8"), ("source", "u1")])
                tr["t"] = ev["t"][-1]
                enc.write(1, tr)
                other = np.zeros(1, faery.EVENTS_DTYPE)
                other["t"], other["x"] = ev["t"][-1], 7  # in the output if stream 2 were read
                enc.write(2, other)
    return path


def peer(path) -> np.ndarray:
    aedat = pytest.importorskip("aedat")
    parts = [to_ours(p["events"]) for p in aedat.Decoder(str(path)) if p["stream_id"] == 0]
    return np.concatenate(parts) if parts else np.zeros(0, EVENTS_DTYPE)


def to_ours(fev: np.ndarray) -> np.ndarray:
    return make_events(fev["t"].astype(np.int64), fev["x"], fev["y"], fev["on"].astype(np.uint8))


def packets_of(ev: np.ndarray, sizes) -> list[np.ndarray]:
    return np.split(ev, np.cumsum(sizes)[:-1])


# --------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("n", [1, 5000])
def test_faery_file_equals_aedat_package(tmp_path, n):
    ev = sample(n)
    p = write_faery(tmp_path / "a.aedat4", packets_of(ev, [n // 3, n - n // 3]))
    s = open_aedat(p)
    assert (s.format, s.width, s.height) == ("aedat4", W, H)
    assert s.header["streams"] == {0: "EVTS", 1: "TRIG", 2: "EVTS"}
    out = s.read_all()
    assert out.dtype == EVENTS_DTYPE and np.array_equal(out, ev)
    assert np.array_equal(out, peer(p))
    assert sniff(p)


def test_faery_to_file_uncompressed(tmp_path):
    ev = sample(3000, seed=1)
    faery.events_stream_from_array(to_faery(ev), dimensions=(W, H)).to_file(
        tmp_path / "b.aedat4", compression=None
    )
    assert np.array_equal(open_aedat(tmp_path / "b.aedat4").read_all(), ev)
    assert np.array_equal(peer(tmp_path / "b.aedat4"), ev)


def test_empty_packets_and_no_packets(tmp_path):
    p = write_faery(tmp_path / "e.aedat4", [], triggers=False)
    assert open_aedat(p).read_all().size == 0
    ev = sample(10)
    p = write_faery(tmp_path / "f.aedat4", [ev[:0], ev, ev[:0]])
    assert np.array_equal(open_aedat(p).read_all(), ev)


@pytest.mark.parametrize(
    ("compression", "module"),
    [(("lz4", 1), "lz4.frame"), (("lz4", 12), "lz4.frame"), (("zstd", 3), "zstandard")],
)
def test_compressed_equals_aedat_package(tmp_path, compression, module):
    pytest.importorskip(module)
    ev = sample(4000, seed=2)
    p = write_faery(tmp_path / "c.aedat4", packets_of(ev, [1000, 3000]), compression)
    assert np.array_equal(open_aedat(p).read_all(), ev)
    assert np.array_equal(peer(p), ev)


@pytest.mark.parametrize(
    ("compression", "module", "package"),
    [(("lz4", 1), "lz4.frame", "lz4"), (("zstd", 3), "zstandard", "zstandard")],
)
def test_compressed_without_package_names_it(tmp_path, compression, module, package):
    try:
        __import__(module)
        pytest.skip(f"{module} is installed")
    except ImportError:
        pass
    p = write_faery(tmp_path / "c.aedat4", [sample(10)], compression)
    with pytest.raises(ImportError, match=f"needs the {package} package"):
        open_aedat(p)


# --------------------------------------------------------------------------- bad input
def valid_bytes(tmp_path, n: int = 20) -> bytes:
    ev = sample(n, seed=4)
    return write_faery(tmp_path / "v.aedat4", packets_of(ev, [n // 2, n - n // 2])).read_bytes()


def first_packet(b: bytes) -> int:
    return len(MAGIC) + 4 + struct.unpack_from("<i", b, len(MAGIC))[0]


def test_truncated_file(tmp_path):
    b = valid_bytes(tmp_path)
    p = _write(tmp_path / "t.aedat4", b[: first_packet(b) + 30])
    with pytest.raises(RecordingError, match=r"byte \d+: packet size"):
        open_aedat(p).read_all()
    p = _write(tmp_path / "t2.aedat4", b[: first_packet(b) + 5])
    with pytest.raises(RecordingError, match=r"byte \d+: truncated packet header"):
        open_aedat(p).read_all()
    p = _write(tmp_path / "t3.aedat4", b[:100])
    with pytest.raises(RecordingError, match=r"byte 14: IOHeader size"):
        open_aedat(p)


def test_flipped_magic(tmp_path):
    b = bytearray(valid_bytes(tmp_path))
    b[3] ^= 0x01
    p = _write(tmp_path / "m.aedat4", bytes(b))
    assert not sniff(p)
    with pytest.raises(RecordingError, match=r"byte 0: not an AEDAT4 file"):
        open_aedat(p)


@pytest.mark.parametrize("size", [-1, 0, 7, 1 << 30])
def test_bad_packet_size(tmp_path, size):
    b = bytearray(valid_bytes(tmp_path))
    at = first_packet(b) + 4
    b[at : at + 4] = struct.pack("<i", size)
    with pytest.raises(RecordingError, match=rf"byte {at}: packet size {size} outside"):
        open_aedat(_write(tmp_path / "s.aedat4", bytes(b))).read_all()


def test_time_backwards_across_packets(tmp_path):
    ev = sample(20, seed=5)
    late = write_faery(tmp_path / "a.aedat4", [ev[10:]], triggers=False).read_bytes()
    early = write_faery(tmp_path / "b.aedat4", [ev[:10]], triggers=False).read_bytes()
    # late's packet, then early's packet spliced after it (data tables dropped)
    spliced = (
        _drop_table(late[: _packet_end(late)]) + early[first_packet(early) : _packet_end(early)]
    )
    p = _write(tmp_path / "c.aedat4", spliced)
    at = _packet_end(late)
    with pytest.raises(RecordingError, match=rf"byte {at}: timestamp \d+ us < previous"):
        open_aedat(p).read_all()


def _packet_end(b: bytes) -> int:
    """End of the first packet."""
    start = first_packet(b)
    return start + 8 + struct.unpack_from("<i", b, start + 4)[0]


def _drop_table(b: bytes) -> bytes:
    """Set the IOHeader's data table position to -1 (packets then run to the end of file)."""
    from er_core.io.aedat import _root

    start = len(MAGIC) + 4
    buf = bytearray(b[start:])
    p = _root(bytes(buf)).field(1)
    buf[p : p + 8] = struct.pack("<q", -1)
    return b[:start] + bytes(buf)


@pytest.mark.parametrize(
    ("compression", "module"),
    [(None, "struct"), (("lz4", 1), "lz4.frame"), (("zstd", 3), "zstandard")],
    ids=["none", "lz4", "zstd"],
)
def test_fuzz_mutated_files(tmp_path, compression, module):
    """The format's cases are shared between its three packet codings."""
    pytest.importorskip(module)
    ev = sample(12, seed=4)
    good = write_faery(tmp_path / "v.aedat4", packets_of(ev, [6, 6]), compression).read_bytes()
    name = f"aedat4-{compression[0] if compression else 'none'}"
    fuzz_decoder(name, good, tmp_path / "fz.aedat4", lambda p: open_aedat(p, chunk_events=5),
                 cases=-(-FUZZ_CASES // 3))  # fmt: skip


def _write(p, b: bytes):
    p.write_bytes(b)
    return p


# --------------------------------------------------------------------------- bounded memory
@pytest.mark.parametrize("chunk", [1, 7, 1000, 4096])
def test_chunks_bounded_and_complete(tmp_path, chunk):
    ev = sample(4096, seed=3)
    p = write_faery(tmp_path / "a.aedat4", packets_of(ev, [1, 2000, 95, 2000]))
    with open_aedat(p, chunk_events=chunk) as s:
        parts = list(s)
    assert all(0 < c.size <= chunk for c in parts)
    assert all(c.size == chunk for c in parts[:-1])
    assert np.array_equal(np.concatenate(parts), ev)


def test_chunk_events_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="chunk_events=0 must be >= 1"):
        open_aedat(tmp_path / "x.aedat4", chunk_events=0)


# --------------------------------------------------------------------------- dispatch
def test_dispatch(tmp_path):
    ev = sample(500, seed=6)
    p = write_faery(tmp_path / "a.aedat4", [ev])
    assert FORMATS["aedat4"].write is None and FORMATS["aedat4"].extensions == (".aedat4",)
    assert detect_format(p) == "aedat4"
    assert np.array_equal(read_events(p), ev)
    with open_events(p) as s:
        assert s.format == "aedat4"
    # the bytes decide, not the name
    q = _write(tmp_path / "a.dat", p.read_bytes())
    assert detect_format(q) == "aedat4"


# --------------------------------------------------------------------------- bombs
@pytest.mark.parametrize(
    ("compression", "module"), [(("lz4", 1), "lz4.frame"), (("zstd", 3), "zstandard")]
)
def test_decompression_is_bounded(tmp_path, monkeypatch, compression, module):
    """A packet inflating past MAX_DECOMPRESSED_BYTES is refused at the bound (here 64 kB:
    a small bomb of 10^4 identical events, 160 kB of structs in 1-2 kB), not inflated."""
    pytest.importorskip(module)
    import er_core.io.aedat as aedat

    assert aedat.MAX_DECOMPRESSED_BYTES == 1 << 28
    ev = make_events(np.full(10_000, 5), np.zeros(10_000), np.zeros(10_000), np.ones(10_000))
    p = write_faery(tmp_path / "b.aedat4", [ev], compression, triggers=False)
    assert p.stat().st_size < 4096
    np.testing.assert_array_equal(open_aedat(p).read_all(), ev)
    monkeypatch.setattr(aedat, "MAX_DECOMPRESSED_BYTES", 1 << 16)
    with pytest.raises(RecordingError, match=r"b\.aedat4: byte \d+: packet decompresses to "
                       r"more than MAX_DECOMPRESSED_BYTES = 65536 bytes"):  # fmt: skip
        open_aedat(p).read_all()
