"""The footstep chain: footprints are virtual links, ``p_i = p_{i-1} ⊕ q_i``, lifted as equalities.

With ``p_0`` the start support pose and ``q_i = (dx, dy, dθ)`` the pose of footprint ``i`` in
the frame of footprint ``i-1``, the world poses are the chain product of the links. The
NLP keeps both ``q`` and the poses ``p`` as variables, tied by three rows per step

    p_i - (p_{i-1} ⊕ q_i) = 0,

so that every other constraint touches one or two footprints (sparse derivatives). The
real-time solver eliminates the poses again with these rows (a triangular solve).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.geometry.se2 import compose
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import StepSymbols, Term


class Chain(Term):
    """``p_i = p_{i-1} ⊕ q_i`` for the active steps (committed and parked ones are fixed: rows parked)."""

    name = "chain"

    def n_rows(self, cap: Capacity) -> int:
        return 3

    def rows(self, s: StepSymbols) -> ca.SX:
        return s.pose - compose(s.prev, s.q)

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        lb, ub = np.full((f.cap.steps, 3), -np.inf), np.full((f.cap.steps, 3), np.inf)
        live = f.q_free() | f.p_free()  # committed and parked steps are fixed through and through
        lb[live] = ub[live] = 0.0
        return lb, ub
