"""ROS 2 bags of event_camera_msgs/EventPacket: hand-built bags with exact expectations
(decoder state across messages, the 24-bit wrap, time_base), streams cut anywhere, bad
input, the real bags against the digests of the reader this one replaced, and a fuzz."""

from __future__ import annotations

import hashlib
import sqlite3
import struct

import numpy as np
import pytest
from io_fuzz import fuzz_decoder
from tests_paths import SHARED_REAL

from er_core.events import EVENTS_DTYPE, make_events
from er_core.io import FORMATS, RecordingError, detect_format, open_events, read_events
from er_core.io.evt import read_header, write_evt2, write_evt3
from er_core.io.rosbag import EVENT_TYPE, open_rosbag, parse_event_packet

W, H = 1280, 720
ROS = SHARED_REAL / "ros_event_camera"
REAL = {  # bag directory: (events, ON, width, height, sha256 of the events' bytes)
    # digests of the sqlite3 + CDR + EVT3 reader that er_core.sim.realism had before
    "event_camera_py/test_events_1": (
        343_474, 125_183, 640, 480,
        "8b2a8821cd94ba4cba2af413408ef72bde064a42c0a8c6737c7d784c61d7ccfd",
    ),
    "event_camera_codecs/test_data_evt3_trigger": (
        82_469, 41_439, 1280, 720,
        "8721ec1753c3cb9aadb3db1287486f9c2dd97d3bb74d949ae83becce9b208c93",
    ),
}  # fmt: skip


