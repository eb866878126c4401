"""The goal task: the final stance reaches the goal stance (a least-squares cost).

The final stance is the midpoint ``m`` and mean heading ``θ_m`` of the last two footprints
of the active steps, ``p_{n-2}`` and ``p_{n-1}``; a one-hot per-step parameter ``e`` picks the
step ``n-1``, so the active count ``n`` is a parameter. Per step:

    r_i = e_i (√w_xy (m_i - g_xy), √w_θ (θ_mi - g_θ)),   m_i = (p_{i-1} + p_i) / 2

(``e_i √w``, not ``√(e_i w)``: the square root's derivative at 0 is infinite).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import StepSymbols, Term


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

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.w_xy, self.w_theta)

    def shared_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"goal.target": 3}

    def step_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"goal.final": 1}

    def n_residuals(self, cap: Capacity) -> int:
        return 3

    def residuals(self, s: StepSymbols) -> ca.SX:
        e, g = s.param("goal.final"), s.param("goal.target")
        mid = 0.5 * (s.prev + s.pose)
        return e * ca.vertcat(math.sqrt(self.w_xy) * (mid[0:2] - g[0:2]), math.sqrt(self.w_theta) * (mid[2] - g[2]))

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        e = np.zeros((f.cap.steps, 1))
        e[f.n - 1] = 1.0
        return {"goal.target": np.asarray(f.goal, dtype=float), "goal.final": e}
