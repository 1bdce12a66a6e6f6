"""Prophesee RAW (EVT 2.0/2.1/3.0): round trips, compiled == numpy, real files, peers, bad bytes."""

from __future__ import annotations

import numpy as np
import pytest
from io_fuzz import fuzz_decoder
from tests_paths import SHARED_REAL

from er_core.events import EVENTS_DTYPE
from er_core.io.evt import (
    open_evt,
    read_evt,
    read_evt_reference,
    read_header,
    sniff,
    write_evt2,
    write_evt3,
)
from er_core.io.recording import RecordingError

W, H = 1280, 720
PROPHESEE = SHARED_REAL / "prophesee_via_expelliarmus"
needs_real = pytest.mark.skipif(not PROPHESEE.is_dir(), reason=f"{PROPHESEE} absent")
REAL = {  # file: (events, first t [us], width, height), counts from shared/data/real/README.md
    "evt3_sample.raw": (219_596, 11_718_656, 1280, 720),
    "evt3_test_pedestrians.raw": (5_000, 5_840_504, 1280, 720),
    "evt2_sample.raw": (539_481, 1_317_888, 640, 480),
    "evt2_test_sparklers.raw": (521_252, 913_716_224, 640, 480),
}


def make_stream(rng: np.random.Generator, n: int, duration_us: int, t0_us: int = 0) -> np.ndarray:
    """Half noise, half horizontal edge bursts (runs of 1-40 px with holes) over many rows."""
    noise = n // 2
    t = [rng.integers(t0_us, t0_us + duration_us, noise)]
    x = [rng.integers(0, W, noise)]
    y = [rng.integers(0, H, noise)]
    p = [rng.integers(0, 2, noise)]
    while sum(a.size for a in t) < n:
        length = int(rng.integers(1, 41))
        x0 = int(rng.integers(0, W - length))
        xs = x0 + np.flatnonzero(rng.random(length) < 0.7)
        t.append(np.full(xs.size, rng.integers(t0_us, t0_us + duration_us)))
        x.append(xs)
        y.append(np.full(xs.size, rng.integers(0, H)))
        p.append(np.full(xs.size, rng.integers(0, 2)))
    ev = np.empty(sum(a.size for a in t), EVENTS_DTYPE)
    for k, parts in zip("txyp", (t, x, y, p), strict=True):
        ev[k] = np.concatenate(parts)
    return ev[np.argsort(ev["t"], kind="stable")]


@pytest.fixture(scope="module")
def stream() -> np.ndarray:
    return make_stream(np.random.default_rng(0), 60_000, 10_000_000)


@pytest.fixture(scope="module")
def wrapping() -> np.ndarray:
    """Crosses the EVT 3.0 2^24 us wrap twice, with a 3 s empty gap."""
    rng = np.random.default_rng(1)
    a = make_stream(rng, 20_000, 14_000_000, 2_000_000)
    b = make_stream(rng, 20_000, 20_000_000, 19_000_000)
    return np.concatenate([a, b])


def evt3_words(path) -> np.ndarray:
    _, offset = read_header(path)
    return np.frombuffer(path.read_bytes()[offset:], "<u2")


# --------------------------------------------------------------------------- round trips
@pytest.mark.parametrize("writer", [write_evt3, write_evt2])
@pytest.mark.parametrize("name", ["stream", "wrapping"])
def test_round_trip_is_exact(tmp_path, writer, name, request):
    ev = request.getfixturevalue(name)
    writer(tmp_path / "a.raw", ev, width=W, height=H)
    with open_evt(tmp_path / "a.raw") as s:
        assert (s.width, s.height) == (W, H)
        back = s.read_all()
    np.testing.assert_array_equal(back, ev)
    np.testing.assert_array_equal(read_evt_reference(tmp_path / "a.raw"), ev)


@pytest.mark.parametrize("writer", [write_evt3, write_evt2])
def test_empty_round_trip(tmp_path, writer):
    writer(tmp_path / "e.raw", np.zeros(0, EVENTS_DTYPE), width=4, height=3)
    assert read_evt(tmp_path / "e.raw").size == 0
    assert read_header(tmp_path / "e.raw")[0]["width"] == 4


def test_evt3_writer_uses_every_word_shape(tmp_path, stream):
    write_evt3(tmp_path / "a.raw", stream, width=W, height=H)
    kinds = np.bincount(evt3_words(tmp_path / "a.raw") >> 12, minlength=16)
    assert all(kinds[k] > 0 for k in (0x0, 0x2, 0x3, 0x4, 0x5, 0x6, 0x8))


