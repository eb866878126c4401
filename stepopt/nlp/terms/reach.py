"""Reachability of every step (the paper's eq. 7): box bounds on ``q_i`` and the coupled reach.

``q_i = (dx, dy, dθ)`` of step ``i`` lies in the box of its side (:meth:`StepBounds.box`:
a left step lands left of its support, a right step right of it; a step over a bar may
be ``dx_max_crossing`` long, the steps beside it at most ``dx_max_beside_bar``), and, when
coupled, a leg is not at full length and full width at once, and turning shortens it:

    dx_i / L_i + (σ_i dy_i - w_nom) / (w_max - w_nom) ≤ 1
    dx_i / L_i ± dθ_i / dθ_out ≤ c_turn                       (L_i the step's reach)

The box is put on the variables (per solve); the couplings are rows with ``1/L_i`` a
per-step parameter. Committed steps are fixed by their bounds, parked steps (``i ≥ n``) to a step
in place ``q̄_i = (0, σ_i w_nom, 0)`` (the poses of both are fixed by the problem's packing).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.bounds import StepBounds
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.step import Footstep, other_side, poses_of
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import StepSymbols, Term

TOL = 1e-6  # bounds and couplings hold to this in the exact check


class Reach(Term):
    """Step bounds, coupled reach, committed and parked steps (see the module docstring)."""

    name = "reach"

    def __init__(self, bounds: StepBounds) -> None:
        self.bounds = bounds

    def key(self) -> tuple[Hashable, ...]:
        b = self.bounds
        return (*super().key(), b.coupled, b.width_nominal, b.width_max, b.dtheta_out)

    def step_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"reach.inv": 1}

    def n_rows(self, cap: Capacity) -> int:
        return 3 if self.bounds.coupled else 0

    def rows(self, s: StepSymbols) -> ca.SX | None:
        if not self.bounds.coupled:
            return None
        b = self.bounds
        dx, dy, dth = s.q[0], s.q[1], s.q[2]
        along = dx * s.param("reach.inv")
        return ca.vertcat(
            along + (s.side * dy - b.width_nominal) / (b.width_max - b.width_nominal),
            along + dth / b.dtheta_out,
            along - dth / b.dtheta_out,
        )

    def _reach(self, f: Formulation, i: int) -> float:
        return self.bounds.dx_max_crossing if i in f.long_steps else self.bounds.dx_max

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        return {"reach.inv": np.array([[1.0 / self._reach(f, i)] for i in range(f.cap.steps)])}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        m = self.n_rows(f.cap)
        lb, ub = np.full((f.cap.steps, m), -np.inf), np.full((f.cap.steps, m), np.inf)
        if m:
            c = self.bounds.turn_coupling
            ub[f.q_free()] = [1.0, c, c]  # committed steps are fixed, parked ones in place
        return lb, ub

    def variable_bounds(self, f: Formulation, lbx: NDArray[np.float64], ubx: NDArray[np.float64]) -> None:
        N, b = f.cap.steps, self.bounds
        lo, hi = self._boxes(f)
        parked = np.arange(N) >= f.n
        nominal = np.where(f.side_signs[:, None] > 0, b.nominal("left"), b.nominal("right"))
        lo[parked] = hi[parked] = nominal[parked]
        lbx[: 3 * N] = lo.reshape(-1)
        ubx[: 3 * N] = hi.reshape(-1)
        if f.k:
            lbx[: 3 * f.k] = ubx[: 3 * f.k] = relative_parameters(f.support, f.committed)

    def _boxes(self, f: Formulation, n: int | None = None) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The step box ``(lo, hi)`` (n×3) of every step of its side, crossing and beside-bar limits."""
        b = self.bounds
        n = f.cap.steps if n is None else n
        left = f.side_signs[:n] > 0
        lo = np.where(left[:, None], [b.dx_min, b.width_min, -b.dtheta_in], [b.dx_min, -b.width_max, -b.dtheta_out])
        hi = np.where(left[:, None], [b.dx_max, b.width_max, b.dtheta_out], [b.dx_max, -b.width_min, b.dtheta_in])
        for i in f.long_steps:
            if 0 <= i < n:
                hi[i, 0] = b.dx_max_crossing
        for i, dx in f.step_dx_max.items():
            if 0 <= int(i) < n:
                hi[int(i), 0] = min(hi[int(i), 0], dx)
        return lo, hi

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        v: list[str] = []
        if not steps:
            return v
        b = self.bounds
        n = len(steps)
        sides = [st.side for st in steps]
        for i in range(1, n):
            if sides[i] == sides[i - 1]:
                v.append(f"step {i}: side {sides[i]}, expected {other_side(sides[i - 1])} (feet alternate)")
        G = np.vstack([f.support, poses_of(steps)])
        Q = relative_parameters(G[0], G[1:]).reshape(n, 3)
        left = np.array([s == "left" for s in sides])
        cross = np.array([i in f.long_steps for i in range(n)])
        reach = np.where(cross, b.dx_max_crossing, b.dx_max)
        lo = np.where(left[:, None], [b.dx_min, b.width_min, -b.dtheta_in], [b.dx_min, -b.width_max, -b.dtheta_out])
        hi = np.where(left[:, None], [0.0, b.width_max, b.dtheta_out], [0.0, -b.width_min, b.dtheta_in])
        hi[:, 0] = reach
        for i, dx in f.step_dx_max.items():
            if int(i) < n:
                hi[i, 0] = min(hi[i, 0], dx)
        out = np.any((lo - TOL > Q) | (hi + TOL < Q), axis=1)
        if b.coupled:
            sgn = np.where(left, 1.0, -1.0)
            cw = Q[:, 0] / reach + (sgn * Q[:, 1] - b.width_nominal) / (b.width_max - b.width_nominal)
            tc = Q[:, 0] / reach + np.abs(Q[:, 2]) / b.dtheta_out
        for i in map(int, np.nonzero(out | ((cw > 1.0 + TOL) | (tc > b.turn_coupling + TOL) if b.coupled else out))[0]):
            q = np.round(Q[i], 4).tolist()
            if out[i]:
                v.append(
                    f"step {i}: relative step {q} outside bounds "
                    f"[{np.round(lo[i], 3).tolist()}, {np.round(hi[i], 3).tolist()}]"
                )
            if b.coupled and cw[i] > 1.0 + TOL:
                v.append(
                    f"step {i}: relative step {q} is too long and too wide at once (coupled reach {cw[i]:.3f} > 1)"
                )
            if b.coupled and tc[i] > b.turn_coupling + TOL:
                v.append(f"step {i}: relative step {q} turns too much for its length ({tc[i]:.3f} > {b.turn_coupling})")
        return v
