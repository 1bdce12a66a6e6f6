"""Recordings and event files: ``read_recording`` / ``write_recording`` (format in API.md)."""

from er_core.io.labels import LABELS_DTYPE, empty_labels
from er_core.io.recording import (
    POSE_Q_DTYPE,
    POSE_YP_DTYPE,
    Recording,
    RecordingError,
    RecordingWriter,
    parse_duration_us,
    read_meta,
    read_recording,
    write_recording,
)

__all__ = [
    "LABELS_DTYPE",
    "POSE_Q_DTYPE",
    "POSE_YP_DTYPE",
    "Recording",
    "RecordingError",
    "RecordingWriter",
    "empty_labels",
    "parse_duration_us",
    "read_meta",
    "read_recording",
    "write_recording",
]
