"""Stepping over a bar: every footprint wholly on its side of each bar the plan crosses.

For a bar slot with axis point ``a``, unit normal ``n``, radius ``ρ`` and the side
``σ_bi = ±1`` of step ``i`` (``-σ_g`` before the crossing step, ``σ_g`` from it on):

    σ_bi n·(c_i - a) - h_i(σ_bi n) - ρ ≥ margin_bar

with ``h_i`` the support half-width of the sole along the normal
(:func:`~stepopt.geometry.smooth.half_plane_clearance`), so the whole rectangle is on that
side, clear of the bar. Unused slots and parked steps are parked rows. The exact check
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
from stepopt.nlp.symbols import Symbols
from stepopt.nlp.term import Term

TOL = 1e-6
SLOT = 5  # a (2), n (2), ρ


class BarSide(Term):
    """Footprints on their side of the crossed bars (see the module docstring)."""

    name = "bars"

    def __init__(self, margin: float) -> None:
        self.margin = margin

    def key(self) -> Hashable:
        return super().key()

    def parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"bars.lines": SLOT * cap.bars, "bars.sides": cap.bars * cap.steps}

    def n_rows(self, cap: Capacity) -> int:
        return cap.bars * cap.steps

    def rows(self, s: Symbols) -> ca.SX | None:
        cap = s.cap
        if cap.bars == 0:
            return None
        lines, sides = s.param("bars.lines"), s.param("bars.sides")
        he = s.half_extents
        out = []
        for b in range(cap.bars):
            a = (lines[SLOT * b], lines[SLOT * b + 1])
            n = (lines[SLOT * b + 2], lines[SLOT * b + 3])
            rho = lines[SLOT * b + 4]
            for i in range(cap.steps):
                sg = sides[b * cap.steps + i]
                out.append(half_plane_clearance(s.pose(i), he, a, (sg * n[0], sg * n[1])) - rho)  # type: ignore[arg-type]
        return ca.vertcat(*out)

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        cap = f.cap
        lines = np.tile([1e3, 1e3, 1.0, 0.0, 0.0], cap.bars)  # unused slots: far away (rows parked)
        sides = np.ones(cap.bars * cap.steps)
        for b, c in enumerate(f.bars):
            lines[SLOT * b: SLOT * b + SLOT] = [*c.point, *c.normal, c.radius]
            sides[b * cap.steps: (b + 1) * cap.steps] = c.sides
        return {"bars.lines": lines, "bars.sides": sides}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        cap = f.cap
        lb = np.full((cap.bars, cap.steps), -np.inf)
        lb[: len(f.bars), f.k: f.n] = self.margin
        return lb.reshape(-1), np.full(lb.size, np.inf)

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        v: list[str] = []
        for c in f.bars:
            for i, st in enumerate(steps):
                corners = f.foot.corners(st.pose)
                clear = float(np.min(c.sides[i] * ((corners - c.point) @ c.normal))) - c.radius
                if clear < self.margin - TOL:
                    where = "before" if c.sides[i] != c.goal_side else "after"
                    v.append(f"step {i} is not wholly on its side of obstacles[{c.obstacle}] (it lands {where} "
                             f"the bar; corner clearance {clear:.4f} m < {self.margin} m)")
        return v
