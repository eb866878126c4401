"""SE(2) poses ``(x, y, theta)`` [m, m, rad], numeric (NumPy) or symbolic (CasADi).

A pose ``p = (x, y, theta)`` maps a point ``u`` of its local frame to the world:
``R(theta) u + (x, y)``. Composition ``a ⊕ b`` is the pose of ``b`` (given in the
frame of ``a``) in the world:

    a ⊕ b = (x_a + cos θ_a x_b - sin θ_a y_b,  y_a + sin θ_a x_b + cos θ_a y_b,  θ_a + θ_b)

:func:`compose` and :func:`transform_point` take NumPy arrays or CasADi ``SX``/``MX``
column vectors: the footstep chain of the NLP (:mod:`stepopt.footsteps.chain`) and the
whole-body NLP use the same functions as the planner's numeric code.
"""

from __future__ import annotations

import math
from typing import Any

import casadi as ca
import numpy as np
from numpy.typing import NDArray

Pose = NDArray[np.float64]


def rotation(theta: float) -> NDArray[np.float64]:
    """Rotation matrix ``R(θ) = [[cos θ, -sin θ], [sin θ, cos θ]]`` of an angle [rad]."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def _symbolic(a: object) -> bool:
    return isinstance(a, ca.SX | ca.MX)


def compose(a: Any, b: Any) -> Any:
    """Return ``a ⊕ b``: pose ``b`` expressed in frame ``a``, mapped to the world (θ not wrapped)."""
    if _symbolic(a) or _symbolic(b):
        c, s = ca.cos(a[2]), ca.sin(a[2])
        return ca.vertcat(a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2])
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def transform_point(pose: Any, p: Any) -> Any:
    """World point of ``p`` (2 or 3 components; ``z`` unchanged) given in the frame of ``pose``:
    ``(x + c p_x - s p_y, y + s p_x + c p_y[, p_z])`` [m]."""
    if _symbolic(pose) or _symbolic(p):
        c, s = ca.cos(pose[2]), ca.sin(pose[2])
        xy = [pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1]]
        return ca.vertcat(*xy, *([p[2]] if p.numel() > 2 else []))
    c, s = math.cos(pose[2]), math.sin(pose[2])
    xy = [pose[0] + c * p[0] - s * p[1], pose[1] + s * p[0] + c * p[1]]
    return np.array(xy + ([p[2]] if len(p) > 2 else []))


def inverse(a: Pose) -> Pose:
    """Return ``a⁻¹``, so that ``a ⊕ a⁻¹ = 0``: ``(-R(θ)ᵀ p, -θ)`` (θ not wrapped)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-(c * a[0] + s * a[1]), s * a[0] - c * a[1], -a[2]])


def relative(a: Pose, b: Pose) -> Pose:
    """Return ``a⁻¹ ⊕ b``: world pose ``b`` expressed in the frame of ``a`` (θ wrapped)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])


def midpose(a: Pose, b: Pose) -> Pose:
    """The pose halfway between ``a`` and ``b``: midpoint and mean heading [m, rad].

    ``((p_a + p_b)/2, θ_b + wrap(θ_a - θ_b)/2)``: the heading is the mean taken the short
    way round, so ``midpose`` of two soles is their stance pose whatever their headings' branch.
    """
    return np.array([0.5 * (a[0] + b[0]), 0.5 * (a[1] + b[1]), mean_angle(a[2], b[2])])


def mean_angle(a: float, b: float) -> float:
    """The heading halfway between ``a`` and ``b`` the short way round: ``b + wrap(a - b)/2`` [rad]."""
    return float(b + 0.5 * wrap_angle(a - b))


def wrap_angle(theta: float) -> float:
    """Wrap an angle [rad] to ``(-π, π]``."""
    return math.atan2(math.sin(theta), math.cos(theta))


def transform_points(pose: Pose, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Map points (N×2) from the frame of ``pose`` to the world frame."""
    return points @ rotation(pose[2]).T + pose[:2]
