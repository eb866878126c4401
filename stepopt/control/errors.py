"""Domain exceptions of the stack of tasks."""

from __future__ import annotations

from stepopt.errors import StepoptError


class ControlError(StepoptError):
    """A task, a stack or a controller is misconfigured; the message says what to change."""
