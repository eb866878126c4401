"""Self-collision of the footprints (the paper's eq. 8): footprints on the ground together stay apart.

``"consecutive"``: footprints ``i-1`` and ``i`` (the support and the landing swing foot,
``ground = (p0, p_1, …, p_N)``) are at least ``margins.feet`` apart, through the lateral-axis
bound :func:`~stepopt.geometry.smooth.consecutive_feet_separation` with the step's side
``σ_i`` a parameter. ``"all"``: every pair of footprints, as in the paper
(:func:`~stepopt.geometry.smooth.rect_rect_separation`). The exact check measures the
rectangles' distances.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence
from typing import Literal

import casadi as ca
import numpy as np
import shapely
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.smooth import consecutive_feet_separation, rect_rect_separation
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.symbols import Symbols
from stepopt.nlp.term import Term

TOL = 1e-6


class FeetSeparation(Term):
    """Footprints apart by ``margin`` [m]: consecutive ones, or every pair (see the module docstring)."""

    name = "feet"

    def __init__(self, margin: float, mode: Literal["consecutive", "all"] = "consecutive", k: float = 500.0) -> None:
        self.margin = margin
        self.mode = mode
        self.k = k

    def key(self) -> Hashable:
        return (*super().key(), self.mode, self.k)

    def _pairs(self, cap: Capacity) -> list[tuple[int, int]]:
        """Pairs ``(i, j)`` of ``ground`` indices kept apart."""
        n = cap.steps
        if self.mode == "all":
            return [(i, j) for i in range(n + 1) for j in range(i + 1, n + 1)]
        return [(i - 1, i) for i in range(1, n + 1)]

    def n_rows(self, cap: Capacity) -> int:
        return len(self._pairs(cap))

    def rows(self, s: Symbols) -> ca.SX:
        he = s.half_extents
        out = []
        for i, j in self._pairs(s.cap):
            if self.mode == "all":
                out.append(rect_rect_separation(s.ground(i), s.ground(j), he, self.k))  # type: ignore[arg-type]
            else:
                out.append(consecutive_feet_separation(s.ground(i), s.ground(j), he,  # type: ignore[arg-type]
                                                       s.side(j - 1), self.k))
        return ca.vertcat(*out)

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        pairs = self._pairs(f.cap)
        # live when the later footprint is an active step that is not committed
        lb = np.array([self.margin if f.k < j <= f.n else -np.inf for _, j in pairs])
        return lb, np.full(len(pairs), np.inf)

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        if not steps:
            return []
        ground = np.vstack([f.support, np.array([st.pose for st in steps])])
        polys = footprint_polygons(ground, f.foot)
        if self.mode == "all":
            ii, jj = np.triu_indices(len(ground), 1)
        else:
            ii = np.arange(len(ground) - 1)
            jj = ii + 1
        d = shapely.distance(polys[ii], polys[jj])
        return [f"footprints {i - 1} and {j - 1} are {dist:.4f} m apart (< {self.margin} m)"
                for i, j, dist in zip(ii, jj, d) if dist < self.margin - TOL]

    def min_distance(self, f: Formulation, steps: Sequence[Footstep]) -> float:
        """Smallest exact distance [m] between the footprints this term keeps apart."""
        if not steps:
            return float("inf")
        ground = np.vstack([f.support, np.array([st.pose for st in steps])])
        polys = footprint_polygons(ground, f.foot)
        ii, jj = (np.triu_indices(len(ground), 1) if self.mode == "all"
                  else (np.arange(len(ground) - 1), np.arange(1, len(ground))))
        return float(shapely.distance(polys[ii], polys[jj]).min())
