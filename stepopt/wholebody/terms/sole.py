"""Level 1: sole ``B`` lies flat on its footprint (the body stands on both soles of the final stance).

The body is placed by sole ``A`` on its footprint; sole ``B``'s placement in the frame of ``A``,
``AM_B(q_j) = (p_B, R_B)``, must be the footprint's, ``q_{n-1} = (dx, dy, dθ)`` (the chain's last
link). Six equality rows:

    p_B - (dx, dy, 0) = 0,     R_B[2,0] = R_B[2,1] = 0,     R_B[1,0] cos dθ - R_B[0,0] sin dθ = 0

(the sole normal vertical, its heading ``dθ``). The exact check reads sole ``B``'s placement from
Pinocchio: position within 1e-4 m of its footprint, tilt and heading within 1e-4 rad.
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodyFormulation, BodySymbols, BodyTerm, PostureCheck

POSE_TOL = 1e-4
"""[m], [rad] How far sole ``B`` may be off its footprint in the exact check."""


class SoleOnFootprint(BodyTerm):
    """Sole ``B`` on the last footprint (see the module docstring)."""

    name = "sole"
    level = 1

    def n_rows(self, cap: BodyCapacity) -> int:
        return 6

    def rows(self, b: BodySymbols) -> ca.SX:
        p, R, q = b.frame.other_position, b.frame.other_rotation, b.link
        return ca.vertcat(
            p[0] - q[0], p[1] - q[1], p[2], R[2, 0], R[2, 1], R[1, 0] * ca.cos(q[2]) - R[0, 0] * ca.sin(q[2])
        )

    def row_bounds(self, f: BodyFormulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.zeros(6), np.zeros(6)

    def verify(self, check: PostureCheck) -> list[str]:
        t, R = check.sole_b
        pose_b = check.stance[1]
        eb = np.abs(t - np.array([pose_b[0], pose_b[1], 0.0]))
        tilt = float(np.linalg.norm(R[:2, 2]))
        yaw = float(np.arctan2(R[1, 0], R[0, 0]))
        yaw_err = abs(float(np.arctan2(np.sin(yaw - pose_b[2]), np.cos(yaw - pose_b[2]))))
        if eb.max() > POSE_TOL or tilt > POSE_TOL or yaw_err > POSE_TOL:
            return [
                f"other sole off its footprint: position error {eb.round(5).tolist()} m, "
                f"tilt {tilt:.2e}, yaw error {yaw_err:.2e} rad"
            ]
        return []
