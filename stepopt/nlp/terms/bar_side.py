"""Stepping over a bar: every footprint wholly on its side of each bar the plan crosses.

For a bar slot with axis point ``a``, unit normal ``n``, radius ``ρ`` and the side
``σ_bi = ±1`` of step ``i`` (``-σ_g`` before the crossing step, ``σ_g`` from it on):

    σ_bi n·(c_i - a) - h_i(σ_bi n) - ρ ≥ margin_bar

with ``h_i`` the support half-width of the sole along the normal
(:func:`~stepopt.geometry.smooth.half_plane_clearance`), so the whole rectangle is on that
side, clear of the bar. Unused slots and fixed steps are parked rows. The exact check
projects the sole corners on the normal.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep
from stepopt.geometry.smooth import half_plane_clearance
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import StepSymbols, Term

TOL = 1e-6
LINE = 5  # a (2), n (2), ρ


class BarSide(Term):
    """Footprints on their side of the crossed bars (see the module docstring).

    Args:
        margin: Clearance of the bar [m].
        eps: Smoothing of ``|x|`` in the sole's support function.
    """

    name = "bars"

    def __init__(self, margin: float, eps: float = 3e-3) -> None:
        self.margin = margin
        self.eps = eps

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.eps)

    def shared_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"bars.lines": LINE * cap.bars}

    def step_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"bars.sides": cap.bars}

    def n_rows(self, cap: Capacity) -> int:
        return cap.bars

    def rows(self, s: StepSymbols) -> ca.SX | None:
        B = s.cap.bars
        if B == 0:
            return None
        lines, sides = s.param("bars.lines"), s.param("bars.sides")
        out = []
        for b in range(B):
            a = (lines[LINE * b], lines[LINE * b + 1])
            sg = sides[b]
            n = (sg * lines[LINE * b + 2], sg * lines[LINE * b + 3])
            out.append(half_plane_clearance(s.pose, s.half_extents, a, n, self.eps) - lines[LINE * b + 4])
        return ca.vertcat(*out)

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        cap = f.cap
        lines = np.tile([1e3, 1e3, 1.0, 0.0, 0.0], cap.bars)  # unused slots: far away (rows parked)
        sides = np.ones((cap.steps, cap.bars))
        for b, c in enumerate(f.bars):
            lines[LINE * b : LINE * b + LINE] = [*c.point, *c.normal, c.radius]
            sides[:, b] = c.sides
        return {"bars.lines": lines, "bars.sides": sides}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        cap = f.cap
        lb = np.full((cap.steps, cap.bars), -np.inf)
        lb[f.p_free(), : len(f.bars)] = self.margin
        return lb, np.full(lb.shape, np.inf)

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        v: list[str] = []
        for c in f.bars:
            for i, st in enumerate(steps):
                corners = f.foot.corners(st.pose)
                clear = float(np.min(c.sides[i] * ((corners - c.point) @ c.normal))) - c.radius
                if clear < self.margin - TOL:
                    where = "before" if c.sides[i] != c.goal_side else "after"
                    v.append(
                        f"step {i} is not wholly on its side of obstacles[{c.obstacle}] (it lands {where} "
                        f"the bar; corner clearance {clear:.4f} m < {self.margin} m)"
                    )
        return v
