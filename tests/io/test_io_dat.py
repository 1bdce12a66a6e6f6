"""Prophesee DAT: round trips, the real N-CARS file, faery as a peer, bad input, bounded chunks."""

from __future__ import annotations

import numpy as np
import pytest
from io_fuzz import fuzz_decoder
from tests_paths import SHARED_REAL

from er_core.events import EVENTS_DTYPE, make_events
from er_core.io.dat import T_MAX_US, open_dat, pack_records, sniff, write_dat
from er_core.io.recording import RecordingError

W, H = 1280, 720
REAL = SHARED_REAL / "prophesee_via_expelliarmus"


def sample(n: int, seed: int = 0, t_max: int = 10_000_000) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, t_max, n))
    return make_events(t, rng.integers(0, W, n), rng.integers(0, H, n), rng.integers(0, 2, n))


def corner_events() -> np.ndarray:
    t, x, y = [0, 1, 1, T_MAX_US], [0, W - 1, 0, W - 1], [0, H - 1, H - 1, 0]
    return make_events(t, x, y, [0, 1, 1, 0])


@pytest.mark.parametrize("n", [0, 1, 5000])
def test_round_trip(tmp_path, n):
    ev = sample(n)
    write_dat(tmp_path / "a.dat", ev, width=W, height=H)
    s = open_dat(tmp_path / "a.dat")
    assert (s.format, s.width, s.height) == ("dat", W, H)
    out = s.read_all()
    assert out.dtype == EVENTS_DTYPE and np.array_equal(out, ev)
    assert sniff(tmp_path / "a.dat")


def test_round_trip_max_coordinates_and_time(tmp_path):
    ev = corner_events()
    write_dat(tmp_path / "a.dat", ev, width=W, height=H)
    assert np.array_equal(open_dat(tmp_path / "a.dat").read_all(), ev)


def test_bit_layout_matches_faery_bytes():
    # faery wrote 0x10b3c4ff for (x=1279, y=719, p=1) (research/events_sim_formats.md)
    assert int(pack_records(make_events([0], [1279], [719], [1]))["w"][0]) == 0x10B3C4FF


@pytest.mark.skipif(not REAL.is_dir(), reason=f"{REAL} absent (../shared not checked out)")
def test_real_ncars_file_equals_reference():
    ref = np.load(REAL / "dat_test_NCARS_reference.npy")
    assert sniff(REAL / "dat_test_NCARS.dat")
    s = open_dat(REAL / "dat_test_NCARS.dat", chunk_events=1000)
    assert s.width is None and s.header["Version"] == "2"
    ev = s.read_all()
    assert ev.size == ref.size == 4407
    for c in ("t", "x", "y", "p"):
        assert np.array_equal(ev[c].astype(np.int64), ref[c].astype(np.int64)), c


@pytest.mark.skipif(not REAL.is_dir(), reason=f"{REAL} absent (../shared not checked out)")
def test_raw_files_are_not_sniffed_as_dat():
    assert not sniff(REAL / "evt3_sample.raw") and not sniff(REAL / "evt2_sample.raw")


def to_faery(ev: np.ndarray, faery) -> np.ndarray:
    out = np.zeros(ev.size, faery.EVENTS_DTYPE)
    out["t"], out["x"], out["y"], out["on"] = ev["t"], ev["x"], ev["y"], ev["p"].astype(bool)
    return out


def from_faery(f: np.ndarray) -> np.ndarray:
    return make_events(f["t"].astype(np.int64), f["x"], f["y"], f["on"].astype(np.uint8))


def test_faery_writes_we_read(tmp_path):
    faery = pytest.importorskip("faery")
    ev = np.concatenate([sample(3000, seed=1), corner_events()[-1:]])
    faery.events_stream_from_array(to_faery(ev, faery), dimensions=(W, H)).to_file(
        tmp_path / "f.dat"
    )
    s = open_dat(tmp_path / "f.dat")
    assert (s.width, s.height) == (W, H)
    assert np.array_equal(s.read_all(), ev)


def test_we_write_faery_reads(tmp_path):
    faery = pytest.importorskip("faery")
    ev = np.concatenate([sample(3000, seed=2), corner_events()[-1:]])
    write_dat(tmp_path / "a.dat", ev, width=W, height=H)
    stream = faery.events_stream_from_file(tmp_path / "a.dat")
    assert stream.dimensions() == (W, H)
    assert np.array_equal(from_faery(np.concatenate(list(stream))), ev)


# --------------------------------------------------------------------------- writer refusals
def test_write_refuses_overwrite(tmp_path):
    (tmp_path / "a.dat").write_bytes(b"x")
    with pytest.raises(FileExistsError, match="never overwritten"):
        write_dat(tmp_path / "a.dat", sample(3), width=W, height=H)
    assert (tmp_path / "a.dat").read_bytes() == b"x"


def test_write_refuses_time_beyond_32_bits(tmp_path):
    ev = make_events([0, T_MAX_US + 1], [0, 0], [0, 0], [0, 1])
    with pytest.raises(ValueError, match=f"t={T_MAX_US + 1}"):
        write_dat(tmp_path / "a.dat", ev, width=W, height=H)
    assert list(tmp_path.iterdir()) == []


