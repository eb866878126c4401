"""Stack of tasks on Pinocchio: prioritized kinematic control (paper eqs. 1-5).

Modules, one concept each:

- ``config``: :class:`SolverConfig`, :class:`WalkingGains`, :class:`WalkingControllerConfig`
- ``kinematics``: one Pinocchio pass per cycle (:class:`Kinematics`)
- ``task``: the :class:`Task` interface and :class:`TaskTerm`
- ``tasks``: frame (6D / position / orientation), CoM, gaze, posture
- ``linalg``: damped pseudo-inverse and null-space basis from one SVD
- ``limits``: joint position and velocity limits as a velocity box
- ``stack``: :class:`StackOfTasks` (strict hierarchy under joint limits)
- ``spline``: :class:`WaypointTrajectory` (hand path through a way-point)
- ``grasp``: :class:`~stepopt.control.grasp.GraspMotion` (the reach to a planned whole-body posture)
- ``walking_controller``: :class:`WalkingController` (pattern generator -> joint commands)
"""

from stepopt.control.config import SolverConfig, WalkingControllerConfig, WalkingGains
from stepopt.control.errors import ControlError
from stepopt.control.kinematics import Kinematics
from stepopt.control.limits import JointLimits
from stepopt.control.spline import PoseSample, WaypointTrajectory
from stepopt.control.stack import LevelReport, StackOfTasks
from stepopt.control.task import Task, TaskTerm
from stepopt.control.tasks import ComTask, FrameTask, GazeTask, OrientationTask, PositionTask, PostureTask
from stepopt.control.walking_controller import WalkingController

__all__ = [
    "ComTask",
    "ControlError",
    "FrameTask",
    "GazeTask",
    "JointLimits",
    "Kinematics",
    "LevelReport",
    "OrientationTask",
    "PoseSample",
    "PositionTask",
    "PostureTask",
    "SolverConfig",
    "StackOfTasks",
    "Task",
    "TaskTerm",
    "WalkingController",
    "WalkingControllerConfig",
    "WalkingGains",
    "WaypointTrajectory",
]
