"""Level 1: joint limits, and a posture held fixed (variable bounds on ``q_j``).

    q_lo ≤ q_j ≤ q_hi                    (the URDF's position limits [rad])
    q_j = q_frozen                        (a frozen posture: only the footsteps move, as in Table I)

The exact check compares the posture with the limits (tolerance 1e-6 rad).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import numpy as np
from numpy.typing import NDArray

from stepopt.wholebody.term import BodyFormulation, BodyTerm, PostureCheck

LIMIT_TOL = 1e-6  # [rad]


class JointLimits(BodyTerm):
    """Joint angles within their limits, or at a frozen posture.

    Args:
        lower, upper: Position limits of the joints [rad].
        names: Joint names (for the violations' messages).
    """

    name = "joints"
    level = 1

    def __init__(self, lower: NDArray[np.float64], upper: NDArray[np.float64], names: Sequence[str]) -> None:
        self.lower = np.asarray(lower, dtype=float).copy()
        self.upper = np.asarray(upper, dtype=float).copy()
        self.names = tuple(names)
        if not (self.lower.shape == self.upper.shape == (len(self.names),)):
            raise ValueError(f"joint limits: {self.lower.shape}, {self.upper.shape} for {len(self.names)} joints")

    def key(self) -> tuple[Hashable, ...]:
        return super().key()  # bounds only: the expressions do not depend on them

    def variable_bounds(self, f: BodyFormulation, lbz: NDArray[np.float64], ubz: NDArray[np.float64]) -> None:
        sl = f.slices["qj"]
        if f.frozen is not None:
            lbz[sl] = ubz[sl] = f.frozen
        else:
            lbz[sl], ubz[sl] = self.lower, self.upper

    def verify(self, check: PostureCheck) -> list[str]:
        q = check.q_joints
        lo, hi = self.lower, self.upper
        return [
            f"joint {self.names[i]} = {q[i]:.4f} rad outside [{lo[i]:.4f}, {hi[i]:.4f}]"
            for i in np.nonzero((q < lo - LIMIT_TOL) | (q > hi + LIMIT_TOL))[0]
        ]
