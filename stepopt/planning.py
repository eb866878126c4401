"""One planner for every goal kind, with committed steps: what the walking loop and the service ask for.

- a stance goal goes to the :class:`~stepopt.planner.FootstepPlanner` (committed
  steps held fixed inside its NLP, warm replans);
- a hand goal goes to the :class:`~stepopt.wholebody.WholeBodyPlanner`, which
  plans from a start stance. With committed steps ``c_1 … c_k`` the remaining
  walk is planned from the stance they leave, ``(last committed sole of each
  side, or its start pose)``, its first step on the side opposite ``c_k``, and
  the plan returned is ``c_1 … c_k`` followed by the new steps (``committed = k``). When
  ``c_1 … c_k`` are the previous plan's first steps, the whole-body planner starts warm from its
  remaining ones and keeps their count; a target moved ``WholeBodyConfig.restep_move`` or more
  since that plan searches the step count again (cold), as a walking robot should step after a far
  target rather than lean to it.
  The whole-body extras (final posture, predicted hand and CoM, base pose) are
  those of the new final stance.

Walking clearance of tall boxes (hand goals): the whole-body planner keeps the
*final* posture off boxes, but of the walk before it only the soles (2 cm off a
box's ground footprint). The hanging arms of the walking posture reach 0.39 m
to the side of the base, down to 0.54 m above the floor (PyBullet AABBs of the
hand and finger links at ``q0``); in single support the base is over the stance
sole, so a hand then sticks out up to ~0.32 m beyond that sole's outer edge,
and a walk that passes beside a table closer than that hits its edge with a
hand (the ball rolled off a table behind the robot, which walked backwards round
to it with its left sole 0.17 m from the table and fell; with the sole 0.27 m
off, the hand still touched the table while the base was over that sole). :class:`WalkClearance` therefore
plans hand goals with each box whose top is above ``min_height`` widened, for
the footprints only, into a :class:`~stepopt.geometry.obstacles.PolygonHole`
``distance`` larger on every side; the box itself stays for the posture. When
no plan keeps that clearance (a ball far in on a table, or on the floor next
to it) the plan is made without it, and so are the replans of that goal.

``plan(scene, committed)`` has the signature of ``FootstepPlanner.plan``, so the
planner service and the in-process loop use it in its place.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import TYPE_CHECKING

import numpy as np

from stepopt.errors import InfeasibleError
from stepopt.footsteps.step import Footstep, other_side
from stepopt.geometry.obstacles import Box, PolygonHole
from stepopt.planner import FootstepPlanner, PlannerConfig, SolverCache
from stepopt.planner.plan import Plan
from stepopt.scene import HandGoal, Scene

if TYPE_CHECKING:
    from stepopt.wholebody import WholeBodyConfig, WholeBodyPlanner, WholeBodySolverCache


def stance_after(scene: Scene, committed: list[Footstep]) -> Scene:
    """``scene`` started from the stance the ``committed`` steps leave, first step opposite the last one."""
    poses = {"left": scene.left, "right": scene.right}
    for s in committed:
        poses[s.side] = np.array([s.x, s.y, s.theta], dtype=float)
    first = other_side(committed[-1].side) if committed else scene.first
    return Scene(poses["left"], poses["right"], scene.goal, scene.obstacles, scene.foot, first)


@dataclass(frozen=True)
class WalkClearance:
    """Footprints of hand-goal plans keep the walking arms off tall boxes (see the module docstring).

    Attributes:
        enabled: Widen the tall boxes for the footprints.
        distance: Widening of a box's ground rectangle on every side [m] (the footstep
            planner's obstacle margin comes on top of it).
        min_height: Only boxes whose top is above this are widened [m] (the hanging hands'
            lowest point is 0.54 m above the floor).
    """

    enabled: bool = True
    distance: float = 0.33
    min_height: float = 0.5


def keep_out(box: Box, distance: float) -> PolygonHole:
    """``box``'s ground rectangle widened by ``distance`` [m] on every side (corners kept square)."""
    widened = Box(box.x, box.y, box.z, box.sx + 2.0 * distance, box.sy + 2.0 * distance, box.sz, box.yaw)
    return PolygonHole(tuple((float(x), float(y)) for x, y in widened.corners()))


