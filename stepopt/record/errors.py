"""Errors of recording, reading, checking and replaying sessions."""

from __future__ import annotations

from stepopt.errors import StepoptError


class RecordingError(StepoptError):
    """A session cannot be written or read as asked; the message says what to change."""
