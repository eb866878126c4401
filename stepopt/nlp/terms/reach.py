"""Reachability of every step (the paper's eq. 7): box bounds on ``q_i`` and the coupled reach.

``q_i = (dx, dy, dθ)`` of step ``i`` lies in the box of its side (:meth:`StepBounds.box`:
a left step lands left of its support, a right step right of it; a step over a bar may
be ``dx_max_crossing`` long, the steps beside it at most ``dx_max_beside_bar``), and, when
coupled, a leg is not at full length and full width at once, and turning shortens it:

    dx_i / L_i + (σ_i dy_i - w_nom) / (w_max - w_nom) ≤ 1
    dx_i / L_i ± dθ_i / dθ_out ≤ c_turn                       (L_i the step's reach)

The box is put on the variables (per solve); the couplings are rows with ``1/L_i`` a
parameter. Committed steps are fixed by their bounds, parked steps (``i ≥ n``) to a step in
place ``(0, σ_i w_nom, 0)``, which repeats the final stance.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.bounds import StepBounds
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.step import Footstep, other_side
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.symbols import Symbols
from stepopt.nlp.term import Term

TOL = 1e-6  # bounds and couplings hold to this in the exact check


class Reach(Term):
    """Step bounds, coupled reach, committed and parked steps (see the module docstring)."""

    name = "reach"

    def __init__(self, bounds: StepBounds) -> None:
        self.bounds = bounds

    def key(self) -> Hashable:
        b = self.bounds
        return (*super().key(), b.coupled, b.width_nominal, b.width_max, b.dtheta_out, b.turn_coupling)

    def parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"reach.inv": cap.steps}

    def n_rows(self, cap: Capacity) -> int:
        return 3 * cap.steps if self.bounds.coupled else 0

    def rows(self, s: Symbols) -> ca.SX | None:
        if not self.bounds.coupled:
            return None
        b = self.bounds
        inv = s.param("reach.inv")
        out = []
        for i in range(s.cap.steps):
            dx, dy, dth = s.step(i)[0], s.step(i)[1], s.step(i)[2]
            along = dx * inv[i]
            out += [along + (s.side(i) * dy - b.width_nominal) / (b.width_max - b.width_nominal),
                    along + dth / b.dtheta_out, along - dth / b.dtheta_out]
        return ca.vertcat(*out)

    def _reach(self, f: Formulation, i: int) -> float:
        return self.bounds.dx_max_crossing if i in f.long_steps else self.bounds.dx_max

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        return {"reach.inv": np.array([1.0 / self._reach(f, i) for i in range(f.cap.steps)])}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m = self.n_rows(f.cap)
        lb, ub = np.full(m, -np.inf), np.full(m, np.inf)
        if m:
            live = np.zeros(f.cap.steps, dtype=bool)
            live[f.k: f.n] = True  # committed steps are fixed, parked ones in place
            c = self.bounds.turn_coupling
            ub.reshape(-1, 3)[live] = [1.0, c, c]
        return lb, ub

    def variable_bounds(self, f: Formulation, lbx: NDArray[np.float64], ubx: NDArray[np.float64]) -> None:
        N, b = f.cap.steps, self.bounds
        for i in range(N):
            sl = slice(3 * i, 3 * i + 3)
            if i >= f.n:
                nominal = b.nominal(f.sides[i])
                lbx[sl] = ubx[sl] = nominal
                continue
            lo, hi = b.box(f.sides[i], crossing=i in f.long_steps)
            if i in f.step_dx_max:
                hi = hi.copy()
                hi[0] = min(hi[0], f.step_dx_max[i])
            lbx[sl], ubx[sl] = lo, hi
        if f.k:
            q_c = relative_parameters(f.support, f.committed)
            lbx[: 3 * f.k] = ubx[: 3 * f.k] = q_c

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        v: list[str] = []
        if not steps:
            return v
        b = self.bounds
        side = steps[0].side
        for i, st in enumerate(steps):
            if st.side != side:
                v.append(f"step {i}: side {st.side}, expected {side} (feet alternate)")
            side = other_side(st.side)
        G = np.vstack([f.support, np.array([st.pose for st in steps])])
        c, s = np.cos(G[:-1, 2]), np.sin(G[:-1, 2])
        d = G[1:, :2] - G[:-1, :2]
        Q = np.column_stack([c * d[:, 0] + s * d[:, 1], -s * d[:, 0] + c * d[:, 1],
                             np.arctan2(np.sin(G[1:, 2] - G[:-1, 2]), np.cos(G[1:, 2] - G[:-1, 2]))])
        for i, st in enumerate(steps):
            lo, hi = b.box(st.side, crossing=i in f.long_steps)
            if i in f.step_dx_max:
                hi = hi.copy()
                hi[0] = min(hi[0], f.step_dx_max[i])
            if np.any(Q[i] < lo - TOL) or np.any(Q[i] > hi + TOL):
                v.append(f"step {i}: relative step {np.round(Q[i], 4).tolist()} outside bounds "
                         f"[{np.round(lo, 3).tolist()}, {np.round(hi, 3).tolist()}]")
            if b.coupled:
                cross = i in f.long_steps
                cw = b.coupling(st.side, Q[i], crossing=cross)
                if cw > 1.0 + TOL:
                    v.append(f"step {i}: relative step {np.round(Q[i], 4).tolist()} is too long and too wide "
                             f"at once (coupled reach {cw:.3f} > 1)")
                t = b.turn_coupling_value(Q[i], crossing=cross)
                if t > b.turn_coupling + TOL:
                    v.append(f"step {i}: relative step {np.round(Q[i], 4).tolist()} turns too much for its "
                             f"length ({t:.3f} > {b.turn_coupling})")
        return v
