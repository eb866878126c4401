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

from stepopt.geometry.se2 import compose


def chain_poses_sym(p0: ca.SX, q: ca.SX, n: int) -> list[ca.SX]:
    """Symbolic world poses ``[p_1, …, p_n]`` (each 3×1) from ``p0`` (3×1) and ``q`` (3n×1)."""
    poses = []
    p = p0
    for i in range(n):
        p = compose(p, q[3 * i : 3 * i + 3])
        poses.append(p)
    return poses


def chain_poses(p0: np.ndarray, q: np.ndarray) -> np.ndarray:
    """Numeric world poses (n×3) from ``p0`` and ``q`` (3n), vectorized:
    ``θ_i = θ_0 + Σ_{j≤i} dθ_j``, ``(x, y)_i = (x, y)_0 + Σ_{j≤i} R(θ_{j-1}) (dx_j, dy_j)`` (θ not wrapped)."""
    p0 = np.asarray(p0, dtype=float)
    Q = np.asarray(q, dtype=float).reshape(-1, 3)
    th = p0[2] + np.cumsum(Q[:, 2])
    prev = np.concatenate([[p0[2]], th[:-1]])
    c, s = np.cos(prev), np.sin(prev)
    out = np.empty_like(Q)
    out[:, 0] = p0[0] + np.cumsum(c * Q[:, 0] - s * Q[:, 1])
    out[:, 1] = p0[1] + np.cumsum(s * Q[:, 0] + c * Q[:, 1])
    out[:, 2] = th
    return out


def relative_parameters(p0: np.ndarray, poses: np.ndarray) -> np.ndarray:
    """Inverse of :func:`chain_poses`: ``q_i = p_{i-1}⁻¹ ⊕ p_i`` (3n), ``dθ_i`` wrapped to ``(-π, π]``
    (vectorized)."""
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    G = np.vstack([np.asarray(p0, dtype=float).reshape(1, 3), P])
    c, s = np.cos(G[:-1, 2]), np.sin(G[:-1, 2])
    d = G[1:] - G[:-1]
    out = np.empty_like(P)
    out[:, 0] = c * d[:, 0] + s * d[:, 1]
    out[:, 1] = -s * d[:, 0] + c * d[:, 1]
    out[:, 2] = np.arctan2(np.sin(d[:, 2]), np.cos(d[:, 2]))
    return out.reshape(-1)
