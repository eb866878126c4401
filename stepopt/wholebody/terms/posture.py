"""Level 4: the reference posture (a least-squares cost, lowest priority with the small steps).

    r = √w_posture (q_j - q_ref)                       [rad]

``q_ref`` is the robot's reference (half-sitting) posture.
"""

from __future__ import annotations

import math
from collections.abc import Hashable

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodySymbols, BodyTerm


class ReferencePosture(BodyTerm):
    """Joint angles near the reference posture.

    Args:
        q_ref: Reference joint angles [rad].
        weight: ``w_posture`` [1/rad²].
    """

    name = "posture"
    level = 4

    def __init__(self, q_ref: NDArray[np.float64], weight: float) -> None:
        self.q_ref = np.asarray(q_ref, dtype=float).copy()
        self.weight = weight

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.weight, tuple(np.round(self.q_ref, 12)))

    def n_residuals(self, cap: BodyCapacity) -> int:
        return int(self.q_ref.size)

    def residuals(self, b: BodySymbols) -> ca.SX:
        return math.sqrt(self.weight) * (b.qj - ca.DM(self.q_ref))
