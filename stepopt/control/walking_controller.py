"""Walking controller: pattern-generator samples in, joint commands out, every control cycle.

The stack, from the highest priority down (joint limits above everything)::

    1  support sole, 6D       (FrameTask)
    2  swing sole, 6D         (FrameTask)
    3  CoM, 3D or xy          (ComTask)
    4  waist orientation      (OrientationTask on the root link: upright, mean feet yaw)
    5  grippers (optional)    (FrameTask or PositionTask following a WaypointTrajectory)
                              (the waist may follow a trajectory too, e.g. bending for a grasp)
    6  gaze (optional)        (GazeTask, a head camera toward a point)
    7  posture                (PostureTask toward the reference posture)

Timing. :meth:`WalkingController.step` is given the sample for the instant
``t + dt`` at which its command is applied (what ``PatternGenerator.step()``
returns) and the configuration ``q`` reached at ``t``. Each reference is
moved back along its velocity to ``t`` (``s*(t) ≈ s*(t+dt) - dt ṡ*``), so the
task law ``J q̇ = ṡ* - K e`` is evaluated consistently at ``t``, then
``q ← q ⊕ q̇ dt`` (kinematic integration at the control rate). With ``K dt =
1`` this is a dead-beat Gauss-Newton step onto the sample.

Support side: the sole named by the sample's phase in single support; in
double support the side of the last single support is kept (left before the
first step). Both soles are tracked in every phase; the order only matters
if they conflict.
"""

from __future__ import annotations

import math
import time
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from stepopt.control.config import WalkingControllerConfig
from stepopt.control.errors import ControlError
from stepopt.control.spline import WaypointTrajectory
from stepopt.control.stack import LevelReport, StackOfTasks
from stepopt.control.tasks import ComTask, FrameTask, GazeTask, OrientationTask, PositionTask, PostureTask
from stepopt.footsteps.step import Side, other_side
from stepopt.geometry.se2 import mean_angle
from stepopt.robot import Robot

if TYPE_CHECKING:
    from stepopt.walking import WalkingSample

PRIORITY_SUPPORT, PRIORITY_SWING, PRIORITY_COM, PRIORITY_WAIST = 1, 2, 3, 4
PRIORITY_GRIPPER, PRIORITY_GAZE, PRIORITY_POSTURE = 5, 6, 7


def _yaw_rotation(yaw: float) -> np.ndarray:
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _back(pose: np.ndarray, velocity: np.ndarray, yaw: float, yaw_rate: float, dt: float) -> pin.SE3:
    """Sole pose ``dt`` earlier along its velocity: ``p - dt ṗ``, yaw ``θ - dt θ̇``."""
    return pin.SE3(_yaw_rotation(yaw - dt * yaw_rate), pose[:3, 3] - dt * velocity)


