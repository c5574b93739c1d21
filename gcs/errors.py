"""The one exception of the gcs library: a command refused or timed out."""
from __future__ import annotations


class GcsError(RuntimeError):
    """A command was refused or timed out; the message says which, and why."""

    def __init__(self, message: str, result: int | None = None):
        super().__init__(message)
        self.result = result
