"""SE(2) poses ``(x, y, theta)`` [m, m, rad] as plain numpy arrays.

A pose ``p = (x, y, theta)`` maps a point ``u`` of its local frame to the world:
``R(theta) u + (x, y)``. Composition ``a ⊕ b`` is the pose of ``b`` (given in the
frame of ``a``) in the world:

    a ⊕ b = (x_a + cos θ_a x_b - sin θ_a y_b,  y_a + sin θ_a x_b + cos θ_a y_b,  θ_a + θ_b)
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import NDArray

Pose = NDArray[np.float64]


def rotation(theta: float) -> NDArray[np.float64]:
    """Rotation matrix ``R(θ) = [[cos θ, -sin θ], [sin θ, cos θ]]`` of an angle [rad]."""
    c, s = math.cos(theta), math.sin(theta)
    return np.array([[c, -s], [s, c]])


def compose(a: Pose, b: Pose) -> Pose:
    """Return ``a ⊕ b``: pose ``b`` expressed in frame ``a``, mapped to the world."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([a[0] + c * b[0] - s * b[1], a[1] + s * b[0] + c * b[1], a[2] + b[2]])


def inverse(a: Pose) -> Pose:
    """Return ``a⁻¹``, so that ``a ⊕ a⁻¹ = 0``: ``(-R(θ)ᵀ p, -θ)`` (θ not wrapped)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    return np.array([-(c * a[0] + s * a[1]), s * a[0] - c * a[1], -a[2]])


def relative(a: Pose, b: Pose) -> Pose:
    """Return ``a⁻¹ ⊕ b``: world pose ``b`` expressed in the frame of ``a`` (θ wrapped)."""
    c, s = math.cos(a[2]), math.sin(a[2])
    dx, dy = b[0] - a[0], b[1] - a[1]
    return np.array([c * dx + s * dy, -s * dx + c * dy, wrap_angle(b[2] - a[2])])


def wrap_angle(theta: float) -> float:
    """Wrap an angle [rad] to ``(-π, π]``."""
    return math.atan2(math.sin(theta), math.cos(theta))


def transform_points(pose: Pose, points: NDArray[np.float64]) -> NDArray[np.float64]:
    """Map points (N×2) from the frame of ``pose`` to the world frame."""
    return points @ rotation(pose[2]).T + pose[:2]
