"""Recordings and event files: ``read_recording`` / ``write_recording`` (format in API.md),
``open_events`` / ``read_events`` / ``write_events`` for event files of any supported format."""

from er_core.io.errors import RecordingError
from er_core.io.formats import FORMATS, detect_format, open_events, read_events, write_events
from er_core.io.labels import LABELS_DTYPE, empty_labels
from er_core.io.recording import (
    POSE_Q_DTYPE,
    POSE_YP_DTYPE,
    Recording,
    RecordingWriter,
    parse_duration_us,
    read_meta,
    read_recording,
    write_recording,
)
from er_core.io.stream import EventStream

__all__ = [
    "FORMATS",
    "LABELS_DTYPE",
    "POSE_Q_DTYPE",
    "POSE_YP_DTYPE",
    "EventStream",
    "Recording",
    "RecordingError",
    "RecordingWriter",
    "detect_format",
    "empty_labels",
    "open_events",
    "parse_duration_us",
    "read_events",
    "read_meta",
    "read_recording",
    "write_events",
    "write_recording",
]
