"""The camera's pose in the controller's world frame, from the measured joints (Pinocchio FK) and the extrinsic.

``T_world_cam(q) = T_world_head(q) · T_head_cam`` with ``q`` the configuration the
controller believes (its base pose estimate, i.e. its odometry, and the
measured joint angles) and ``T_head_cam`` the (calibrated) extrinsic. Nothing
is read from the simulator: the camera pose is as good as the robot's own
state estimate and calibration.
"""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from stepopt.perception.errors import PerceptionError
from stepopt.perception.extrinsic import Extrinsic
from stepopt.robot import Robot


class CameraPoseModel:
    """Forward kinematics of the robot's camera.

    Args:
        robot: The robot model.
        extrinsic: The camera's mount on ``extrinsic.head_frame``.

    Raises:
        PerceptionError: the extrinsic's head frame is not in the model.
    """

    def __init__(self, robot: Robot, extrinsic: Extrinsic) -> None:
        if not robot.model.existFrame(extrinsic.head_frame):
            raise PerceptionError(
                f"camera pose: head frame {extrinsic.head_frame!r} is not in {robot.config.urdf_path.name}"
            )
        self.robot = robot
        self.extrinsic = extrinsic
        self._data = robot.model.createData()
        self._head = robot.model.getFrameId(extrinsic.head_frame)

    def head_pose(self, q: NDArray[np.float64]) -> pin.SE3:
        """``T_world_head(q)`` for a configuration ``q`` (nq,) (xyz [m], quaternion xyzw, joints [rad])."""
        q = np.asarray(q, dtype=float)
        if q.shape != (self.robot.model.nq,) or not np.all(np.isfinite(q)):
            raise PerceptionError(f"camera pose: q must be {self.robot.model.nq} finite numbers, got {q.shape}")
        pin.framesForwardKinematics(self.robot.model, self._data, q)
        return pin.SE3(self._data.oMf[self._head])

    def frame_pose(self, q: NDArray[np.float64], frame: str) -> pin.SE3:
        """World pose of any model frame at ``q`` (e.g. a hand, for the hand-eye calibration)."""
        if not self.robot.model.existFrame(frame):
            raise PerceptionError(f"camera pose: frame {frame!r} is not in {self.robot.config.urdf_path.name}")
        self.head_pose(q)
        return pin.SE3(self._data.oMf[self.robot.model.getFrameId(frame)])

    def camera_pose(self, q: NDArray[np.float64]) -> pin.SE3:
        """``T_world_cam(q) = T_world_head(q) · T_head_cam``."""
        return self.head_pose(q) * self.extrinsic.T_head_cam

    def look_at(
        self,
        q: NDArray[np.float64],
        point: NDArray[np.float64],
        joints: tuple[str, ...] = ("neck_yaw", "neck_pitch"),
        iterations: int = 30,
        tolerance: float = 1e-7,
    ) -> NDArray[np.float64]:
        """``q`` with ``joints`` moved (within their limits) so that the optical axis passes through ``point``.

        Gauss-Newton on the angles ``e = (atan2(x, z), atan2(y, z))`` of the point in the camera frame, with a
        finite-difference Jacobian (a gaze target for the head; also used to aim the cameras in tests).

        Raises:
            PerceptionError: a joint is not a 1-dof joint of the model.
        """
        m = self.robot.model
        idx = []
        for name in joints:
            if not m.existJointName(name) or m.joints[m.getJointId(name)].nq != 1:
                raise PerceptionError(f"look_at: {name!r} is not a 1-dof joint of {self.robot.config.urdf_path.name}")
            idx.append(m.joints[m.getJointId(name)].idx_q)
        ix = np.array(idx)
        lo, hi = m.lowerPositionLimit[ix], m.upperPositionLimit[ix]
        target = np.asarray(point, dtype=float)
        q = np.array(q, dtype=float)

        def angles(qq: NDArray[np.float64]) -> NDArray[np.float64]:
            p = self.camera_pose(qq).actInv(target)
            return np.array([math.atan2(p[0], p[2]), math.atan2(p[1], p[2])])

        h = 1e-6
        for _ in range(iterations):
            e = angles(q)
            if float(np.linalg.norm(e)) < tolerance:
                break
            J = np.empty((2, len(ix)))
            for k, i in enumerate(ix):
                dq = q.copy()
                dq[i] += h
                J[:, k] = (angles(dq) - e) / h
            q[ix] = np.clip(q[ix] - np.linalg.lstsq(J, e, rcond=None)[0], lo, hi)
        return q
