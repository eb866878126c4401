"""Frame tasks: pose, position or orientation of a robot frame in the world.

With the frame placement ``(p, R)``, the target ``(p*, R*)`` and its twist
``(ṗ*, ω*)`` (world axes)::

    e = [ p - p* ;  log3(R R*ᵀ) ]          [m; rad], world axes
    J = J_frame (LOCAL_WORLD_ALIGNED)       rows [v; ω]
    ė* = [ ṗ* ; ω* ] - K e

``log3(R R*ᵀ)`` is the rotation vector taking ``R*`` to ``R`` expressed in the
world; its rate is ``ω - ω*`` to first order, so position and orientation
converge independently (a decoupled version of the log6 error that matches
the LOCAL_WORLD_ALIGNED Jacobian). :class:`PositionTask` and
:class:`OrientationTask` keep the first or last three rows.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from stepopt.control.errors import ControlError
from stepopt.control.kinematics import Kinematics
from stepopt.control.task import Task, TaskTerm

_ROWS = {"pose": slice(0, 6), "position": slice(0, 3), "orientation": slice(3, 6)}


class FrameTask(Task):
    """Full 6D pose of ``frame`` (e.g. a sole or a gripper)."""

    components = "pose"

    def __init__(self, model: pin.Model, frame: str, gain: float, name: str | None = None) -> None:
        """Args:
        model: Pinocchio model holding ``frame``.
        frame: Frame name.
        gain: ``K`` [1/s].
        name: Task name (default: the frame name and the components).
        """
        if not model.existFrame(frame):
            raise ControlError(f"frame task: frame {frame!r} is not in the model; use one of the URDF link names")
        super().__init__(name or f"{frame}_{self.components}", gain)
        self.frame = frame
        self.frame_id = model.getFrameId(frame)
        self._rows = _ROWS[self.components]
        self.target = pin.SE3.Identity()
        self.target_twist = np.zeros(6)

    @property
    def dim(self) -> int:
        return self._rows.stop - self._rows.start

    def set_target(self, pose: pin.SE3 | np.ndarray, twist: np.ndarray | None = None) -> None:
        """Set the target placement (SE3 or 4x4) and its twist ``[ṗ*; ω*]`` (6,) [m/s; rad/s], world axes."""
        self.target = pose.copy() if isinstance(pose, pin.SE3) else pin.SE3(np.asarray(pose, dtype=float))
        self.target_twist = np.zeros(6) if twist is None else np.asarray(twist, dtype=float).reshape(6)

    def set_target_from(self, kin: Kinematics) -> None:
        """Target = current placement of the frame, at rest."""
        self.set_target(kin.placement(self.frame_id))

    def full_error(self, kin: Kinematics) -> np.ndarray:
        """``[p - p*; log3(R R*ᵀ)]`` (6,) [m; rad]."""
        M = kin.placement(self.frame_id)
        rot = pin.log3(M.rotation @ self.target.rotation.T)
        return np.concatenate([M.translation - self.target.translation, rot])

    def evaluate(self, kin: Kinematics) -> TaskTerm:
        rows = self._rows
        e = self.full_error(kin)[rows]
        J = kin.jacobian(self.frame_id)[rows]
        return TaskTerm(J, e, self.target_twist[rows] - self.gain * e)


class PositionTask(FrameTask):
    """Position of the origin of ``frame`` (3D)."""

    components = "position"


class OrientationTask(FrameTask):
    """Orientation of ``frame`` (3D), e.g. the waist kept upright and heading with the feet."""

    components = "orientation"
