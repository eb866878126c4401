"""Gaze task: point a camera's optical axis (z) at a world point.

With the camera placement ``(o, R)``, the target ``p`` and its position in
the optical frame ``p_c = Rᵀ (p - o)``, ``d = |p_c|``, ``n = p_c / d``::

    e = (n_x, n_y)                         (0 when the point is on the optical axis, in front)
    ṅ = (I - n nᵀ) / d · ṗ_c,   ṗ_c = -v + [p_c]x ω      (v, ω: camera twist, camera axes)
    J = S (I - n nᵀ) / d · [-I  [p_c]x] · J_camera(LOCAL),   ė* = -K e

The error is the sine of the angle off-axis, so it is defined everywhere,
including for a point behind the camera (where it steers the axis toward the
point rather than failing).

``joints`` restricts the task to some joints (the neck): the other columns of ``J``
are zero, so looking down never bends the chest (which would move the upper body's
mass while walking).
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
import pinocchio as pin

from stepopt.control.errors import ControlError
from stepopt.control.kinematics import LOCAL, Kinematics
from stepopt.control.task import Task, TaskTerm


def _skew(x: np.ndarray) -> np.ndarray:
    return np.array([[0.0, -x[2], x[1]], [x[2], 0.0, -x[0]], [-x[1], x[0], 0.0]])


class GazeTask(Task):
    """Optical axis of ``camera`` (optical frame: z forward) toward ``target`` [m, world].

    Args:
        joints: Only these joints move for the task (all of them if ``None``).
    """

    def __init__(
        self, model: pin.Model, camera: str, gain: float, name: str = "gaze", joints: Sequence[str] | None = None
    ) -> None:
        if not model.existFrame(camera):
            raise ControlError(f"gaze task: camera frame {camera!r} is not in the model")
        super().__init__(name, gain)
        self.frame_id = model.getFrameId(camera)
        self.target = np.array([1.0, 0.0, 0.0])
        self.mask: np.ndarray | None = None
        if joints is not None:
            self.mask = np.zeros(model.nv)
            for j in joints:
                if not model.existJointName(j):
                    raise ControlError(f"gaze task: joint {j!r} is not in the model")
                jt = model.joints[model.getJointId(j)]
                self.mask[jt.idx_v : jt.idx_v + jt.nv] = 1.0

    @property
    def dim(self) -> int:
        return 2

    def set_target(self, point: np.ndarray) -> None:
        """Point to look at (3,) [m], world frame."""
        self.target = np.asarray(point, dtype=float).reshape(3).copy()

    def evaluate(self, kin: Kinematics) -> TaskTerm:
        M = kin.placement(self.frame_id)
        pc = M.rotation.T @ (self.target - M.translation)
        d = float(np.linalg.norm(pc))
        if d < 1e-6:
            raise ControlError("gaze task: the target is at the camera centre; put it at least 1 µm away")
        n = pc / d
        dn = (np.eye(3) - np.outer(n, n)) / d
        G = np.hstack([-np.eye(3), _skew(pc)])
        J = (dn @ G)[:2] @ kin.jacobian(self.frame_id, LOCAL)
        if self.mask is not None:
            J = J * self.mask
        e = n[:2].copy()
        return TaskTerm(J, e, -self.gain * e)
