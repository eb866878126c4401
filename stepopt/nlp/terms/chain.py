"""The footstep chain: footprints are virtual links, ``p_i = p_{i-1} ⊕ q_i``, lifted as equalities.

With ``p_0`` the start support pose and ``q_i = (dx, dy, dθ)`` the pose of footprint ``i`` in
the frame of footprint ``i-1``, the world poses are the chain product of the links. The
NLP keeps both ``q`` and the poses ``p`` as variables, tied by the ``3N`` rows

    p_i - (p_{i-1} ⊕ q_i) = 0,   i = 1 … N,

so that every other constraint touches one or two footprints (sparse derivatives).
"""

from __future__ import annotations

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.geometry.se2 import compose
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.symbols import Symbols
from stepopt.nlp.term import Term


class Chain(Term):
    """``p_i = p_{i-1} ⊕ q_i`` for every step slot (parked ones too: they trail the last step)."""

    name = "chain"

    def n_rows(self, cap: Capacity) -> int:
        return 3 * cap.steps

    def rows(self, s: Symbols) -> ca.SX:
        return ca.vertcat(*[s.pose(i) - compose(s.ground(i), s.step(i)) for i in range(s.cap.steps)])

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        z = np.zeros(3 * f.cap.steps)
        return z, z.copy()
