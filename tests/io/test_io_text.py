"""Text t,x,y,p files: round trips, accepted dialects, exact errors with byte offsets, chunks."""

from __future__ import annotations

import numpy as np
import pytest
from io_fuzz import fuzz_decoder

from er_core.events import EVENTS_DTYPE, make_events
from er_core.io.recording import RecordingError
from er_core.io.text import open_text, write_text

W, H = 1280, 720


def sample(n: int, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    t = np.sort(rng.integers(0, 1 << 40, n))
    return make_events(t, rng.integers(0, W, n), rng.integers(0, H, n), rng.integers(0, 2, n))


def read(tmp_path, text: str | bytes, chunk_events: int = 3) -> np.ndarray:
    p = tmp_path / "e.txt"
    p.write_bytes(text.encode() if isinstance(text, str) else text)
    return open_text(p, chunk_events=chunk_events).read_all()


@pytest.mark.parametrize("n", [0, 1, 5000])
def test_round_trip(tmp_path, n):
    ev = sample(n)
    write_text(tmp_path / "a.csv", ev)
    s = open_text(tmp_path / "a.csv")
    assert s.format == "text" and s.header["columns"] == ["t", "x", "y", "p"]
    out = s.read_all()
    assert out.dtype == EVENTS_DTYPE and np.array_equal(out, ev)


def test_round_trip_max_coordinates(tmp_path):
    ev = make_events([0, 7, 7], [W - 1, 0, W - 1], [H - 1, H - 1, 0], [1, 0, 1])
    write_text(tmp_path / "a.csv", ev)
    assert np.array_equal(open_text(tmp_path / "a.csv").read_all(), ev)


def test_write_refuses_overwrite_and_unsorted(tmp_path):
    (tmp_path / "a.csv").write_text("keep")
    with pytest.raises(FileExistsError, match="never overwritten"):
        write_text(tmp_path / "a.csv", sample(2))
    with pytest.raises(ValueError, match="not sorted"):
        write_text(tmp_path / "b.csv", make_events([5, 1], [0, 0], [0, 0], [0, 0]))
    assert sorted(p.name for p in tmp_path.iterdir()) == ["a.csv"]


def test_whitespace_comments_blank_lines_crlf_and_minus_one_polarity(tmp_path):
    ev = read(tmp_path, "# made by hand\r\n\r\n 10\t3  4 -1\r\n# mid\n11 5 6 1\n12 5 6 -1")
    assert ev.tolist() == [(10, 3, 4, 0), (11, 5, 6, 1), (12, 5, 6, 0)]


def test_header_aliases_and_comma_spaces(tmp_path):
    ev = read(tmp_path, "Timestamp, x, y, Polarity\n1, 2, 3, 0\n")
    assert ev.tolist() == [(1, 2, 3, 0)]


def test_seconds_are_converted_exactly_with_rounding(tmp_path):
    t_s = ["0.000001", "0.0000015", "1.9999994", "1.999999949", "12.5"]
    ev = read(tmp_path, "".join(f"{t} 1 1 1\n" for t in t_s))
    assert ev["t"].tolist() == [1, 2, 1_999_999, 2_000_000, 12_500_000]


@pytest.mark.parametrize(
    ("text", "offset", "what"),
    [
        ("1,2,3,1\n1,2,3\n", 8, "line 2: expected 4 fields t,x,y,p, got 3"),
        ("1,2,3,1\n1,2,,1\n", 8, "line 2: b'' is not an integer"),
        ("# c\n1 2 3 1\n2 2 3 1.5\n", 12, "line 3: b'1.5' is not an integer"),
        ("5 2 3 1\n4 2 3 1\n", 8, "line 2: timestamp 4 us < previous 5 us"),
        ("1 2 3 2\n", 0, "line 1: polarity 2 is not 0/1"),
        ("1 2 3 0\n2 2 3 -1\n", 8, "line 2: polarity -1 but OFF was 0 earlier"),
        ("1 70000 3 0\n", 0, "line 1: x=70000 outside 0..65535"),
        ("x,y,p,t\n1,2,3,1\n", 0, "line 1: header .* must name the columns t,x,y,p"),
        ("t,x,y,p\nt,x,y,p\n", 8, "line 2: b't' is not an integer"),
        ("0.5 1 1 1\n2 1 1 1\n", 10, "line 2: timestamp b'2' is not a decimal number"),
        ("1 1_0 1 1\n", 0, "line 1: b'1_0' is not an integer"),
    ],
)
def test_malformed_line_names_line_and_byte(tmp_path, text, offset, what):
    with pytest.raises(RecordingError, match=f"e.txt: byte {offset}: {what}"):
        read(tmp_path, text)


def test_binary_file_mislabelled_as_text_fails_at_open(tmp_path):
    p = tmp_path / "e.txt"
    p.write_bytes(bytes(range(256)) * 64)  # 16 KiB, first line 10 bytes
    with pytest.raises(RecordingError, match=r"e\.txt: byte 0: line 1: expected 4 fields"):
        open_text(p)


def test_overlong_line_is_refused_in_bounded_memory(tmp_path):
    with pytest.raises(RecordingError, match="byte 8: line 2: longer than 4096 B"):
        read(tmp_path, "1 2 3 1\n" + "9" * 3_000_000)


def test_fuzz_mutations_raise_or_decode_valid(tmp_path):
    write_text(tmp_path / "v.csv", sample(12, seed=4))
    good = (tmp_path / "v.csv").read_bytes()
    fuzz_decoder("text", good, tmp_path / "fz.csv", lambda p: open_text(p, chunk_events=5))


@pytest.mark.parametrize("chunk", [1, 7, 1000, 4096])
def test_chunks_bounded_and_complete(tmp_path, chunk):
    ev = sample(4096, seed=3)
    write_text(tmp_path / "a.csv", ev)
    with open_text(tmp_path / "a.csv", chunk_events=chunk) as s:
        parts = list(s)
    assert all(1 <= len(c) <= chunk for c in parts)
    assert len(parts) == -(-4096 // chunk)
    assert np.array_equal(np.concatenate(parts), ev)


def test_chunk_events_must_be_positive(tmp_path):
    with pytest.raises(ValueError, match="chunk_events=0 must be >= 1"):
        open_text(tmp_path / "a.csv", chunk_events=0)
