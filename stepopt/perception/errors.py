"""Domain exceptions of the perception library."""

from __future__ import annotations

from stepopt.errors import StepoptError


class PerceptionError(StepoptError):
    """Perception cannot run as asked: a malformed image, camera model or parameter."""


class CalibrationError(PerceptionError):
    """Hand-eye calibration failed or its input is degenerate; the message says what to change."""