def test_write_refuses_events_outside_geometry(tmp_path):
    with pytest.raises(ValueError, match="x\\[0\\]=1280 outside"):
        write_dat(tmp_path / "a.dat", make_events([0], [W], [0], [1]), width=W, height=H)
    with pytest.raises(ValueError, match="width=0 must be"):
        write_dat(tmp_path / "a.dat", sample(1), width=0, height=H)


# --------------------------------------------------------------------------- bad input
def valid_bytes(tmp_path, n=20) -> bytes:
    write_dat(tmp_path / "v.dat", sample(n), width=W, height=H)
    return (tmp_path / "v.dat").read_bytes()


def data_start(b: bytes) -> int:
    return b.index(b"\x0c\x08") + 2


def read_bytes(tmp_path, b: bytes, chunk_events: int = 7) -> np.ndarray:
    p = tmp_path / "bad.dat"
    p.write_bytes(b)
    return open_dat(p, chunk_events=chunk_events).read_all()


def test_truncated_record(tmp_path):
    b = valid_bytes(tmp_path)
    with pytest.raises(RecordingError, match=f"bad.dat: byte {len(b) - 8}: truncated record"):
        read_bytes(tmp_path, b[:-3])


def test_truncated_after_header(tmp_path):
    b = valid_bytes(tmp_path)
    with pytest.raises(RecordingError, match=f"byte {data_start(b) - 2}: truncated: no event type"):
        read_bytes(tmp_path, b[: data_start(b) - 2])


def test_flipped_header_is_not_dat(tmp_path):
    b = valid_bytes(tmp_path)
    with pytest.raises(RecordingError, match="byte 0: not a DAT file"):
        read_bytes(tmp_path, b"$" + b[1:])
    assert not sniff(tmp_path / "bad.dat")


def test_corrupted_geometry(tmp_path):
    b = valid_bytes(tmp_path).replace(b"% Width 1280", b"% Width 12#0")
    at = data_start(b) - 2
    with pytest.raises(RecordingError, match=f"byte {at}: header: Width '12#0' is not a size"):
        read_bytes(tmp_path, b)


def test_wrong_type_byte(tmp_path):
    b = bytearray(valid_bytes(tmp_path))
    at = data_start(b) - 2
    b[at] = 0x0E
    with pytest.raises(RecordingError, match=f"byte {at}: event type 0x0E is not"):
        read_bytes(tmp_path, bytes(b))


def test_wrong_size_byte(tmp_path):
    b = bytearray(valid_bytes(tmp_path))
    at = data_start(b) - 1
    b[at] = 0x10
    with pytest.raises(RecordingError, match=f"byte {at}: event size 16 is not 8"):
        read_bytes(tmp_path, bytes(b))


def test_decreasing_time_is_an_error_not_a_wrap(tmp_path):
    b = valid_bytes(tmp_path)
    recs = np.frombuffer(b[data_start(b) :], "<u4").reshape(-1, 2).copy()
    recs[11, 0] = recs[10, 0] - 1
    with pytest.raises(RecordingError, match=f"byte {data_start(b) + 88}: timestamp .* < previous"):
        read_bytes(tmp_path, b[: data_start(b)] + recs.tobytes())


def test_bad_polarity_and_outside_geometry(tmp_path):
    b = valid_bytes(tmp_path)
    for word, what in ((0x20000000, "polarity 2"), (1300, "x=1300 outside")):
        recs = np.frombuffer(b[data_start(b) :], "<u4").reshape(-1, 2).copy()
        recs[3, 1] = word
        with pytest.raises(RecordingError, match=f"byte {data_start(b) + 24}: {what}"):
            read_bytes(tmp_path, b[: data_start(b)] + recs.tobytes())


def test_text_file_mislabelled_as_dat(tmp_path):
    with pytest.raises(RecordingError, match="byte 0: not a DAT file"):
        read_bytes(tmp_path, b"t,x,y,p\n1,2,3,1\n")


def test_fuzz_mutations_raise_or_decode_valid(tmp_path):
    good = valid_bytes(tmp_path, n=12)
    fuzz_decoder("dat", good, tmp_path / "fz.dat", lambda p: open_dat(p, chunk_events=5))


# --------------------------------------------------------------------------- bounded memory
@pytest.mark.parametrize("chunk", [1, 7, 1000, 4096])
def test_chunks_bounded_and_complete(tmp_path, chunk):
    ev = sample(4096, seed=3)
    write_dat(tmp_path / "a.dat", ev, width=W, height=H)
    with open_dat(tmp_path / "a.dat", chunk_events=chunk) as s:
        parts = list(s)
    assert all(1 <= len(c) <= chunk for c in parts)
    assert len(parts) == -(-4096 // chunk)
    assert np.array_equal(np.concatenate(parts), ev)


def test_chunk_events_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="chunk_events=0 must be >= 1"):
        open_dat(tmp_path / "a.dat", chunk_events=0)
