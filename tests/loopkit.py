"""What the closed-loop tests share: :class:`CountingPlanner`, the real in-process planner counting its requests."""

from __future__ import annotations

from collections.abc import Sequence

from stepopt.footsteps.step import Footstep
from stepopt.loop import InProcessPlanner
from stepopt.scene import Scene


class CountingPlanner(InProcessPlanner):
    """The real in-process planner (default configuration), counting the requests."""

    def __init__(self) -> None:
        super().__init__()
        self.requests = 0

    def request(self, scene: Scene, committed: Sequence[Footstep]) -> None:
        """Count the request, then plan it as :class:`InProcessPlanner` does."""
        self.requests += 1
        super().request(scene, committed)
