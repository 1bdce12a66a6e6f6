"""er_core.io.formats: detection by bytes, streaming in bounded chunks, round trips, errors;
``eventradar convert``."""

from __future__ import annotations

import subprocess
import sys

import numpy as np
import pytest
from io_fuzz import FUZZ_CASES, fuzz_decoder

from er_core.events import EVENTS_DTYPE, make_events
from er_core.io import (
    FORMATS,
    RecordingError,
    detect_format,
    open_events,
    read_events,
    write_events,
)


def generated(n: int = 5000, seed: int = 0, width: int = 1280, height: int = 720) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, 3_000_000, n))
    return make_events(t, rng.integers(0, width, n), rng.integers(0, height, n),
                       rng.integers(0, 2, n))  # fmt: skip


@pytest.mark.parametrize("fmt", ["npy", "h5"])
def test_round_trip_and_bounded_chunks(tmp_path, fmt):
    ev = generated()
    path = write_events(tmp_path / f"e.{fmt}", ev, width=1280, height=720)
    assert detect_format(path) == fmt
    np.testing.assert_array_equal(read_events(path), ev)
    with open_events(path, chunk_events=1000) as stream:
        chunks = list(stream)
    assert [c.size for c in chunks] == [1000] * 5 and all(c.dtype == EVENTS_DTYPE for c in chunks)
    np.testing.assert_array_equal(np.concatenate(chunks), ev)
    empty = write_events(tmp_path / f"empty.{fmt}", ev[:0])
    assert read_events(empty).size == 0


def test_bytes_decide_over_the_extension(tmp_path):
    ev = generated(100)
    path = write_events(tmp_path / "e.npy", ev)
    renamed = path.rename(tmp_path / "e.h5")  # NumPy bytes behind an HDF5 name
    assert detect_format(renamed) == "npy"
    np.testing.assert_array_equal(read_events(renamed), ev)


def test_unknown_and_bad_files_name_the_file(tmp_path):
    junk = tmp_path / "junk.bin"
    junk.write_bytes(b"\x00\x01garbage")
    with pytest.raises(RecordingError, match=r"junk\.bin: byte 0: not an event file"):
        read_events(junk)
    wrong = tmp_path / "wrong.npy"
    np.save(wrong, np.zeros(3))
    with pytest.raises(RecordingError, match=r"wrong\.npy: holds float64 \(3,\), not EVENTS_DTYPE"):
        read_events(wrong)
    truncated = tmp_path / "cut.npy"
    truncated.write_bytes(write_events(tmp_path / "full.npy", generated(50)).read_bytes()[:200])
    with pytest.raises(RecordingError, match=r"cut\.npy: not a readable \.npy event file"):
        read_events(truncated)
    with pytest.raises(RecordingError, match=r"missing\.npy: cannot read"):
        read_events(tmp_path / "missing.npy")


def test_writers_refuse_to_overwrite_and_name_bad_input(tmp_path):
    ev = generated(10)
    write_events(tmp_path / "e.npy", ev)
    with pytest.raises(FileExistsError, match="never overwritten"):
        write_events(tmp_path / "e.npy", ev)
    with pytest.raises(ValueError, match=r"no event format writes '\.xyz'"):
        write_events(tmp_path / "e.xyz", ev)
    with pytest.raises(ValueError, match=r"format='nope' cannot be written"):
        write_events(tmp_path / "f.npy", ev, "nope")
    with pytest.raises(ValueError, match=r"x\[\d+\]=\d+ outside the sensor"):
        write_events(tmp_path / "g.npy", ev, width=10, height=10)
    assert sorted(p.name for p in tmp_path.iterdir()) == ["e.npy"]  # nothing partial left


def test_every_format_has_a_magic_or_an_extension():
    for name, fmt in FORMATS.items():
        assert fmt.extensions and fmt.name == name


