"""Lowest priority: small steps, and a final step in place (a least-squares cost).

    r_i = (√w_step + e_i (√(w_step + w_final) - √w_step)) (q_i - q̄_i),   q̄_i = (0, σ_i w_nom, 0)

``q̄_i`` is a step in place (the nominal stance width toward the swing side); ``e`` is the
one-hot final step, so the final step's weight is ``w_step + w_final``. Parked steps sit at
``q̄`` and add nothing.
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

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.w_step, self.w_final, self.width)

    def step_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"regularization.final": 1}

    def n_residuals(self, cap: Capacity) -> int:
        return 3

    def residuals(self, s: StepSymbols) -> ca.SX:
        e = s.param("regularization.final")
        a, b = math.sqrt(self.w_step), math.sqrt(self.w_step + self.w_final)
        return (a + e * (b - a)) * (s.q - ca.vertcat(0.0, s.side * self.width, 0.0))

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        e = np.zeros((f.cap.steps, 1))
        e[f.n - 1] = 1.0
        return {"regularization.final": e}
