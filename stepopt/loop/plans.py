"""Where the walking loop's plans come from: requests go out, typed plans come back (maybe later).

:class:`InProcessPlanner` plans each request at once in this process with a
:class:`~stepopt.planning.GoalPlanner` (footsteps for stance goals, whole body for hand
goals), so the plan applies in the cycle that asked for it. The planner service's client
(``services/controller.py``) is another :class:`PlanSource`: its plans arrive a few cycles
later, parsed from the wire into the same :class:`~stepopt.planner.plan.Plan`.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

from stepopt.errors import InfeasibleError, PlanningTimeout, SceneError
from stepopt.footsteps.step import Footstep
from stepopt.planner import PlannerConfig
from stepopt.planner.plan import Plan
from stepopt.planning import GoalPlanner
from stepopt.scene import Scene


@dataclass(frozen=True)
class PlanUpdate:
    """A plan, or the reason there is none, as received by the loop."""

    plan: Plan | None = None
    error: str | None = None


class PlanSource(Protocol):
    """Where plans come from."""

    def request(self, scene: Scene, committed: Sequence[Footstep]) -> None:
        """Ask for a plan of ``scene`` that keeps the ``committed`` steps (does not block on the answer)."""

    def poll(self) -> list[PlanUpdate]:
        """Plans and errors received since the last call, oldest first."""

    def wait(self, timeout: float) -> bool:
        """Block until an update can be polled or ``timeout`` [s] has passed; whether one can."""

    def close(self) -> None:
        """Release resources."""


class InProcessPlanner:
    """A :class:`GoalPlanner` in this process: each request is planned at once (warm when it can).

    Attributes:
        planner: The planner.
        solve_ms: Wall time of every request [ms].
    """

    def __init__(self, config: PlannerConfig | None = None, planner: GoalPlanner | None = None) -> None:
        self.planner = planner if planner is not None else GoalPlanner(config or PlannerConfig())
        self._queue: list[PlanUpdate] = []
        self._ready = threading.Event()
        self.solve_ms: list[float] = []

    def request(self, scene: Scene, committed: Sequence[Footstep]) -> None:
        t0 = time.perf_counter()
        try:
            plan = self.planner.plan(scene, list(committed))
        except (InfeasibleError, PlanningTimeout, SceneError) as exc:  # the loop keeps the plan it walks
            self._queue.append(PlanUpdate(error=str(exc)))
        else:
            self._queue.append(PlanUpdate(plan=plan))
        self.solve_ms.append(1e3 * (time.perf_counter() - t0))
        self._ready.set()

    def poll(self) -> list[PlanUpdate]:
        out, self._queue = self._queue, []
        self._ready.clear()
        return out

    def wait(self, timeout: float) -> bool:
        return bool(self._queue) or self._ready.wait(timeout)

    def close(self) -> None:
        pass