def with_walk_clearance(scene: Scene, params: WalkClearance) -> Scene:
    """``scene`` with a keep-out :func:`keep_out` added for every box taller than ``params.min_height``."""
    extra = tuple(
        keep_out(o, params.distance) for o in scene.obstacles if isinstance(o, Box) and o.top > params.min_height
    )
    return scene.with_obstacles(scene.obstacles + extra) if extra else scene


class GoalPlanner:
    """Footstep planner for stance goals, whole-body planner for hand goals (built on first use).

    Args:
        config: Footstep planner parameters (stance goals).
        solvers: A footstep solver cache shared with other planners (as ``FootstepPlanner``).
        wholebody: Whole-body planner parameters (hand goals; default ``WholeBodyConfig()``).
        clearance: Walking clearance of tall boxes (hand goals).
        wholebody_solvers: A whole-body solver cache shared with other planners (its
            config is used when ``wholebody`` is not given).
    """

    def __init__(
        self,
        config: PlannerConfig | None = None,
        solvers: SolverCache | None = None,
        wholebody: WholeBodyConfig | None = None,
        clearance: WalkClearance = WalkClearance(),
        wholebody_solvers: WholeBodySolverCache | None = None,
    ) -> None:
        self.footsteps = FootstepPlanner(config, solvers)
        self.config = self.footsteps.config
        self.clearance = clearance
        self.clearance_dropped = 0  # hand-goal plans made without the walking clearance
        self._dropped_for: tuple | None = None  # (goal, obstacles) of the last plan made without it
        self._wb_config = wholebody
        self._wb_solvers = wholebody_solvers
        self._wb: WholeBodyPlanner | None = None

    @property
    def wholebody(self) -> WholeBodyPlanner:
        """The whole-body planner (loaded on first use: it builds CasADi models)."""
        if self._wb is None:
            from stepopt.wholebody import WholeBodyConfig, WholeBodyPlanner

            config = self._wb_config or (self._wb_solvers.config if self._wb_solvers is not None else WholeBodyConfig())
            self._wb = WholeBodyPlanner(config, solvers=self._wb_solvers)
        return self._wb

    def plan(self, scene: Scene, committed: list[Footstep] | None = None, timeout_ms: float | None = None) -> Plan:
        """Plan ``scene`` keeping the ``committed`` steps (the first ``k`` of the plan).

        ``timeout_ms`` is the planner's budget (default: its config's, warm or cold); a hand goal's plan with
        the walk clearance and its retry without it have one each.

        Raises:
            SceneError: the request is invalid for its planner.
            InfeasibleError: no verified plan reaches the goal.
            PlanningTimeout: the budget ran out before a verified plan reached the goal.
        """
        committed = list(committed or [])
        if not isinstance(scene.goal, HandGoal):
            return self.footsteps.plan(scene, committed or None, timeout_ms=timeout_ms)
        start = stance_after(scene, committed)
        w = self.wholebody.warm_start
        if (
            committed
            and w is not None
            and np.linalg.norm(np.asarray(scene.goal.point) - w.target) >= self.wholebody.config.restep_move
        ):
            self.wholebody.reset()  # a far move while walking: the step count is searched again (cold)
        key = (scene.goal, scene.obstacles)
        # A replan of a goal that had no plan with the clearance skips that attempt (~2.5 s):
        # it would arrive after the steps it plans have started.
        use = self.clearance.enabled and key != self._dropped_for
        wide = with_walk_clearance(start, self.clearance) if use else start
        try:
            plan = self.wholebody.plan(wide, timeout_ms=timeout_ms)
        except InfeasibleError:
            if wide is start:
                raise
            self.clearance_dropped += 1
            self._dropped_for = key
            plan = self.wholebody.plan(start, timeout_ms=timeout_ms)
        if not committed:
            return plan
        return plan.with_committed(tuple(committed))
