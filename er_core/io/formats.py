"""Event files of any supported format: ``open_events``, ``read_events``, ``write_events``.

Design notes. A format is a row of :data:`FORMATS`: its extensions, a magic test on the
file's first bytes, a streaming opener returning an :class:`~er_core.io.stream.EventStream`
and, where we write it, a writer. ``open_events`` trusts the bytes before the name: the
magic of every format is tried first (a ``.raw`` holding DAT bytes is read as DAT, and says
so), the extension only decides between formats without a magic (text); a directory is
recognised by its contents (a ROS 2 bag by its ``metadata.yaml``). Every reader
streams in bounded chunks; NumPy files are memory-mapped and HDF5 datasets read by slices.
"""

from __future__ import annotations

import tokenize
import warnings
from collections.abc import Callable
from dataclasses import dataclass
from functools import partial
from pathlib import Path
from typing import Any

import numpy as np

from er_core.events import EVENTS_DTYPE, validate_events
from er_core.io import aedat, dat, evt, rosbag, text
from er_core.io.errors import RecordingError
from er_core.io.stream import CHUNK_EVENTS, EventStream, checked_chunks, format_error, rename_new

NPY_MAGIC = b"\x93NUMPY"
# what np.load raises on a corrupted header (it parses the header as a Python literal)
NPY_ERRORS = (ValueError, TypeError, EOFError, OSError, OverflowError, SyntaxError,
              tokenize.TokenError)  # fmt: skip
HDF5_MAGIC = b"\x89HDF\r\n\x1a\n"
H5_HINT = "reading/writing .h5 events needs h5py: pip install 'eventradar[h5]'"
# what h5py raises on a corrupted file (it maps libhdf5's errors onto builtin types)
H5_ERRORS = (OSError, KeyError, RuntimeError, ValueError, TypeError, IndexError, AttributeError)
ECF_HINT = (
    "Metavision's compressed HDF5 (/CD/events, ECF codec) needs the ECF filter plugin "
    "(Prophesee's hdf5_ecf, on HDF5_PLUGIN_PATH); it is not loadable here"
)


@dataclass(frozen=True)
class EventFormat:
    """One file format: how to recognise, stream and (optionally) write it."""

    name: str
    extensions: tuple[str, ...]
    magic: Callable[[Path, bytes], bool]  # (path, its first 4096 bytes) -> is this format
    open: Callable[..., EventStream]  # (path, *, chunk_events) -> EventStream
    write: Callable[..., None] | None = None  # (path, events, *, width, height) -> None
    # (path) -> all events at once, where that is faster than concatenating the chunks
    read: Callable[[Path], np.ndarray] | None = None


# --------------------------------------------------------------------------- npy
def _npy_magic(head: bytes) -> bool:
    return head.startswith(NPY_MAGIC)


def open_npy(path: str | Path, *, chunk_events: int = CHUNK_EVENTS) -> EventStream:
    """A ``.npy`` of ``EVENTS_DTYPE``, memory-mapped and yielded in chunks."""
    path = Path(path)
    try:
        with warnings.catch_warnings():  # a corrupted header's "\s" is no user's concern
            warnings.simplefilter("ignore", DeprecationWarning)
            warnings.simplefilter("ignore", SyntaxWarning)
            arr = np.load(path, mmap_mode="r", allow_pickle=False)
    except NPY_ERRORS as exc:
        raise format_error(path, None, f"not a readable .npy event file ({exc!r})") from exc
    if arr.dtype != EVENTS_DTYPE or arr.ndim != 1:
        raise format_error(path, None, f"holds {arr.dtype} {arr.shape}, not EVENTS_DTYPE (n,)")

    def chunks():
        for i in range(0, arr.shape[0], chunk_events):
            yield np.array(arr[i : i + chunk_events])

    return EventStream(path, "npy", None, None, {}, checked_chunks(path, chunks(), None, None))


def read_npy(path: Path) -> np.ndarray:
    """The whole ``.npy`` in one read (``read_events`` opened it first: header checked)."""
    return np.load(path, allow_pickle=False)


def write_npy(path: str | Path, events: np.ndarray, **_: Any) -> None:
    _atomic(path, lambda tmp: np.save(tmp, np.ascontiguousarray(events, EVENTS_DTYPE)))