def test_evt3_row_of_32_is_base_vect12_vect12_vect8(tmp_path):
    ev = np.zeros(32, EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = 5, np.arange(100, 132), 7, 1
    write_evt3(tmp_path / "a.raw", ev, width=W, height=H)
    expected = [0x8000, 0x6005, 0x0007, 0x3800 | 100, 0x4FFF, 0x4FFF, 0x50FF]
    assert evt3_words(tmp_path / "a.raw").tolist() == expected


def test_evt3_writer_emits_time_high_for_every_step(tmp_path, wrapping):
    write_evt3(tmp_path / "a.raw", wrapping, width=W, height=H)
    words = evt3_words(tmp_path / "a.raw")
    high = words[words >> 12 == 0x8] & 0xFFF
    steps = np.diff(high.astype(np.int64)) % 4096
    assert set(np.unique(steps)) <= {0, 1}
    assert high.size == (int(wrapping["t"][-1]) >> 12) + 1


def test_header_and_sniff(tmp_path, stream):
    write_evt3(tmp_path / "a.raw", stream[:10], width=W, height=H)
    write_evt2(tmp_path / "b.raw", stream[:10], width=W, height=H)
    header, offset = read_header(tmp_path / "a.raw")
    assert header["evt_format"] == "evt3" and (header["width"], header["height"]) == (W, H)
    text = b"% evt 3.0\n% format EVT3;height=720;width=1280\n% geometry 1280x720\n% end\n"
    assert header["geometry"] == "1280x720" and offset == len(text)
    assert (tmp_path / "a.raw").read_bytes()[:offset] == text
    assert (sniff(tmp_path / "a.raw"), sniff(tmp_path / "b.raw")) == ("evt3", "evt2")
    np.save(tmp_path / "c.npy", stream[:10])
    (tmp_path / "d.raw").write_bytes(b"% hello world\n\x00\x80")
    assert sniff(tmp_path / "c.npy") is None and sniff(tmp_path / "d.raw") is None


def test_writers_refuse_overwrite_and_bad_events(tmp_path, stream):
    target = tmp_path / "a.raw"
    target.write_bytes(b"keep")
    with pytest.raises(FileExistsError, match="refusing to overwrite"):
        write_evt3(target, stream, width=W, height=H)
    assert target.read_bytes() == b"keep"
    with pytest.raises(ValueError, match=r"outside the sensor \(width=640\)"):
        write_evt3(tmp_path / "b.raw", stream, width=640, height=480)
    with pytest.raises(ValueError, match="timestamps not sorted"):
        write_evt2(tmp_path / "b.raw", stream[::-1].copy(), width=W, height=H)
    late = stream[:1].copy()
    late["t"] = 1 << 34
    with pytest.raises(ValueError, match=r"event times must lie in \[0, 17179869184\)"):
        write_evt2(tmp_path / "b.raw", late, width=W, height=H)
    assert not (tmp_path / "b.raw").exists()
    assert [p.name for p in tmp_path.iterdir()] == ["a.raw"]  # no temporary left behind


# --------------------------------------------------------------------------- EVT 2.1
def encode_evt21(ev: np.ndarray, width: int, height: int, legacy: bool = True) -> bytes:
    """A small spec-based EVT 2.1 encoder (one word per event) for the tests."""
    words = []
    high = -1
    for t, x, y, p in ev.tolist():
        if t >> 6 != high:
            high = t >> 6
            words.append((0x8 << 28 | high, 0))
        base = x & ~31
        words.append((p << 28 | (t & 63) << 22 | base << 11 | y, 1 << (x - base)))
    a = np.array(words, "<u4").reshape(-1, 2)
    a = a if legacy else a[:, ::-1]
    fmt = "EVT21;endianness=legacy" if legacy else "EVT21"
    text = f"% evt 2.1\n% format {fmt};height={height};width={width}\n% end\n"
    return text.encode() + np.ascontiguousarray(a).tobytes()


@pytest.mark.parametrize("legacy", [True, False])
def test_evt21_decodes_spec_encoding(tmp_path, stream, legacy):
    ev = stream[:3000]
    (tmp_path / "a.raw").write_bytes(encode_evt21(ev, W, H, legacy))
    assert sniff(tmp_path / "a.raw") == "evt21"
    np.testing.assert_array_equal(read_evt(tmp_path / "a.raw"), ev)
    np.testing.assert_array_equal(read_evt_reference(tmp_path / "a.raw"), ev)


def test_evt21_vector_mask_gives_32_events(tmp_path):
    head = (1 << 28) | (5 << 22) | (64 << 11) | 9
    data = np.array([0x8 << 28 | 2, 0, head, 0xFFFFFFFF], "<u4").tobytes()
    (tmp_path / "a.raw").write_bytes(b"% evt 2.1\n% geometry 128x16\n% end\n" + data)
    ev = read_evt(tmp_path / "a.raw")
    assert ev["x"].tolist() == list(range(64, 96))
    assert set(ev["t"].tolist()) == {2 * 64 + 5} and set(ev["p"].tolist()) == {1}


# --------------------------------------------------------------------------- bounded memory
@pytest.mark.parametrize("fmt", ["evt3", "evt2", "evt21"])
def test_chunks_are_bounded_and_concatenate_to_the_whole(tmp_path, stream, fmt):
    path = tmp_path / "a.raw"
    if fmt == "evt21":
        path.write_bytes(encode_evt21(stream[:5000], W, H))
        whole = stream[:5000]
    else:
        (write_evt3 if fmt == "evt3" else write_evt2)(path, stream, width=W, height=H)
        whole = stream
    with open_evt(path, chunk_events=100, block_bytes=1001) as s:
        chunks = list(s)
    assert len(chunks) > 10 and max(c.size for c in chunks) <= 100
    np.testing.assert_array_equal(np.concatenate(chunks), whole)


def test_chunk_events_must_fit_a_word():
    with pytest.raises(ValueError, match="chunk_events=8 must be at least 32"):
        open_evt("x.raw", chunk_events=8)


# --------------------------------------------------------------------------- real files
@needs_real
@pytest.mark.parametrize("name", sorted(REAL))
def test_real_file_counts_geometry_and_reference(name):
    count, t0, width, height = REAL[name]
    with open_evt(PROPHESEE / name) as s:
        assert (s.format, s.width, s.height) == (name[:4], width, height)
        ev = s.read_all()
    assert ev.size == count and int(ev["t"][0]) == t0
    assert np.all(np.diff(ev["t"]) >= 0)
    np.testing.assert_array_equal(read_evt_reference(PROPHESEE / name), ev)


@needs_real
def test_evt3_sample_keeps_the_backward_time_low_step():
    """The sensor steps TIME_LOW 811 -> 800 with no event between: no wrap, no gap."""
    t = read_evt(PROPHESEE / "evt3_sample.raw")["t"]
    assert int(t[-1] - t[0]) == 8801 and int(np.diff(t).max()) <= 1


# --------------------------------------------------------------------------- peers
def as_evt3_package(events) -> np.ndarray:
    ev = np.empty(len(events.t), EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = events.t, events.x, events.y, events.p
    return ev


@needs_real
@pytest.mark.parametrize("name", ["evt3_sample.raw", "evt3_test_pedestrians.raw"])
def test_real_evt3_equals_evt3_package(name):
    evt3 = pytest.importorskip("evt3")
    np.testing.assert_array_equal(
        read_evt(PROPHESEE / name), as_evt3_package(evt3.decode_file(str(PROPHESEE / name)))
    )


def test_our_evt3_equals_evt3_package(tmp_path, stream):
    evt3 = pytest.importorskip("evt3")
    write_evt3(tmp_path / "a.raw", stream, width=W, height=H)
    np.testing.assert_array_equal(
        as_evt3_package(evt3.decode_file(str(tmp_path / "a.raw"))), stream
    )


def to_faery(ev: np.ndarray, faery) -> np.ndarray:
    out = np.zeros(ev.size, faery.EVENTS_DTYPE)
    out["t"], out["x"], out["y"], out["on"] = ev["t"], ev["x"], ev["y"], ev["p"] == 1
    return out


def canonical(ev: np.ndarray) -> np.ndarray:
    return ev[np.lexsort((ev["p"], ev["x"], ev["y"], ev["t"]))]


@pytest.mark.parametrize("version", ["evt3", "evt2"])
def test_faery_writes_we_read(tmp_path, stream, version):
    faery = pytest.importorskip("faery")
    path = tmp_path / "f.raw"
    with faery.evt.Encoder(
        path=path, version=version, zero_t0=False, dimensions=(W, H), enforce_monotonic=True
    ) as encoder:
        encoder.write({"events": to_faery(stream, faery)})
    ev = read_evt(path)
    np.testing.assert_array_equal(canonical(ev), canonical(stream))
    np.testing.assert_array_equal(read_evt_reference(path), ev)


@pytest.mark.parametrize("writer", [write_evt3, write_evt2])
def test_we_write_faery_reads(tmp_path, stream, writer):
    faery = pytest.importorskip("faery")
    writer(tmp_path / "a.raw", stream, width=W, height=H)
    version = "evt3" if writer is write_evt3 else "evt2"
    with faery.evt.Decoder(tmp_path / "a.raw", None, version) as decoder:
        parts = [packet["events"] for packet in decoder if "events" in packet]
    got = np.concatenate(parts)
    np.testing.assert_array_equal(got["t"], stream["t"])
    np.testing.assert_array_equal(canonical_faery(got), canonical(stream))


def canonical_faery(got: np.ndarray) -> np.ndarray:
    ev = np.empty(got.size, EVENTS_DTYPE)
    ev["t"], ev["x"], ev["y"], ev["p"] = got["t"], got["x"], got["y"], got["on"]
    return canonical(ev)


# --------------------------------------------------------------------------- bad input
@pytest.fixture()
def small(tmp_path, stream):
    write_evt3(tmp_path / "s.raw", stream[:200], width=W, height=H)
    _, offset = read_header(tmp_path / "s.raw")
    return tmp_path / "s.raw", offset


def both_raise(path, match):
    with pytest.raises(RecordingError, match=match):
        read_evt(path)
    with pytest.raises(RecordingError, match=match):
        read_evt_reference(path)


def test_truncated_final_word(small):
    path, _ = small
    data = path.read_bytes()
    path.write_bytes(data[:-1])
    both_raise(path, rf"s\.raw: byte {len(data) - 2}: truncated final word \(1 of 2 bytes\)")


def test_undefined_word_type(small):
    path, offset = small
    data = bytearray(path.read_bytes())
    data[offset + 11] = 0x90  # word 5's high byte: type 0x9 is undefined in EVT 3.0
    path.write_bytes(bytes(data))
    both_raise(path, rf"byte {offset + 10}: undefined EVT3 word type 0x9")


def test_time_high_stepping_back_is_an_error(tmp_path):
    words = np.array([0x8005, 0x6000, 0x0001, 0x2001, 0x8004, 0x2002], "<u2")
    (tmp_path / "a.raw").write_bytes(b"% evt 3.0\n% end\n" + words.tobytes())
    both_raise(tmp_path / "a.raw", r"byte 24: TIME_HIGH steps backwards")


def test_event_time_going_back_is_an_error(tmp_path):
    words = np.array([0x8 << 28 | 7, 1 << 28 | 9 << 22 | 3 << 11 | 2, 3 << 22 | 4 << 11], "<u4")
    (tmp_path / "a.raw").write_bytes(b"% evt 2.0\n" + words.tobytes())
    both_raise(tmp_path / "a.raw", r"byte 18: event time goes backwards")


def test_coordinate_outside_geometry_is_an_error(tmp_path):
    words = np.array([0x8000, 0x6000, 0x0002, 0x3000 | 60, 0x4801], "<u2")
    (tmp_path / "a.raw").write_bytes(b"% format EVT3;height=8;width=64\n% end\n" + words.tobytes())
    both_raise(tmp_path / "a.raw", r"byte 46: event coordinate outside the header geometry")


def test_header_without_format(tmp_path):
    (tmp_path / "a.raw").write_bytes(b"% date today\n% end\n\x00\x80")
    both_raise(tmp_path / "a.raw", r"a\.raw: byte 19: header names no EVT format")


def test_events_before_the_first_time_high_are_dropped(tmp_path):
    words = np.array([0x6001, 0x0001, 0x2001, 0x8001, 0x2002], "<u2")
    (tmp_path / "a.raw").write_bytes(b"% evt 3.0\n" + words.tobytes())
    ev = read_evt(tmp_path / "a.raw")
    assert ev.tolist() == [(4096, 2, 0, 0)]


@pytest.mark.parametrize("fmt", ["evt3", "evt2", "evt21"])
def test_fuzz_mutated_files_raise_or_decode_as_the_reference(tmp_path, stream, fmt):
    path = tmp_path / "v.raw"
    if fmt == "evt21":
        path.write_bytes(encode_evt21(stream[:120], W, H))
    else:
        {"evt3": write_evt3, "evt2": write_evt2}[fmt](path, stream[:120], width=W, height=H)
    fuzz_decoder(fmt, path.read_bytes(), tmp_path / "fz.raw",
                 lambda p: open_evt(p, chunk_events=128), reference=read_evt_reference)  # fmt: skip


def test_read_evt_grows_its_buffer_past_one_event_per_word(tmp_path):
    """Full 32-px rows give 32 events per 6 words: read_evt's first guess is too small."""
    ev = np.zeros(32 * 1000, EVENTS_DTYPE)
    ev["t"] = np.repeat(np.arange(1000) * 3, 32)
    ev["x"] = np.tile(np.arange(32), 1000) + 64
    ev["y"] = np.repeat(np.arange(1000) % H, 32)
    write_evt3(tmp_path / "a.raw", ev, width=W, height=H)
    assert evt3_words(tmp_path / "a.raw").size < ev.size / 4
    np.testing.assert_array_equal(read_evt(tmp_path / "a.raw"), ev)
