"""The grasp of a hand goal inside the closed loop: when to prepare, reach and follow the ball.

With ``n`` planned steps, lift-off ``t_lo`` and touch-down ``t_td`` of the last one
(both 0 without steps), every control cycle :meth:`GraspPhase.apply`:

- at ``t_lo`` ("before the last step") creates the :class:`~stepopt.control.grasp.GraspMotion`
  of the current plan: the posture task's reference starts moving to the planned joints;
- at ``t_td`` starts the reach: the gripper task (6D) follows the spline through the
  way-point, the waist the planned base orientation, the CoM the planned CoM;
- when the footsteps change after ``t_lo`` (a replan after the ball moved), gives the
  motion up: the gripper task is removed and a :class:`~stepopt.control.grasp.GraspRelease`
  brings the CoM, waist and posture references back to the walk's smoothly; it starts
  again with the new last step;
- when the target moves (the measured ball, :meth:`retarget`), moves the hand's end;
- :meth:`observe` feeds the hand-eye correction (measured versus model gripper).
"""

from __future__ import annotations

import numpy as np

from stepopt.control import WalkingController
from stepopt.control.grasp import GraspMotion, GraspParams, GraspRelease, PlannedPosture
from stepopt.planner.plan import Plan
from stepopt.robot import Robot
from stepopt.walking import WalkingSample
from stepopt.walking.schedule import Schedule


class GraspPhase:
    """Drives a :class:`GraspMotion` from the plans and the schedule (see the module docstring).

    Args:
        robot: The robot.
        side: Grasping hand.
        target: Initial target [m] (the measured ball centre).
        params: Reach timing and shape.
    """

    def __init__(self, robot: Robot, side: str, target: np.ndarray, params: GraspParams = GraspParams()) -> None:
        self.robot = robot
        self.side = side
        self.params = params
        self.target = np.asarray(target, dtype=float).reshape(3).copy()
        self.motion: GraspMotion | None = None
        self.release: GraspRelease | None = None
        self.restarts = 0
        self._plan_id: int | None = None
        self._planned: PlannedPosture | None = None
        self._steps: tuple | None = None

    def _planned_of(self, plan: Plan) -> PlannedPosture:
        if self._plan_id != id(plan) or self._planned is None:
            self._planned = PlannedPosture.from_plan(self.robot, plan, self.side)
            self._plan_id = id(plan)
        return self._planned

    def retarget(self, t: float, target: np.ndarray) -> None:
        """The target is now ``target`` [m] (seen at ``t`` [s])."""
        self.target = np.asarray(target, dtype=float).reshape(3).copy()
        if self.motion is not None:
            self.motion.retarget(t, self.target)

    def switch_side(self, side: str, sample: WalkingSample, controller: WalkingController) -> None:
        """Grasp with the ``side`` hand from now on (a motion of the other hand is given up)."""
        if side == self.side:
            return
        self.cancel(sample, controller)
        self.side = side
        self._plan_id = None

    def observe(self, measured: np.ndarray, controller: WalkingController, dt: float) -> None:
        """Hand-eye correction from the measured gripper position [m] and the controller's model."""
        if self.motion is None or not self.motion.started:
            return
        model = controller.gripper_pose(self.side).translation  # type: ignore[arg-type]
        controller.set_gripper_offset(self.side, self.motion.observe(measured, model, dt))  # type: ignore[arg-type]

    def cancel(self, sample: WalkingSample, controller: WalkingController) -> None:
        """Give the motion up at ``sample.t``: gripper task removed, a release back to the walking references."""
        m = self.motion
        if m is None:
            return
        controller.set_gripper_trajectory(self.side, None)  # type: ignore[arg-type]
        controller.set_gripper_offset(self.side, np.zeros(3))  # type: ignore[arg-type]
        waist = controller.waist_task.target.rotation if m.started else controller.waist_reference(sample)
        self.release = GraspRelease(m, sample.t, controller.q[7:], waist, controller.waist_reference(sample))
        controller.set_waist_trajectory(self.release.waist)
        self.motion = None
        self.restarts += 1

    def apply(
        self, sample: WalkingSample, schedule: Schedule, plan: Plan, controller: WalkingController
    ) -> WalkingSample:
        """Update the controller's grasp tasks for ``sample`` (at ``sample.t``); return the sample to track."""
        t = sample.t
        steps = tuple((f.side, f.x, f.y, f.theta) for f in schedule.steps)
        if self.motion is not None and steps != self._steps:
            self.cancel(sample, controller)
        if self.release is not None:
            if self.release.done(t):
                controller.set_waist_trajectory(None)
                controller.set_posture_reference(self.release.posture0)
                self.release = None
            else:
                controller.set_posture_reference(self.release.posture_reference(t))
                return self.release.blend(sample)
        t_lo = float(schedule.lift_off[-1]) if schedule.n else 0.0
        t_td = schedule.last_touch_down + self.params.start_delay
        if self.motion is None and t >= t_lo - 1e-9:
            self.motion = GraspMotion(
                self._planned_of(plan),
                self.target,
                t_td,
                min(t_lo, t_td),
                controller.posture_task.reference,
                self.params,
            )
            self._steps = steps
        m = self.motion
        if m is None:
            return sample
        if not m.started and t >= m.t0 - 1e-9:
            m.start(controller.gripper_pose(self.side), controller.waist_reference(sample))  # type: ignore[arg-type]
            controller.set_gripper_trajectory(self.side, m.hand)  # type: ignore[arg-type]
            controller.set_waist_trajectory(m.waist)
        elif m.started and controller.gripper_trajectory(self.side) is not m.hand:  # type: ignore[arg-type]
            controller.set_gripper_trajectory(self.side, m.hand)  # type: ignore[arg-type]  # retargeted
        controller.set_posture_reference(m.posture_reference(t))
        return m.blend(sample)

    @property
    def finished_at(self) -> float | None:
        """End of the reach [s], ``None`` before it is scheduled."""
        return None if self.motion is None else self.motion.finished_at