class WalkingController:
    """Stack of tasks that follows a :class:`~stepopt.walking.PatternGenerator`.

    Example (the simulation loop, every ``dt``)::

        ctrl = WalkingController(robot)
        q = ctrl.settle(pg.sample())                  # start consistent with the first sample
        while not pg.finished:
            q = ctrl.step(pg.step())                  # (nq,) configuration for the next cycle
            joints = q[7:]                            # position targets, order robot.joint_names

    Attributes:
        q: Configuration reached by the last command (nq,).
        qd: Velocity of the last cycle (nv,).
        reports: Level diagnostics of the last cycle.
        cycle_time: Wall time of the last :meth:`step` [s].
    """

    def __init__(
        self, robot: Robot, config: WalkingControllerConfig = WalkingControllerConfig(), q: np.ndarray | None = None
    ) -> None:
        """Args:
        robot: The loaded robot (its model, frames and reference posture).
        config: Gains, solver numerics, CoM axes, camera.
        q: Initial configuration (default: ``robot.q0``).
        """
        self.robot = robot
        self.config = config
        model = robot.model
        g = config.gains
        names = robot.config
        self.stack = StackOfTasks(model, config.solver)
        self.feet = {
            "left": FrameTask(model, names.left_sole, g.support_foot, name="left_sole"),
            "right": FrameTask(model, names.right_sole, g.support_foot, name="right_sole"),
        }
        self.com_task = ComTask(g.com, axes=config.com_axes)
        self.waist_task = OrientationTask(model, names.root_link, g.waist, name="waist")
        self.posture_task = PostureTask(model, robot.q0_joints, g.posture)
        camera = names.left_camera if config.gaze_camera == "left" else names.right_camera
        has_neck = model.existFrame(camera) and all(model.existJointName(j) for j in config.gaze_joints)
        self.gaze_task: GazeTask | None = (
            GazeTask(model, camera, g.gaze, joints=config.gaze_joints or None) if has_neck else None
        )  # a robot without this camera or neck does not gaze
        grip_cls = FrameTask if config.gripper_orientation else PositionTask
        self.gripper_tasks = {
            "left": grip_cls(model, names.left_gripper, g.gripper, name="left_gripper"),
            "right": grip_cls(model, names.right_gripper, g.gripper, name="right_gripper"),
        }
        self._gripper_traj: dict[str, WaypointTrajectory | None] = {"left": None, "right": None}
        self._waist_traj: WaypointTrajectory | None = None
        self._gripper_offset: dict[str, np.ndarray] = {"left": np.zeros(3), "right": np.zeros(3)}
        self.stack.add(self.com_task, PRIORITY_COM)
        self.stack.add(self.waist_task, PRIORITY_WAIST)
        self.stack.add(self.posture_task, PRIORITY_POSTURE)
        self.support: Side = "left"
        self._set_support("left")
        self.q = (robot.q0 if q is None else np.asarray(q, dtype=float)).copy()
        if self.q.shape != (model.nq,):
            raise ControlError(f"WalkingController: q has shape {self.q.shape}, the model needs ({model.nq},)")
        self.qd = np.zeros(model.nv)
        self._fk_data = model.createData()  # for gripper_pose only
        self.reports: tuple[LevelReport, ...] = ()
        self.cycle_time = 0.0

    # --- optional tasks ----------------------------------------------------------
    def set_gripper_trajectory(self, side: Side, trajectory: WaypointTrajectory | None) -> None:
        """Follow ``trajectory`` (times on the sample clock ``sample.t``) with the ``side`` gripper; ``None`` drops
        the task."""
        task = self.gripper_tasks[side]
        self._gripper_traj[side] = trajectory
        if trajectory is None:
            self.stack.remove(task)
        else:
            self.stack.add(task, PRIORITY_GRIPPER)

    def set_gripper_offset(self, side: Side, offset: np.ndarray) -> None:
        """Shift the ``side`` gripper's target position by ``offset`` (3,) [m, world] (e.g. a hand-eye correction)."""
        self._gripper_offset[side] = np.asarray(offset, dtype=float).reshape(3).copy()

    def gripper_trajectory(self, side: Side) -> WaypointTrajectory | None:
        """The trajectory the ``side`` gripper follows (``None``: no gripper task)."""
        return self._gripper_traj[side]

    def set_waist_trajectory(self, trajectory: WaypointTrajectory | None) -> None:
        """Waist orientation from ``trajectory`` (its rotation; sample clock) instead of upright with the feet.

        ``None`` returns to the walking reference (upright, heading the mean sole yaw).
        """
        self._waist_traj = trajectory

    def waist_reference(self, sample: WalkingSample) -> np.ndarray:
        """Waist orientation reference (3, 3) of the walk at ``sample`` (upright, mean sole yaw)."""
        return _yaw_rotation(mean_angle(sample.right.yaw, sample.left.yaw))

    def set_gaze_target(self, point: np.ndarray | None) -> None:
        """Look at ``point`` (3,) [m, world] with the head camera; ``None`` drops the task.

        A no-op on a robot without the configured camera frame and neck joints (``gaze_task`` is ``None``).
        """
        if self.gaze_task is None:
            return
        if point is None:
            self.stack.remove(self.gaze_task)
        else:
            self.gaze_task.set_target(point)
            self.stack.add(self.gaze_task, PRIORITY_GAZE)

    def set_posture_reference(self, joints: np.ndarray) -> None:
        """Reference of the posture task (nq - 7,) [rad], e.g. a posture preparing a grasp."""
        self.posture_task.set_target(joints)

    def gripper_pose(self, side: Side, q: np.ndarray | None = None) -> pin.SE3:
        """Placement of the ``side`` gripper at ``q`` (default: the current configuration)."""
        frame = self.gripper_tasks[side].frame_id
        data = self._fk_data
        pin.forwardKinematics(self.robot.model, data, self.q if q is None else q)
        return pin.updateFramePlacement(self.robot.model, data, frame).copy()

    # --- control cycle ---------------------------------------------------------------
    def _set_support(self, side: Side) -> None:
        swing = other_side(side)
        self.support = side
        self.feet[side].gain = self.config.gains.support_foot
        self.feet[swing].gain = self.config.gains.swing_foot
        self.stack.add(self.feet[side], PRIORITY_SUPPORT)
        self.stack.add(self.feet[swing], PRIORITY_SWING)

    def _set_targets(self, sample: WalkingSample, lead: float) -> None:
        """Targets from a :class:`~stepopt.walking.WalkingSample`, moved back by ``lead`` [s]."""
        for side in ("left", "right"):
            f = sample.left if side == "left" else sample.right
            twist = np.array([*f.velocity, 0.0, 0.0, f.yaw_rate])
            self.feet[side].set_target(_back(f.pose, f.velocity, f.yaw, f.yaw_rate, lead), twist)
        self.com_task.set_target(sample.com - lead * sample.com_vel, sample.com_vel)
        if self._waist_traj is not None:
            ws = self._waist_traj(sample.t - lead)
            self.waist_task.set_target(ws.pose, ws.twist)
        else:  # upright, heading = circular mean of the sole yaws
            yaw = mean_angle(sample.right.yaw, sample.left.yaw)
            rate = 0.5 * (sample.left.yaw_rate + sample.right.yaw_rate)
            self.waist_task.set_target(
                pin.SE3(_yaw_rotation(yaw - lead * rate), np.zeros(3)), np.array([0, 0, 0, 0, 0, rate])
            )
        for side, traj in self._gripper_traj.items():
            if traj is not None:
                ps = traj(sample.t - lead)
                pose = ps.pose
                pose.translation = pose.translation + self._gripper_offset[side]
                self.gripper_tasks[side].set_target(pose, ps.twist)

    def step(self, sample: WalkingSample) -> np.ndarray:
        """Joint command for the next control cycle.

        Args:
            sample: :class:`~stepopt.walking.WalkingSample` at the instant the
                command is applied (``PatternGenerator.step()``).

        Returns:
            Configuration ``q`` (nq,) reached at that instant; ``q[7:]`` are the
            joint position targets in ``robot.joint_names`` order, ``q[:7]`` the
            predicted base pose (xyz, quaternion xyzw).
        """
        t0 = time.perf_counter()
        dt = self.config.dt
        phase = getattr(sample.phase, "value", sample.phase)
        if phase in ("left", "right") and phase != self.support:
            self._set_support("left" if phase == "left" else "right")
        self._set_targets(sample, dt)
        self.qd, self.reports = self.stack.solve(self.q, dt)
        self.q = self.stack.integrate(self.q, self.qd, dt)
        self.cycle_time = time.perf_counter() - t0
        return self.q.copy()

    def settle(self, sample: WalkingSample, max_cycles: int = 2000, tolerance: float = 1e-7) -> np.ndarray:
        """Converge the current configuration onto ``sample`` held still (no time advance).

        Run before the first :meth:`step` so that the robot starts exactly on
        the pattern generator's initial CoM and feet (e.g. the CoM of ``q0``
        is not at the generator's ``com_height``). Stops when the CoM, feet
        and waist errors are all below ``tolerance`` [m, rad].

        Raises:
            ControlError: not converged in ``max_cycles`` (the sample is not reachable).
        """
        dt = self.config.dt
        self._set_targets(sample, 0.0)
        for task in (*self.feet.values(), self.waist_task):
            task.target_twist = np.zeros(6)
        self.com_task.target_velocity = np.zeros(3)
        for _ in range(max_cycles):
            self.qd, self.reports = self.stack.solve(self.q, dt)
            top = [r.error for r in self.reports if r.priority <= PRIORITY_WAIST]
            if max(top) < tolerance:
                return self.q.copy()
            self.q = self.stack.integrate(self.q, self.qd, dt)
        raise ControlError(
            f"settle: errors {top} still above {tolerance} after {max_cycles} cycles; "
            "the first sample is not reachable from this configuration (check com_height and the start stance)"
        )

    def tracking_errors(self, sample: WalkingSample) -> dict[str, float]:
        """Errors of the current ``q`` against ``sample`` (taken at the same instant).

        Returns:
            ``{"left_sole", "right_sole", "com"}`` position errors [m] and
            ``"left_sole_rot", "right_sole_rot", "waist_rot"`` [rad].
        """
        kin = self.stack.kinematics
        kin.update(self.q)
        self._set_targets(sample, 0.0)
        out = {}
        for side, task in self.feet.items():
            e = task.full_error(kin)
            out[f"{side}_sole"] = float(np.linalg.norm(e[:3]))
            out[f"{side}_sole_rot"] = float(np.linalg.norm(e[3:]))
        out["com"] = float(np.linalg.norm(self.com_task.evaluate(kin).error))
        out["waist_rot"] = float(np.linalg.norm(self.waist_task.evaluate(kin).error))
        return out