# --------------------------------------------------------------------------- hdf5
def _h5_magic(head: bytes) -> bool:
    return head.startswith(HDF5_MAGIC)


def _h5py():
    try:
        import h5py
    except ImportError as exc:
        raise ImportError(H5_HINT) from exc
    return h5py


def open_h5(path: str | Path, *, chunk_events: int = CHUNK_EVENTS) -> EventStream:
    """The plain ``/events/{t,x,y,p}`` layout, read by slices; Metavision's ``/CD/events``
    where its codec plugin loads (a clear error naming the plugin where not)."""
    path = Path(path)
    h5py = _h5py()
    try:
        f = h5py.File(path, "r")
    except H5_ERRORS as exc:
        raise format_error(path, None, f"not a readable HDF5 file ({exc!r})") from exc
    try:
        n, read = _h5_layout(f, path)
        width, height = (_h5_size(f.attrs.get(k), k, path) for k in ("width", "height"))
        header = {k: f.attrs[k] for k in f.attrs}
    except BaseException as exc:
        f.close()
        if isinstance(exc, H5_ERRORS) and not isinstance(exc, RecordingError):
            raise format_error(path, None, f"corrupted HDF5 file ({exc!r})") from exc
        raise

    def chunks():
        for i in range(0, n, chunk_events):
            try:
                chunk = read(i, min(n, i + chunk_events))
            except RecordingError:
                raise
            except H5_ERRORS as exc:
                raise format_error(path, None, f"events {i}..: unreadable ({exc!r})") from exc
            yield chunk

    events = checked_chunks(path, chunks(), width, height)
    return EventStream(path, "h5", width, height, header, events, on_close=f.close)


def _h5_layout(f, path: Path) -> tuple[int, Callable[[int, int], np.ndarray]]:
    """(number of events, read(i, j) -> EVENTS_DTYPE) of an open HDF5 event file."""
    if "events" in f and all(k in f["events"] for k in EVENTS_DTYPE.names):
        g = f["events"]
        sizes = {g[k].shape[0] for k in EVENTS_DTYPE.names}
        if len(sizes) != 1:
            raise format_error(path, None, f"/events datasets differ in length: {sizes}")

        def read(i, j):
            out = np.empty(j - i, EVENTS_DTYPE)
            for k in EVENTS_DTYPE.names:
                out[k] = g[k][i:j]
            return out

        return sizes.pop(), read
    if "CD" in f and "events" in f["CD"]:
        d = f["CD"]["events"]

        def read(i, j):
            try:
                rec = d[i:j]
            except OSError as exc:
                raise format_error(path, None, f"{ECF_HINT} ({exc})") from exc
            out = np.empty(j - i, EVENTS_DTYPE)
            out["t"], out["x"], out["y"] = rec["t"], rec["x"], rec["y"]
            out["p"] = rec["p"] > 0
            return out

        return d.shape[0], read
    raise format_error(path, None, "no /events/{t,x,y,p} and no /CD/events dataset")


def _h5_size(value: Any, key: str, path: Path) -> int | None:
    if value is None:
        return None
    if np.ndim(value) != 0 or not 0 < int(value) <= 1 << 16:
        raise format_error(path, None, f"attribute {key}={value!r} is not a size in px")
    return int(value)


def write_h5(
    path: str | Path, events: np.ndarray, *, width: int | None = None, height: int | None = None
) -> None:
    h5py = _h5py()

    def write(tmp: Path) -> None:
        with h5py.File(tmp, "w") as f:
            g = f.create_group("events")
            for k in EVENTS_DTYPE.names:
                g.create_dataset(k, data=events[k], chunks=True)
            if width is not None and height is not None:
                f.attrs["width"], f.attrs["height"] = int(width), int(height)

    _atomic(path, write, suffix=".h5")


# --------------------------------------------------------------------------- registry
def _atomic(path: str | Path, write: Callable[[Path], None], suffix: str = ".npy") -> None:
    """``write(tmp)`` beside ``path``, then move it there; refuses to overwrite."""
    path = Path(path)
    if path.exists():
        raise FileExistsError(f"{path}: exists (event files are never overwritten)")
    tmp = path.with_name(f".{path.name}.partial{suffix}")
    try:
        write(tmp)
        rename_new(tmp, path)
    finally:
        tmp.unlink(missing_ok=True)


