"""The one error type of recordings and event files."""


class RecordingError(ValueError):
    """A recording or event file is missing, incomplete or malformed (the message names the
    file, and the byte offset where one is known)."""
