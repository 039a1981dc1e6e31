"""Errors of the recording package."""

from __future__ import annotations


class RecordingError(Exception):
    """A bag cannot be written, read, recovered or analysed; the message says which and why."""
