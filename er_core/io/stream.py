"""A stream of events read from a file in bounded chunks: what every format decoder returns.

Design notes. A decoder opens its file, reads the header (sensor geometry where the format
has it) and yields ``EVENTS_DTYPE`` chunks in time order, never the whole file at once, so a
recording larger than RAM is read with bounded memory. ``read_all`` concatenates for the
common case of a file that fits. Bad bytes raise :class:`~er_core.io.errors.RecordingError`
naming the file and the byte offset (:func:`format_error`).
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from er_core.events import EVENTS_DTYPE, validate_events
from er_core.io.errors import RecordingError

CHUNK_EVENTS = 1 << 20
"""Default events per chunk (16 MB of ``EVENTS_DTYPE``)."""


def format_error(path: str | Path, offset: int | None, what: str) -> RecordingError:
    """``RecordingError("<path>: byte <offset>: <what>")`` (the offset left out if None)."""
    where = f"{path}: byte {offset}: " if offset is not None else f"{path}: "
    return RecordingError(where + what)


class BadBytes(RecordingError):
    """Bad bytes ``offset`` bytes into a buffer (a FlatBuffer, a word stream, a message)
    whose place in the file only the caller knows: it re-raises ``what`` with
    :func:`format_error` and that place."""

    def __init__(self, offset: int, what: str):
        super().__init__(f"byte {offset}: {what}")
        self.offset, self.what = offset, what


@dataclass
class EventStream:
    """Events of one file, chunk by chunk.

    Attributes:
        path: the file.
        format: the decoder's name (``evt3``, ``evt2``, ``evt21``, ``dat``, ``npy``, ...).
        width, height: sensor geometry from the header [px] (None where the format has none).
        header: the header's key/value pairs (format-specific, e.g. ``% geometry``).
    """

    path: Path
    format: str
    width: int | None
    height: int | None
    header: dict[str, Any]
    chunks: Iterator[np.ndarray]  # (n,) EVENTS_DTYPE each, time order across chunks
    on_close: Callable[[], None] | None = field(default=None, repr=False)

    def __iter__(self) -> Iterator[np.ndarray]:
        return self.chunks

    def read_all(self) -> np.ndarray:
        """Every remaining event, concatenated (EVENTS_DTYPE); the stream is closed after."""
        try:
            parts = list(self.chunks)
        finally:
            self.close()
        return np.concatenate(parts) if parts else np.zeros(0, EVENTS_DTYPE)

    def close(self) -> None:
        if self.on_close is not None:
            self.on_close()
            self.on_close = None

    def __enter__(self) -> EventStream:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def checked_chunks(
    path: str | Path, chunks: Iterator[np.ndarray], width: int | None, height: int | None
) -> Iterator[np.ndarray]:
    """``chunks`` checked as they pass (``validate_events``, and time order from one chunk
    to the next), for formats whose bytes hold any values (NumPy, HDF5): a bad event is a
    ``RecordingError`` naming the file and the event's index, never a silent bad chunk."""
    done, last_t = 0, None
    for chunk in chunks:
        try:
            validate_events(chunk, width, height, name=f"{path}: events from {done}")
        except ValueError as exc:
            raise RecordingError(str(exc)) from None
        if chunk.size and last_t is not None and chunk["t"][0] < last_t:
            t = int(chunk["t"][0])
            raise RecordingError(f"{path}: event {done}: t={t} < previous t={last_t} [us]")
        if chunk.size:
            done, last_t = done + chunk.size, int(chunk["t"][-1])
        yield chunk


def rename_new(tmp: Path, path: Path) -> None:
    """Move ``tmp`` to ``path`` unless ``path`` exists (a hard link fails if it does)."""
    try:
        os.link(tmp, path)
    except FileExistsError:
        raise FileExistsError(f"{path}: appeared while writing; not overwritten") from None
    except OSError:  # no hard links on this file system
        if path.exists():
            raise FileExistsError(f"{path}: appeared while writing; not overwritten") from None
        os.rename(tmp, path)
