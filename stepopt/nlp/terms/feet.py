"""Self-collision of the footprints (the paper's eq. 8): footprints on the ground together stay apart.

Consecutive footprints ``i-1`` and ``i`` (the support and the landing swing foot,
``p_{-1} = p0`` the start support) are at least ``margins.feet`` apart, through the lateral-axis
bound :func:`~stepopt.geometry.smooth.consecutive_feet_separation` with the step's side
``σ_i``. The exact check measures the rectangles' distances: of consecutive footprints, or of
every pair (``self_collision = "all"``, the paper's eq. 8 — the NLP keeps consecutive ones
apart, the exact check refuses a plan whose later foot lands on an earlier footprint).
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Literal

import casadi as ca
import numpy as np
import shapely
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep, poses_of
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.smooth import consecutive_feet_separation
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import StepSymbols, Term

TOL = 1e-6


class FeetSeparation(Term):
    """Footprints apart by ``margin`` [m] (see the module docstring).

    Args:
        margin: Exact distance kept between footprints [m].
        mode: ``"consecutive"`` or ``"all"`` (exact check of every pair).
        k: Sharpness of the smooth bound [1/m].
        eps: Smoothing of ``|x|`` in the sole's support function.
    """

    name = "feet"

    def __init__(
        self, margin: float, mode: Literal["consecutive", "all"] = "consecutive", k: float = 500.0, eps: float = 3e-3
    ) -> None:
        self.margin = margin
        self.mode = mode
        self.k = k
        self.eps = eps

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.k, self.eps)

    def n_rows(self, cap: Capacity) -> int:
        return 1

    def rows(self, s: StepSymbols) -> ca.SX:
        return consecutive_feet_separation(s.prev, s.pose, s.half_extents, s.side, self.k, self.eps)

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        N = f.cap.steps
        pf = f.p_free()
        prev_free = np.concatenate([[False], pf[:-1]])
        live = (pf | prev_free) & f.active()
        lb = np.where(live, self.margin, -np.inf).reshape(N, 1)
        return lb, np.full((N, 1), np.inf)

    _memo: tuple[Formulation, Sequence[Footstep], tuple[NDArray, NDArray, NDArray]] | None = None

    def _pairs(self, n_ground: int) -> tuple[NDArray[np.int_], NDArray[np.int_]]:
        if self.mode == "all":
            return np.triu_indices(n_ground, 1)
        ii = np.arange(n_ground - 1)
        return ii, ii + 1

    def distances(self, f: Formulation, steps: Sequence[Footstep]) -> tuple[NDArray, NDArray, NDArray]:
        """``(i, j, d)``: exact distances [m] of the footprint pairs this term checks (``ground`` indices;
        the last result is kept: the check and the plan's statistics ask for the same steps)."""
        memo = self._memo
        if memo is not None and memo[0] is f and memo[1] is steps:
            return memo[2]
        ground = np.vstack([f.support, poses_of(steps)])
        polys = footprint_polygons(ground, f.foot)
        ii, jj = self._pairs(len(ground))
        out = (ii, jj, shapely.distance(polys[ii], polys[jj]))
        self._memo = (f, steps, out)
        return out

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        if not steps:
            return []
        ii, jj, d = self.distances(f, steps)
        return [
            f"footprints {i - 1} and {j - 1} are {dist:.4f} m apart (< {self.margin} m)"
            for i, j, dist in zip(ii, jj, d)
            if dist < self.margin - TOL
        ]

    def min_distance(self, f: Formulation, steps: Sequence[Footstep]) -> float:
        """Smallest exact distance [m] between the footprints this term keeps apart."""
        if not steps:
            return float("inf")
        return float(self.distances(f, steps)[2].min())
