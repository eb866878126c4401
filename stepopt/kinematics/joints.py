"""Joint motion transforms ``X_j(q_j)`` of Pinocchio joint models in CasADi.

For a joint ``j`` with parent ``λ(j)``, Pinocchio composes

    oM_j = oM_λ(j) · jointPlacement_j · X_j(q_j),

where ``X_j`` is the motion of the joint alone. This module gives ``X_j`` for
the joint types a humanoid URDF produces (revolute about x, y, z or any axis,
continuous, prismatic, free-flyer, spherical).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin

from stepopt.errors import StepoptError
from stepopt.kinematics.spatial import Expr, Transform, constant, quat_to_matrix, rot_axis, rot_x_cs, rot_y_cs, rot_z_cs

_ROT_CS = {"X": rot_x_cs, "Y": rot_y_cs, "Z": rot_z_cs}
_UNIT = {"X": np.array([1.0, 0.0, 0.0]), "Y": np.array([0.0, 1.0, 0.0]), "Z": np.array([0.0, 0.0, 1.0])}


class KinematicsError(StepoptError):
    """A model, frame or joint cannot be handled by the CasADi kinematics."""


def joint_transform(joint: pin.JointModel, q: Expr) -> Transform:
    """Motion ``X_j(q_j)`` of one joint; ``q`` is its configuration slice (``joint.nq`` rows).

    - ``RX/RY/RZ``: ``(0, R_axis(θ))``, θ [rad];
    - ``RevoluteUnaligned``: ``(0, exp(θ [u]x))`` (Rodrigues);
    - ``RUBX/RUBY/RUBZ`` (continuous): ``q = (cos θ, sin θ)``;
    - ``PX/PY/PZ``, ``PrismaticUnaligned``: ``(d u, I)``, d [m];
    - ``FreeFlyer``: ``q = (xyz [m], quaternion xyzw)``: ``(xyz, R(quat))``;
    - ``Spherical``: ``q = quaternion xyzw``.

    Raises:
        KinematicsError: Any other joint type.
    """
    kind = joint.shortname().removeprefix("JointModel")
    zero = ca.DM.zeros(3, 1)
    if kind in ("RX", "RY", "RZ"):
        return Transform(zero, _ROT_CS[kind[1]](ca.cos(q[0]), ca.sin(q[0])))
    if kind in ("RUBX", "RUBY", "RUBZ"):
        return Transform(zero, _ROT_CS[kind[3]](q[0], q[1]))
    if kind == "RevoluteUnaligned":
        return Transform(zero, rot_axis(joint.extract().axis, q[0]))
    if kind in ("PX", "PY", "PZ"):
        return Transform(constant(_UNIT[kind[1]].reshape(3, 1)) * q[0], ca.DM.eye(3))
    if kind == "PrismaticUnaligned":
        return Transform(constant(np.asarray(joint.extract().axis).reshape(3, 1)) * q[0], ca.DM.eye(3))
    if kind == "FreeFlyer":
        return Transform(q[0:3], quat_to_matrix(q[3:7]))
    if kind == "Spherical":
        return Transform(zero, quat_to_matrix(q[0:4]))
    raise KinematicsError(
        f"joint type {joint.shortname()} is not supported by stepopt.kinematics; "
        "use revolute, continuous, prismatic, spherical or free-flyer joints"
    )