def test_convert_command_between_formats(tmp_path):
    ev = generated(2000)
    src = write_events(tmp_path / "in.npy", ev)
    exe = [sys.executable, "-m", "eventradar", "convert"]
    res = subprocess.run([*exe, str(src), str(tmp_path / "out.h5"), "--width", "1280",
                          "--height", "720"], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    assert "2000 events, sensor 1280x720" in res.stdout
    np.testing.assert_array_equal(read_events(tmp_path / "out.h5"), ev)
    again = subprocess.run([*exe, str(src), str(tmp_path / "out.h5")], capture_output=True,
                           text=True)  # fmt: skip
    assert again.returncode == 2 and "never overwritten" in again.stderr


def test_dat_and_text_through_the_dispatch(tmp_path):
    ev = generated(3000)
    dat = write_events(tmp_path / "e.dat", ev, width=1280, height=720)
    txt = write_events(tmp_path / "e.csv", ev)
    assert detect_format(dat) == "dat" and detect_format(txt) == "text"
    with open_events(dat) as stream:
        assert (stream.format, stream.width, stream.height) == ("dat", 1280, 720)
        np.testing.assert_array_equal(stream.read_all(), ev)
    np.testing.assert_array_equal(read_events(txt), ev)
    disguised = dat.rename(tmp_path / "e.npy")  # DAT bytes behind a NumPy name
    assert detect_format(disguised) == "dat"


@pytest.mark.parametrize("fmt", ["evt3", "evt2"])
def test_raw_through_the_dispatch_and_convert_to_dat(tmp_path, fmt):
    ev = generated(4000)
    raw = write_events(tmp_path / f"{fmt}.raw", ev, fmt, width=1280, height=720)
    assert detect_format(raw) == fmt
    with open_events(raw) as stream:
        assert (stream.format, stream.width, stream.height) == (fmt, 1280, 720)
        np.testing.assert_array_equal(stream.read_all(), ev)
    res = subprocess.run([sys.executable, "-m", "eventradar", "convert", str(raw),
                          str(tmp_path / "out.dat")], capture_output=True, text=True)  # fmt: skip
    assert res.returncode == 0, res.stderr
    np.testing.assert_array_equal(read_events(tmp_path / "out.dat"), ev)
    assert write_events(tmp_path / "default.raw", ev, width=1280, height=720).is_file()
    assert detect_format(tmp_path / "default.raw") == "evt3"  # .raw is written as EVT 3.0


@pytest.mark.filterwarnings("ignore:Reading `.npy` or `.npz` file required additional")
@pytest.mark.parametrize("fmt", ["npy", "h5"])
def test_fuzz_mutated_files(tmp_path, fmt):
    """The bytes are any values here (no format-level checks): the stream checks them. An
    HDF5 file's bytes are parsed by libhdf5, not by us, at 2.5 ms a case: a tenth of the
    cases checks that its errors come out as RecordingError."""
    cases = FUZZ_CASES
    if fmt == "h5":
        cases //= 10
    good = write_events(tmp_path / f"v.{fmt}", generated(12, width=64, height=48), width=64,
                        height=48).read_bytes()  # fmt: skip
    opener = FORMATS[fmt].open
    fuzz_decoder(fmt, good, tmp_path / f"fz.{fmt}", lambda p: opener(p, chunk_events=5),
                 cases=cases, located=False)  # fmt: skip


def test_npy_stream_refuses_unsorted_events(tmp_path):
    ev = generated(10)
    ev["t"][7] = 0
    np.save(tmp_path / "u.npy", ev)
    with open_events(tmp_path / "u.npy", chunk_events=4) as stream:
        assert stream.format == "npy"
        with pytest.raises(RecordingError, match=r"u\.npy: events from 4: timestamps not sorted: "
                           r"t\[3\]=0"):  # fmt: skip
            stream.read_all()
    ev = generated(10)
    ev["t"][4:] -= ev["t"][4] - ev["t"][0]  # sorted inside each chunk, not across them
    np.save(tmp_path / "v.npy", ev)
    with pytest.raises(RecordingError, match=r"v\.npy: event 4: t=\d+ < previous t=\d+ \[us\]"):
        open_events(tmp_path / "v.npy", chunk_events=4).read_all()