def _evt_magic(name: str, path: Path, _head: bytes) -> bool:
    return evt.sniff(path) == name


def _by_head(test: Callable[[bytes], bool]) -> Callable[[Path, bytes], bool]:
    return lambda _path, head: test(head)


FORMATS: dict[str, EventFormat] = {
    **{
        name: EventFormat(name, (".raw",), partial(_evt_magic, name), evt.open_evt, writer,
                          evt.read_evt)
        for name, writer in (("evt3", evt.write_evt3), ("evt2", evt.write_evt2), ("evt21", None))
    },
    "dat": EventFormat("dat", (".dat",), lambda path, _head: dat.sniff(path), dat.open_dat,
                       dat.write_dat),
    "aedat4": EventFormat("aedat4", (".aedat4",), lambda path, _head: aedat.sniff(path),
                          aedat.open_aedat),
    "rosbag": EventFormat("rosbag", (".db3",), lambda path, _head: rosbag.sniff(path),
                          rosbag.open_rosbag),
    "npy": EventFormat("npy", (".npy",), _by_head(_npy_magic), open_npy, write_npy, read_npy),
    "h5": EventFormat("h5", (".h5", ".hdf5"), _by_head(_h5_magic), open_h5, write_h5),
    "text": EventFormat("text", (".csv", ".txt"), lambda _path, _head: False, text.open_text,
                        lambda path, events, **_: text.write_text(path, events)),
}  # fmt: skip
"""Event file formats by name (decoders of further formats register here)."""


def detect_format(path: str | Path) -> str:
    """The format of a file (or of a directory such as a ROS 2 bag): by its first bytes,
    then by its extension."""
    path = Path(path)
    is_dir = path.is_dir()
    head = b""
    try:
        if not is_dir:
            with open(path, "rb") as f:
                head = f.read(4096)
    except OSError as exc:
        raise RecordingError(f"{path}: cannot read ({exc.strerror})") from exc
    for name, fmt in FORMATS.items():
        if fmt.magic(path, head):
            return name
    if is_dir:
        raise format_error(path, None, "a directory that is no event recording of a known format")
    for name, fmt in FORMATS.items():
        if path.suffix.lower() in fmt.extensions:
            return name
    known = ", ".join(sorted({e for f in FORMATS.values() for e in f.extensions}))
    raise format_error(path, 0, f"not an event file of a known format (extensions: {known})")


def open_events(
    path: str | Path, *, format: str | None = None, chunk_events: int = CHUNK_EVENTS
) -> EventStream:
    """Stream an event file of any supported format (``format`` None: detected)."""
    name = format or detect_format(path)
    if name not in FORMATS:
        raise ValueError(f"unknown event format {name!r} (valid: {', '.join(FORMATS)})")
    return FORMATS[name].open(Path(path), chunk_events=chunk_events)


def read_events(path: str | Path, *, format: str | None = None) -> np.ndarray:
    """Every event of a file (``EVENTS_DTYPE``), validated against the header's geometry."""
    name = format or detect_format(path)
    with open_events(path, format=name) as stream:
        width, height = stream.width, stream.height
        read = FORMATS[name].read
        events = read(Path(path)) if read is not None else stream.read_all()
    try:
        return validate_events(events, width, height, name=str(path))
    except (TypeError, ValueError) as exc:
        raise RecordingError(str(exc)) from exc


def write_events(
    path: str | Path,
    events: np.ndarray,
    format: str | None = None,
    *,
    width: int | None = None,
    height: int | None = None,
) -> Path:
    """Write ``events`` (EVENTS_DTYPE) as ``format`` (None: from the extension); formats with
    a geometry header need ``width`` and ``height``. Never overwrites."""
    path = Path(path)
    if format is None:
        matches = [n for n, f in FORMATS.items() if path.suffix.lower() in f.extensions]
        if not matches:
            raise ValueError(f"{path}: no event format writes {path.suffix!r}; pass format=")
        format = matches[0]
    fmt = FORMATS.get(format)
    if fmt is None or fmt.write is None:
        writable = [n for n, f in FORMATS.items() if f.write is not None]
        raise ValueError(f"format={format!r} cannot be written (writable: {', '.join(writable)})")
    events = validate_events(np.asarray(events), width, height, name=str(path))
    fmt.write(path, events, width=width, height=height)
    return path
