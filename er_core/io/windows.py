"""Consecutive time windows of an event file, read with bounded memory.

Design notes. A replay steps through a recording one decision window at a time, and a field
session's file can be larger than RAM, so :class:`EventWindows` pulls the decoder's chunks
(:class:`~er_core.io.stream.EventStream`) only as far as the window being asked for and
keeps at most one chunk beyond it. Windows are half-open, ``[t0_us, t1_us)``, and must be
asked for in increasing time; events before the first window are skipped. Every chunk is
checked as it passes (:func:`~er_core.io.stream.checked_chunks`: EVENTS_DTYPE, time order
across chunk borders, coordinates on the sensor); a bad one raises
:class:`~er_core.io.errors.RecordingError` naming the file.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from er_core.events import EVENTS_DTYPE
from er_core.io.formats import open_events
from er_core.io.stream import EventStream, checked_chunks


class EventWindows:
    """The events of one file, window by window.

    Args:
        path: an event file of any format :func:`~er_core.io.open_events` reads.
        width, height: the sensor the events must lie on [px] (None: not checked).
        opener: how to open the file (default :func:`~er_core.io.open_events`).
    """

    def __init__(
        self,
        path,
        width: int | None = None,
        height: int | None = None,
        *,
        opener: Callable[..., EventStream] = open_events,
    ) -> None:
        self.path, self.width, self.height = path, width, height
        self._opener = opener
        self._stream: EventStream | None = None
        self.restart()

    def restart(self) -> None:
        """Back to the file's first event (re-opens the file)."""
        self.close()
        self._stream = self._opener(self.path)
        # the sensor's geometry and the time order across chunks, checked as chunks pass
        self._chunks = checked_chunks(self.path, iter(self._stream), self.width, self.height)
        self._pending = np.zeros(0, EVENTS_DTYPE)  # read, not yet handed out
        self._exhausted = False
        self._t_us: int | None = None  # the end of the last window asked for

    @property
    def exhausted(self) -> bool:
        """Every event of the file has been handed out."""
        return self._exhausted and self._pending.size == 0

    def first_time_us(self) -> int | None:
        """The file's first event time [us] (None for a file without events); reads
        ahead one chunk without handing anything out."""
        self._fill(None)
        return int(self._pending["t"][0]) if self._pending.size else None

    def take(self, t0_us: int, t1_us: int) -> np.ndarray:
        """The events with ``t0_us <= t < t1_us`` (EVENTS_DTYPE, time-sorted)."""
        if t1_us < t0_us:
            raise ValueError(f"window [{t0_us}, {t1_us}) ends before it starts")
        if self._t_us is not None and t0_us < self._t_us:
            raise ValueError(
                f"{self.path}: window [{t0_us}, {t1_us}) starts before the previous one "
                f"ended ({self._t_us} us); windows go forward (restart() to rewind)"
            )
        self._t_us = t1_us
        self._fill(t1_us)
        p = self._pending
        i0, i1 = np.searchsorted(p["t"], [t0_us, t1_us], side="left")
        out = p[i0:i1].copy()
        self._pending = p[i1:]
        return out

    def _fill(self, t1_us: int | None) -> None:
        """Read chunks until one event at or after ``t1_us`` is pending (or one event at
        all, for None) or the file ends."""
        while not self._exhausted and (
            self._pending.size == 0 or (t1_us is not None and int(self._pending["t"][-1]) < t1_us)
        ):
            chunk = next(self._chunks, None)
            if chunk is None:
                self._exhausted = True
                self.close()
                break
            self._pending = np.concatenate([self._pending, chunk])

    def close(self) -> None:
        if self._stream is not None:
            self._stream.close()
            self._stream = None
