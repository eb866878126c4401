"""SE(3) helpers on CasADi expressions.

A rigid transform ``M = (p, R)`` maps coordinates in a child frame to the
parent frame: ``x_parent = p + R x_child``. Composition and inverse:

    (p1, R1) (p2, R2) = (p1 + R1 p2, R1 R2)
    (p, R)^-1        = (-R^T p, R^T)

Everything works on ``casadi.SX``, ``casadi.MX`` and ``casadi.DM`` alike.
Numeric constants (Pinocchio ``SE3``) become sparse ``DM`` so that exact
zeros and ones do not enter the symbolic graphs.
"""

from __future__ import annotations

from typing import Any, NamedTuple, TypeAlias

import casadi as ca
import numpy as np
import pinocchio as pin

Expr: TypeAlias = Any
"""A CasADi SX, MX or DM expression (CasADi is untyped to mypy)."""


class Transform(NamedTuple):
    """Rigid transform: translation ``p`` (3x1) [m] and rotation ``R`` (3x3)."""

    p: Expr
    R: Expr


def constant(array: np.ndarray) -> ca.DM:
    """A numeric array as a ``DM`` with its exact zeros made structural."""
    return ca.sparsify(ca.DM(np.asarray(array, dtype=float)))


def identity() -> Transform:
    """The identity transform ``(0, I)``."""
    return Transform(ca.DM.zeros(3, 1), ca.DM.eye(3))


def from_se3(M: pin.SE3) -> Transform:
    """A Pinocchio ``SE3`` as a constant :class:`Transform`."""
    return Transform(constant(M.translation.reshape(3, 1)), constant(M.rotation))


def compose(a: Transform, b: Transform) -> Transform:
    """``a b = (p_a + R_a p_b, R_a R_b)``."""
    return Transform(a.p + ca.mtimes(a.R, b.p), ca.mtimes(a.R, b.R))


def inverse(a: Transform) -> Transform:
    """``a^-1 = (-R^T p, R^T)``."""
    Rt = a.R.T
    return Transform(-ca.mtimes(Rt, a.p), Rt)


def act(a: Transform, x: Expr) -> Expr:
    """Transform a point: ``p + R x`` [m]."""
    return a.p + ca.mtimes(a.R, x)


def relative(a: Transform, b: Transform) -> Transform:
    """``a^-1 b``: the pose of ``b`` expressed in the frame ``a``."""
    Rt = a.R.T
    return Transform(ca.mtimes(Rt, b.p - a.p), ca.mtimes(Rt, b.R))


def rot_x(theta: Expr) -> Expr:
    """Rotation about x by ``theta`` [rad]: [[1,0,0],[0,c,-s],[0,s,c]]."""
    return rot_x_cs(ca.cos(theta), ca.sin(theta))


def rot_y(theta: Expr) -> Expr:
    """Rotation about y by ``theta`` [rad]: [[c,0,s],[0,1,0],[-s,0,c]]."""
    return rot_y_cs(ca.cos(theta), ca.sin(theta))


def rot_z(theta: Expr) -> Expr:
    """Rotation about z by ``theta`` [rad]: [[c,-s,0],[s,c,0],[0,0,1]]."""
    return rot_z_cs(ca.cos(theta), ca.sin(theta))


def _matrix(rows: list[list[Expr | float]]) -> Expr:
    return ca.vertcat(*(ca.horzcat(*row) for row in rows))


def rot_x_cs(c: Expr, s: Expr) -> Expr:
    """Rotation about x from ``c = cos(theta)``, ``s = sin(theta)``."""
    return _matrix([[1, 0, 0], [0, c, -s], [0, s, c]])


def rot_y_cs(c: Expr, s: Expr) -> Expr:
    """Rotation about y from ``c = cos(theta)``, ``s = sin(theta)``."""
    return _matrix([[c, 0, s], [0, 1, 0], [-s, 0, c]])


def rot_z_cs(c: Expr, s: Expr) -> Expr:
    """Rotation about z from ``c = cos(theta)``, ``s = sin(theta)``."""
    return _matrix([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def skew(v: Expr) -> Expr:
    """Cross-product matrix: ``skew(v) x = v x x``."""
    return _matrix([[0, -v[2], v[1]], [v[2], 0, -v[0]], [-v[1], v[0], 0]])


def rot_axis(axis: np.ndarray, theta: Expr) -> Expr:
    """Rotation about the unit ``axis`` by ``theta`` [rad] (Rodrigues).

    ``R = I + sin(theta) [u]x + (1 - cos(theta)) [u]x^2``.
    """
    u = np.asarray(axis, dtype=float).reshape(3)
    u = u / np.linalg.norm(u)
    K = constant(pin.skew(u))
    return ca.DM.eye(3) + ca.sin(theta) * K + (1 - ca.cos(theta)) * constant(pin.skew(u) @ pin.skew(u))


def quat_to_matrix(quat_xyzw: Expr) -> Expr:
    """Rotation matrix of a unit quaternion ``(x, y, z, w)``, Eigen/Pinocchio order.

    ``R = [[1-2(y²+z²), 2(xy-zw), 2(xz+yw)], [2(xy+zw), 1-2(x²+z²), 2(yz-xw)],
    [2(xz-yw), 2(yz+xw), 1-2(x²+y²)]]``. Like Pinocchio's free-flyer the
    quaternion is not normalised: keep it unit (a constraint in an NLP).
    """
    x, y, z, w = (quat_xyzw[i] for i in range(4))
    return _matrix(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    )


def rpy_to_matrix(rpy: Expr) -> Expr:
    """Roll-pitch-yaw [rad] to rotation, Pinocchio/URDF convention.

    ``R = Rz(yaw) Ry(pitch) Rx(roll)`` with ``rpy = (roll, pitch, yaw)``.
    """
    return ca.mtimes(rot_z(rpy[2]), ca.mtimes(rot_y(rpy[1]), rot_x(rpy[0])))
