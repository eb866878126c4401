"""Lowest priority: small steps, and a final step in place (a cost).

    J_reg = w_step Σ_i ‖q_i - q̄_i‖² + w_final ‖q_n - q̄_n‖²,   q̄_i = (0, σ_i w_nom, 0)

``q̄_i`` is a step in place (the nominal stance width toward the swing side); the final
step ``n`` is picked by a one-hot parameter. Parked steps sit at ``q̄`` and add nothing.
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


class StepRegularization(Term):
    """Small steps and a final step in place (see the module docstring).

    Args:
        w_step: Weight of every step's deviation from a step in place.
        w_final: Extra weight of the final step's.
        width: Nominal stance width ``w_nom`` [m].
    """

    name = "regularization"

    def __init__(self, w_step: float, w_final: float, width: float) -> None:
        self.w_step = w_step
        self.w_final = w_final
        self.width = width

    def key(self) -> Hashable:
        return (*super().key(), self.w_step, self.w_final, self.width)

    def parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"regularization.final": cap.steps}

    def cost(self, s: Symbols) -> ca.SX:
        final = s.param("regularization.final")
        total = 0
        for i in range(s.cap.steps):
            d = s.step(i) - ca.vertcat(0.0, s.side(i) * self.width, 0.0)
            total += (self.w_step + self.w_final * final[i]) * ca.sumsqr(d)
        return total

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        final = np.zeros(f.cap.steps)
        final[f.n - 1] = 1.0
        return {"regularization.final": final}
