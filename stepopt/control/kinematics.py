"""Kinematic quantities of one configuration, computed once per control cycle.

:meth:`Kinematics.update` runs one Pinocchio pass
(``jacobianCenterOfMass``: forward kinematics, joint Jacobians ``data.J``,
CoM and its Jacobian) and the frame placements; tasks then read frame
placements and Jacobians from it without recomputing anything.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

LOCAL_WORLD_ALIGNED = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
LOCAL = pin.ReferenceFrame.LOCAL


class Kinematics:
    """Pinocchio model, scratch data and the configuration they were last computed at.

    Velocities follow Pinocchio's convention: ``q̇`` (nv,) has the free-flyer
    twist in the base frame first, then the joint velocities.
    """

    def __init__(self, model: pin.Model) -> None:
        """Create private scratch data for ``model`` (no computation)."""
        self.model = model
        self.data = model.createData()
        self.q = pin.neutral(model)

    @property
    def nv(self) -> int:
        """Velocity dimension (6 + number of joints)."""
        return self.model.nv

    def update(self, q: np.ndarray) -> None:
        """Compute placements, joint Jacobians, CoM and CoM Jacobian at ``q``."""
        self.q = np.asarray(q, dtype=float)
        pin.jacobianCenterOfMass(self.model, self.data, self.q, False)
        pin.updateFramePlacements(self.model, self.data)

    def placement(self, frame_id: int) -> pin.SE3:
        """World placement ``oMf`` of a frame."""
        return self.data.oMf[frame_id]

    def jacobian(self, frame_id: int, reference: pin.ReferenceFrame = LOCAL_WORLD_ALIGNED) -> np.ndarray:
        """Frame Jacobian (6, nv): rows ``[v; ω]`` (LOCAL_WORLD_ALIGNED: frame-origin
        velocity and angular velocity, both in world axes) [m/s, rad/s per unit q̇]."""
        return pin.getFrameJacobian(self.model, self.data, frame_id, reference)

    @property
    def com(self) -> np.ndarray:
        """Centre of mass (3,) [m], world frame."""
        return self.data.com[0]

    @property
    def com_jacobian(self) -> np.ndarray:
        """CoM Jacobian (3, nv)."""
        return self.data.Jcom
