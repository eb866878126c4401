"""The goal task: the final stance reaches the goal stance (a cost).

The final stance is the midpoint ``m`` and mean heading ``θ_m`` of the last two footprints
of the active steps, ``ground[n-1]`` and ``ground[n]``; a one-hot parameter ``s`` picks them,
so the active count ``n`` is a parameter:

    J_goal = w_xy ‖m - g_xy‖² + w_θ (θ_m - g_θ)²,   m = Σ_j s_j (ground_j + ground_{j+1}) / 2
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.symbols import Symbols
from stepopt.nlp.term import Term


class GoalStance(Term):
    """Final stance to the goal (see the module docstring).

    Args:
        w_xy: Weight of the position error [1/m²].
        w_theta: Weight of the heading error [1/rad²].
    """

    name = "goal"

    def __init__(self, w_xy: float, w_theta: float) -> None:
        self.w_xy = w_xy
        self.w_theta = w_theta

    def key(self) -> Hashable:
        return (*super().key(), self.w_xy, self.w_theta)

    def parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"goal.target": 3, "goal.select": cap.steps}

    def cost(self, s: Symbols) -> ca.SX:
        sel, g = s.param("goal.select"), s.param("goal.target")
        mid = sum(sel[j] * 0.5 * (s.ground(j) + s.ground(j + 1)) for j in range(s.cap.steps))
        return self.w_xy * ca.sumsqr(mid[0:2] - g[0:2]) + self.w_theta * (mid[2] - g[2]) ** 2

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        sel = np.zeros(f.cap.steps)
        sel[f.n - 1] = 1.0
        return {"goal.target": np.asarray(f.goal, dtype=float), "goal.select": sel}
