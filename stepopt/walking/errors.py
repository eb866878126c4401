"""Domain exceptions of the walking pattern generator."""

from __future__ import annotations

from stepopt.errors import StepoptError


class WalkingError(StepoptError, ValueError):
    """Footprints, a stance or gait parameters cannot be walked as given.

    The message names the offending step or parameter and what to change.
    """


class CommittedStepError(WalkingError):
    """An update tried to change a step that has already started (lifted off).

    Attributes:
        index: Index of the offending step in the walk (0 = first step taken).
    """

    def __init__(self, index: int, message: str) -> None:
        super().__init__(message)
        self.index = index