# --------------------------------------------------------------------------- building bags
def cdr_packet(
    events: bytes,
    width: int = W,
    height: int = H,
    *,
    encoding: str = "evt3",
    time_base: int = 0,
    seq: int = 0,
    frame_id: str = "cam0",
    stamp_ns: int = 0,
    order: str = "<",
) -> bytes:
    """A CDR-serialised EventPacket, written field by field from the message definition."""
    out = bytearray(b"\x00\x01\x00\x00" if order == "<" else b"\x00\x00\x00\x00")

    def put(code: str, value: int) -> None:
        size = struct.calcsize(code)
        out.extend(b"\x00" * (-(len(out) - 4) % size))
        out.extend(struct.pack(order + code, value))

    def put_bytes(b: bytes) -> None:
        put("I", len(b))
        out.extend(b)

    put("i", stamp_ns // 10**9)
    put("I", stamp_ns % 10**9)
    put_bytes(frame_id.encode() + b"\x00")
    put("I", height)
    put("I", width)
    put("Q", seq)
    put("Q", time_base)
    put_bytes(encoding.encode() + b"\x00")
    put("B", 0)
    put_bytes(events)
    return bytes(out)


def words(*w: int) -> bytes:
    return np.array(w, "<u2").tobytes()


def write_bag(path, messages, *, topics=(("/event_camera/events", EVENT_TYPE),), topic_id=1):
    """A rosbag2 sqlite3 file: ``topics`` as (name, type), ``messages`` (CDR data) on
    ``topic_id``, timestamps 1000 ns apart; 512-byte pages keep it small."""
    con = sqlite3.connect(path)
    con.executescript(
        "PRAGMA page_size=512;"
        "CREATE TABLE topics(id INTEGER PRIMARY KEY, name TEXT NOT NULL, type TEXT NOT NULL,"
        " serialization_format TEXT NOT NULL, offered_qos_profiles TEXT NOT NULL);"
        "CREATE TABLE messages(id INTEGER PRIMARY KEY, topic_id INTEGER NOT NULL,"
        " timestamp INTEGER NOT NULL, data BLOB NOT NULL);"
        "CREATE INDEX timestamp_idx ON messages (timestamp ASC);"
    )
    con.executemany("INSERT INTO topics VALUES (?, ?, ?, 'cdr', '')",
                    [(i + 1, n, t) for i, (n, t) in enumerate(topics)])  # fmt: skip
    con.executemany("INSERT INTO messages VALUES (?, ?, ?, ?)",
                    [(i + 1, topic_id, 1000 * i, m) for i, m in enumerate(messages)])  # fmt: skip
    con.commit()
    con.close()
    return path


def payload_of(path) -> bytes:
    """The words of a RAW file (no header)."""
    return path.read_bytes()[read_header(path)[1] :]


def split(data: bytes, word: int, n: int, rng: np.random.Generator) -> list[bytes]:
    """``data`` cut at ``n - 1`` random word boundaries (empty messages included)."""
    cuts = np.sort(rng.integers(0, len(data) // word + 1, n - 1)) * word
    return [data[a:b] for a, b in zip([0, *cuts], [*cuts, len(data)], strict=True)]


def sample(rng: np.random.Generator, n: int, duration_us: int, w: int = W, h: int = H):
    t = np.sort(rng.integers(0, duration_us, n))
    return make_events(t, rng.integers(0, w, n), rng.integers(0, h, n), rng.integers(0, 2, n))


# --------------------------------------------------------------------------- exact decoding
def test_state_carries_across_messages_and_time_base_is_kept_aside(tmp_path):
    messages = [
        words(0x2001, 0x8001, 0x6005, 0x0007, 0x3800 | 100),  # dropped ADDR_X, then state only
        words(0x4005, 0x2003),  # VECT_12 on message 1's row / base x, an ADDR_X
        words(0x8FFF, 0x6001, 0x2004),
        words(0x8000, 0x6002, 0x2005),  # TIME_HIGH 0xFFF -> 0x000: the 24-bit wrap
    ]
    bag = tmp_path / "b.db3"
    write_bag(bag, [cdr_packet(m, time_base=123_456_789, frame_id="0293",
                               stamp_ns=5 * 10**9 + 7) for m in messages])  # fmt: skip
    with open_rosbag(bag) as stream:
        assert (stream.format, stream.width, stream.height) == ("rosbag", W, H)
        assert stream.header == {
            "topic": "/event_camera/events", "files": ["b.db3"], "encoding": "evt3",
            "frame_id": "0293", "time_base": 123_456_789, "stamp_ns": 5_000_000_007,
        }  # fmt: skip
        ev = stream.read_all()
    assert ev.tolist() == [
        (1 << 12 | 5, 100, 7, 1),
        (1 << 12 | 5, 102, 7, 1),
        (1 << 12 | 5, 3, 7, 0),
        (0xFFF << 12 | 1, 4, 7, 0),
        (1 << 24 | 2, 5, 7, 0),
    ]


@pytest.mark.parametrize("order", ["<", ">"])
def test_parse_event_packet_reads_every_field(order):
    data = cdr_packet(b"\x01\x02\x03\x04", 640, 480, encoding="evt2", time_base=2**40 + 3,
                      seq=9, frame_id="ab", stamp_ns=3 * 10**9 + 4, order=order)  # fmt: skip
    pkt = parse_event_packet(data)
    fields = (pkt.stamp_ns, pkt.frame_id, pkt.width, pkt.height, pkt.seq, pkt.time_base)
    assert fields == (3_000_000_004, "ab", 640, 480, 9, 2**40 + 3)
    assert (pkt.encoding, pkt.is_bigendian, pkt.events) == ("evt2", False, b"\x01\x02\x03\x04")
    assert data[pkt.events_offset :] == b"\x01\x02\x03\x04"


@pytest.mark.parametrize(("fmt", "writer", "word"), [("evt3", write_evt3, 2),
                                                     ("evt2", write_evt2, 4)])  # fmt: skip
def test_a_stream_cut_anywhere_into_messages_decodes_whole(tmp_path, fmt, writer, word):
    rng = np.random.default_rng(3)
    ev = sample(rng, 20_000, 20_000_000)  # crosses the EVT 3.0 wrap at 2^24 us
    writer(tmp_path / "a.raw", ev, width=W, height=H)
    parts = split(payload_of(tmp_path / "a.raw"), word, 60, rng)
    bag = write_bag(tmp_path / "a.db3", [cdr_packet(p, encoding=fmt) for p in parts])
    np.testing.assert_array_equal(read_events(bag), ev)
    with open_events(bag, chunk_events=1000) as stream:
        chunks = list(stream)
    assert max(c.size for c in chunks) <= 1000
    np.testing.assert_array_equal(np.concatenate(chunks), ev)


def test_a_bag_directory_reads_its_files_in_order(tmp_path):
    ev = sample(np.random.default_rng(4), 3000, 2_000_000)
    write_evt3(tmp_path / "a.raw", ev, width=W, height=H)
    data = payload_of(tmp_path / "a.raw")
    half = len(data) // 4 * 2
    bag = tmp_path / "bag"
    bag.mkdir()
    write_bag(bag / "bag_0.db3", [cdr_packet(data[:half])])
    write_bag(bag / "bag_1.db3", [cdr_packet(data[half:])])
    (bag / "metadata.yaml").write_text(
        "rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n"
        "  relative_file_paths: [bag_0.db3, bag_1.db3]\n"
    )
    assert detect_format(bag) == "rosbag"
    np.testing.assert_array_equal(read_events(bag), ev)


def test_a_topic_with_no_messages_is_empty(tmp_path):
    with open_rosbag(write_bag(tmp_path / "e.db3", [])) as stream:
        assert (stream.width, stream.height) == (None, None)
        assert stream.read_all().size == 0


def test_dispatch(tmp_path):
    bag = write_bag(tmp_path / "a.db3", [cdr_packet(words(0x8000, 0x2001))])
    assert FORMATS["rosbag"].write is None and FORMATS["rosbag"].extensions == (".db3",)
    assert detect_format(bag) == "rosbag"
    disguised = bag.rename(tmp_path / "a.raw")  # the sqlite3 magic decides, not the name
    assert detect_format(disguised) == "rosbag"
    assert read_events(disguised).tolist() == [(0, 1, 0, 0)]


# --------------------------------------------------------------------------- bad input
def test_two_event_topics_need_a_choice(tmp_path):
    topics = (("/a", EVENT_TYPE), ("/b", EVENT_TYPE))
    bag = write_bag(tmp_path / "t.db3", [cdr_packet(words(0x8000, 0x2007))], topics=topics,
                    topic_id=2)  # fmt: skip
    with pytest.raises(RecordingError, match=r"t\.db3: not one topic of type .*several: pass"):
        open_rosbag(bag)
    assert open_rosbag(bag, topic="/b").read_all().tolist() == [(0, 7, 0, 0)]
    assert open_rosbag(bag, topic="/a").read_all().size == 0


@pytest.mark.parametrize(
    ("messages", "match"),
    [
        ([cdr_packet(b"\x00" * 8, encoding="mono")],
         r"b\.db3: message 1: encoding 'mono' is not read \(only evt3, evt2\)"),
        ([cdr_packet(words(0x8000)), cdr_packet(words(0x8000), 640, 480)],
         r"message 2: evt3 640x480 px differs from the first message \(evt3 1280x720 px\)"),
        ([cdr_packet(b"\x00\x80\x01")], r"message 1: byte 68: 3 bytes of events is not whole"),
        ([cdr_packet(words(0x8005)), cdr_packet(words(0x8003))],
         r"message 2: byte 68: TIME_HIGH steps backwards"),
        ([cdr_packet(words(0x8000, 0x0001, 0x9000))],
         r"message 1: byte 72: undefined EVT3 word type 0x9 \(word 0x9000\)"),
        ([cdr_packet(words(0x8000, 0x0000 | 720, 0x2000))],
         r"message 1: byte 72: event coordinate outside"),
        ([cdr_packet(words(0x8000), 0, 720)], r"message 1: geometry 0x720 px"),
        ([cdr_packet(words(0x8000))[:60]],
         r"message 1: byte 56: EventPacket: encoding: 5 bytes past the 60-byte message"),
        ([b"\x01\x00\x00\x00"], r"message 1: byte 0: EventPacket: CDR encapsulation 01000000"),
    ],
)  # fmt: skip
def test_bad_messages_name_the_message_and_byte(tmp_path, messages, match):
    """A packet's events start at byte 68 (frame_id "cam0")."""
    assert parse_event_packet(cdr_packet(b"")).events_offset == 68
    bag = write_bag(tmp_path / "b.db3", messages)
    with pytest.raises(RecordingError, match=match):
        open_rosbag(bag).read_all()


def test_bad_files_name_the_file(tmp_path):
    con = sqlite3.connect(tmp_path / "plain.db3")
    con.execute("CREATE TABLE x(a)")
    con.close()
    with pytest.raises(RecordingError, match=r"plain\.db3: not a ROS 2 bag: no readable topics"):
        read_events(tmp_path / "plain.db3")
    (tmp_path / "junk.db3").write_bytes(b"not sqlite at all" * 40)
    with pytest.raises(RecordingError, match=r"junk\.db3: not a ROS 2 bag.*not a database"):
        read_events(tmp_path / "junk.db3")
    image = write_bag(tmp_path / "i.db3", [], topics=(("/img", "sensor_msgs/msg/Image"),))
    with pytest.raises(RecordingError, match=r"not one topic of type event_camera_msgs/msg/"
                       r"EventPacket \(topics: /img \(sensor_msgs/msg/Image\)\)$"):  # fmt: skip
        read_events(image)
    text = write_bag(tmp_path / "s.db3", [])
    con = sqlite3.connect(text)
    con.execute("INSERT INTO messages VALUES (1, 1, 0, 'text')")
    con.commit()
    con.close()
    with pytest.raises(RecordingError, match=r"s\.db3: message 1: data is str, not a BLOB"):
        read_events(text)


@pytest.mark.parametrize(
    ("yaml_text", "match"),
    [
        ("rosbag2_bagfile_information:\n  storage_identifier: mcap\n"
         "  relative_file_paths: [a.mcap]\n", r"storage 'mcap': only sqlite3 bags are read"),
        ("rosbag2_bagfile_information:\n  storage_identifier: sqlite3\n"
         "  compression_format: zstd\n  compression_mode: file\n"
         "  relative_file_paths: [a.db3.zstd]\n", r"compressed bag \('zstd', mode 'file'\)"),
        ("just: text\n", r"metadata\.yaml: not a rosbag2 metadata\.yaml"),
    ],
)  # fmt: skip
def test_bag_directories_that_are_not_read(tmp_path, yaml_text, match):
    (tmp_path / "metadata.yaml").write_text(yaml_text)
    with pytest.raises(RecordingError, match=match):
        read_events(tmp_path)


def test_a_directory_without_metadata_is_no_recording(tmp_path):
    with pytest.raises(RecordingError, match="a directory that is no event recording"):
        detect_format(tmp_path)


# --------------------------------------------------------------------------- real bags
@pytest.mark.parametrize("name", REAL)
def test_real_bags_equal_the_replaced_reader(name):
    bag = ROS / name
    if not bag.is_dir():
        pytest.skip(f"{bag} absent (shared real data)")
    n, on, width, height, digest = REAL[name]
    for path in (bag, next(bag.glob("*.db3"))):
        with open_events(path, chunk_events=4096) as stream:
            assert (stream.format, stream.width, stream.height) == ("rosbag", width, height)
            assert stream.header["encoding"] == "evt3" and stream.header["time_base"] == 0
            chunks = list(stream)
        ev = np.concatenate(chunks)
        assert max(c.size for c in chunks) <= 4096 and ev.dtype == EVENTS_DTYPE
        assert (ev.size, int(ev["p"].sum())) == (n, on)
        assert hashlib.sha256(ev.tobytes()).hexdigest() == digest


# --------------------------------------------------------------------------- fuzz
def test_fuzz_mutated_bags(tmp_path):
    rng = np.random.default_rng(5)
    write_evt3(tmp_path / "a.raw", sample(rng, 24, 9_000, 64, 48), width=64, height=48)
    parts = split(payload_of(tmp_path / "a.raw"), 2, 3, rng)
    good = write_bag(tmp_path / "v.db3", [cdr_packet(p, 64, 48) for p in parts]).read_bytes()
    fuzz_decoder("rosbag", good, tmp_path / "fz.db3", open_rosbag, located=False)
