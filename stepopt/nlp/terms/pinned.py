"""Steps held at a world pose: the two steps that cross a bar follow it (the paper's Algorithm 1).

When a bar moves by ``T_y ⊕ T_{y0}⁻¹``, the crossing steps' targets move with it,
``x = T_y ⊕ T_{y0}⁻¹ ⊕ x0`` (:mod:`stepopt.footsteps.crossing`), and the rest is re-solved.
A pinned step's lifted pose is fixed by its bounds, ``p_i = x`` (its link ``q_i`` stays free:
the chain rows place it); the target heading is unwrapped near the seed's.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep
from stepopt.geometry.se2 import wrap_angle
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import Term

TOL = 1e-6


class PinnedStep(Term):
    """``p_i = target_i`` for the pinned steps of the formulation."""

    name = "pinned"

    def variable_bounds(self, f: Formulation, lbx: NDArray[np.float64], ubx: NDArray[np.float64]) -> None:
        off = 3 * f.cap.steps
        for i, target in f.pins.items():
            if f.k <= i < f.n:
                lbx[off + 3 * i : off + 3 * i + 3] = ubx[off + 3 * i : off + 3 * i + 3] = target

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        v = []
        for i, target in f.pins.items():
            if f.k <= i < len(steps):
                d = steps[i].pose - np.asarray(target)
                d[2] = wrap_angle(float(d[2]))
                if np.max(np.abs(d)) > TOL:
                    v.append(f"step {i} is off its pinned pose by {np.round(d, 6).tolist()}")
        return v
