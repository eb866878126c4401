"""Domain exceptions of stepopt.

Every error says what to change. Command-line tools map them to exit codes:
:class:`SceneError` -> 2, :class:`InfeasibleError` -> 1.
"""

from __future__ import annotations


class StepoptError(Exception):
    """Base class of every stepopt error."""


class SceneError(StepoptError, ValueError):
    """A scene (or request) is malformed.

    Attributes:
        field: JSON path of the offending field, e.g. ``obstacles[2].radius``.
        message: What is wrong and what to change.
    """

    def __init__(self, field: str, message: str) -> None:
        super().__init__(f"{field}: {message}")
        self.field = field
        self.message = message

    def to_json(self) -> dict:
        """Return the error as ``{"error": {"code", "field", "message"}}``."""
        return {"error": {"code": "invalid_scene", "field": self.field, "message": self.message}}


class InfeasibleError(StepoptError):
    """The request is well formed but no verified plan satisfies it.

    Attributes:
        reason: Human-readable reason, e.g. ``goal stance overlaps hole obstacles[0]``.
    """

    def __init__(self, reason: str) -> None:
        super().__init__(reason)
        self.reason = reason

    def to_json(self) -> dict:
        """Return the error as ``{"error": {"code", "message"}}``."""
        return {"error": {"code": "infeasible", "message": self.reason}}


class PlanningTimeout(StepoptError):
    """The call's time budget ran out before a verified plan reached the goal.

    The caller keeps its previous plan (its steps not started are still valid).

    Attributes:
        budget_ms: The budget [ms].
        tried: What was tried, in order.
    """

    def __init__(self, budget_ms: float, tried: list[str]) -> None:
        super().__init__(
            f"no verified plan reaching the goal within the {budget_ms:.0f} ms budget "
            f"(tried: {', '.join(tried) or 'nothing'}); keep the previous plan or give a larger "
            "timeout_ms"
        )
        self.budget_ms = budget_ms
        self.tried = tried

    def to_json(self) -> dict:
        """Return the error as ``{"error": {"code": "timeout", "message"}}``."""
        return {"error": {"code": "timeout", "message": str(self)}}
