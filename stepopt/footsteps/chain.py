"""The footstep chain: world poses of all footprints as products of virtual links.

With ``p_0`` the pose of the support foot of the start stance and ``q_i`` the
relative parameters of step ``i``,

    p_i = p_{i-1} ⊕ q_i,   i = 1 … n

(``⊕`` the SE(2) composition of :mod:`stepopt.geometry.se2`), so the whole
sequence is a serial kinematic chain of 3-DOF links, differentiable in ``q``.
"""

from __future__ import annotations

import casadi as ca
import numpy as np

from stepopt.geometry.se2 import compose, relative


def chain_poses_sym(p0: ca.SX, q: ca.SX, n: int) -> list[ca.SX]:
    """Symbolic world poses ``[p_1, …, p_n]`` (each 3×1) from ``p0`` (3×1) and ``q`` (3n×1)."""
    poses = []
    p = p0
    for i in range(n):
        p = compose(p, q[3 * i: 3 * i + 3])
        poses.append(p)
    return poses


def chain_poses(p0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Numeric world poses (n×3) from ``p0`` and ``q`` (3n)."""
    out = []
    p = np.asarray(p0, dtype=float)
    for qi in np.asarray(q, dtype=float).reshape(-1, 3):
        p = compose(p, qi)
        out.append(p)
    return np.array(out).reshape(-1, 3)


def relative_parameters(p0: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Inverse of :func:`chain_poses`: ``q_i = p_{i-1}⁻¹ ⊕ p_i`` (3n), angles unwrapped from the chain."""
    q = []
    prev = np.asarray(p0, dtype=float)
    for p in np.asarray(poses, dtype=float).reshape(-1, 3):
        q.append(relative(prev, p))
        prev = p
    return np.array(q).reshape(-1)
