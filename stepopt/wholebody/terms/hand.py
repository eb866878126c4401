"""Level 3: the hand task, the grasping gripper on the target (a least-squares cost).

With ``h_l``, ``h_r`` the grippers in the frame of sole ``A``, ``e`` = 1 for the left hand and 0
for the right (a parameter: one NLP serves both hands) and ``t`` the target [m]:

    r = √w_hand (oM_A · (e h_l + (1 - e) h_r) - t)

The exact check: the gripper, as Pinocchio places it, within ``tolerance`` [m] of the target.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodyFormulation, BodySymbols, BodyTerm, PostureCheck


class HandTarget(BodyTerm):
    """The grasping gripper on the target (see the module docstring).

    Args:
        weight: ``w_hand`` [1/m²].
        tolerance: The exact check's reach tolerance [m].
    """

    name = "hand"
    level = 3

    def __init__(self, weight: float, tolerance: float) -> None:
        self.weight = weight
        self.tolerance = tolerance

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.weight)

    def parameters(self, cap: BodyCapacity) -> Mapping[str, int]:
        return {"hand.target": 3, "hand.left": 1}

    def n_residuals(self, cap: BodyCapacity) -> int:
        return 3

    def residuals(self, b: BodySymbols) -> ca.SX:
        e = b.param("hand.left")
        grip = e * b.frame.grippers["left"] + (1.0 - e) * b.frame.grippers["right"]
        return math.sqrt(self.weight) * (b.world(grip) - b.param("hand.target"))

    def values(self, f: BodyFormulation) -> Mapping[str, NDArray[np.float64]]:
        return {"hand.target": np.asarray(f.target, dtype=float), "hand.left": np.array([float(f.hand == "left")])}

    def error(self, check: PostureCheck) -> float:
        """Distance [m] of the grasping gripper to the target."""
        return float(np.linalg.norm(check.hand_position - np.asarray(check.target, dtype=float)))

    def verify(self, check: PostureCheck) -> list[str]:
        err = check.metrics["hand_error"] = self.error(check)
        if err > self.tolerance:
            return [f"gripper {err * 1e3:.1f} mm from the target (> {self.tolerance * 1e3:.1f} mm)"]
        return []
