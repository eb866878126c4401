"""One planner for every goal kind, with committed steps: what the walking loop and the service ask for.

- a stance goal goes to the :class:`~stepopt.planner.FootstepPlanner` (committed
  steps held fixed inside its NLP, warm replans);
- a hand goal goes to the :class:`~stepopt.wholebody.WholeBodyPlanner`, which
  plans from a start stance. With committed steps ``c_1 … c_k`` the remaining
  walk is planned from the stance they leave, ``(last committed sole of each
  side, or its start pose)``, its first step on the side opposite ``c_k``, and
  the plan returned is ``c_1 … c_k`` followed by the new steps (``committed = k``).
  The whole-body extras (final posture, predicted hand and CoM, base pose) are
  those of the new final stance.

``plan(scene, committed)`` has the signature of ``FootstepPlanner.plan``, so the
planner service and the in-process loop use it in its place.
"""

from __future__ import annotations

from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from stepopt.footsteps.step import Footstep, other_side
from stepopt.planner import FootstepPlanner, PlannerConfig, SolverCache
from stepopt.planner.plan import Plan
from stepopt.scene import HandGoal, Scene

if TYPE_CHECKING:
    from stepopt.wholebody import WholeBodyConfig, WholeBodyPlanner


def stance_after(scene: Scene, committed: list[Footstep]) -> Scene:
    """``scene`` started from the stance the ``committed`` steps leave, first step opposite the last one."""
    poses = {"left": scene.left, "right": scene.right}
    for s in committed:
        poses[s.side] = np.array([s.x, s.y, s.theta], dtype=float)
    first = other_side(committed[-1].side) if committed else scene.first
    return Scene(poses["left"], poses["right"], scene.goal, scene.obstacles, scene.foot, first)


class GoalPlanner:
    """Footstep planner for stance goals, whole-body planner for hand goals (built on first use).

    Args:
        config: Footstep planner parameters (stance goals).
        solvers: A footstep solver cache shared with other planners (as ``FootstepPlanner``).
        wholebody: Whole-body planner parameters (hand goals; default ``WholeBodyConfig()``).
    """

    def __init__(self, config: PlannerConfig | None = None, solvers: SolverCache | None = None,
                 wholebody: WholeBodyConfig | None = None) -> None:
        self.footsteps = FootstepPlanner(config, solvers)
        self.config = self.footsteps.config
        self._wb_config = wholebody
        self._wb: WholeBodyPlanner | None = None

    @property
    def wholebody(self) -> WholeBodyPlanner:
        """The whole-body planner (loaded on first use: it builds CasADi models)."""
        if self._wb is None:
            from stepopt.wholebody import WholeBodyConfig, WholeBodyPlanner

            self._wb = WholeBodyPlanner(self._wb_config or WholeBodyConfig())
        return self._wb

    def plan(self, scene: Scene, committed: list[Footstep] | None = None) -> Plan:
        """Plan ``scene`` keeping the ``committed`` steps (the first ``k`` of the plan).

        Raises:
            SceneError: the request is invalid for its planner.
            InfeasibleError: no verified plan reaches the goal.
        """
        committed = list(committed or [])
        if not isinstance(scene.goal, HandGoal):
            return self.footsteps.plan(scene, committed or None)
        plan = self.wholebody.plan(stance_after(scene, committed))
        if not committed:
            return plan
        return replace(plan, footsteps=tuple(committed) + tuple(plan.footsteps), committed=len(committed))
