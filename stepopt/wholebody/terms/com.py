"""Level 2: the centre of mass above the support polygon (balance of the final posture).

With the CoM ``c`` in the frame of sole ``A`` and sole ``B`` at ``(dx, dy)``, an auxiliary variable
``λ ∈ [0, 1]`` (``com.lam``) places the nearest point ``λ (dx, dy)`` of the segment between the
sole centres, and one row keeps the CoM's ground projection in a capsule of radius ``ρ`` around it:

    ρ - sqrt(‖c_xy - λ (dx, dy)‖² + ε²) ≥ 0,        ρ = w_sole / 2 - margin_com

Each sole contains the disc of its half width around its centre, so the support polygon (the
convex hull of both soles) contains the capsule of radius ``w_sole/2`` around the segment, and
the capsule of radius ``ρ`` lies inside it by at least ``margin_com``; ``sqrt(d² + ε²) ≥ d``
only adds to that. A tiny cost ``√w_λ (λ - 1/2)`` makes the solvers' Gauss–Newton model of ``λ``
definite (it is otherwise free along the segment). The exact check measures the CoM's ground
projection against the convex hull of both footprints (shapely).
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping

import casadi as ca
import numpy as np
import shapely
from numpy.typing import NDArray

from stepopt.geometry.exact import footprint_polygon
from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodyFormulation, BodySymbols, BodyTerm, PostureCheck

COM_EPS = 1e-4
"""[m] Smoothing of the CoM distance (conservative: ``sqrt(d² + ε²) ≥ d``)."""
TOL = 1e-6


def com_margin(check: PostureCheck) -> float:
    """Distance [m] of the CoM's ground projection inside the convex hull of both footprints (negative: outside)."""
    a, b = check.stance
    hull = shapely.convex_hull(shapely.union(footprint_polygon(a, check.foot), footprint_polygon(b, check.foot)))
    pt = shapely.Point(float(check.com[0]), float(check.com[1]))
    return float(hull.exterior.distance(pt)) * (1.0 if hull.contains(pt) else -1.0)


class ComInSupport(BodyTerm):
    """The CoM's ground projection in the support polygon (see the module docstring).

    Args:
        margin: Clearance from the support polygon's edge [m].
        segment_weight: Weight ``w_λ`` of ``(λ - 1/2)²``.
    """

    name = "com"
    level = 2
    cost_level = "lowest"  # the cost only regularises λ: it belongs with the posture, not with the balance

    def __init__(self, margin: float, segment_weight: float = 1e-4) -> None:
        self.margin = margin
        self.segment_weight = segment_weight

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.segment_weight)

    def variables(self, cap: BodyCapacity) -> Mapping[str, int]:
        return {"com.lam": 1}

    def parameters(self, cap: BodyCapacity) -> Mapping[str, int]:
        return {"com.radius": 1}

    def n_rows(self, cap: BodyCapacity) -> int:
        return 1

    def rows(self, b: BodySymbols) -> ca.SX:
        c, q, lam = b.frame.com, b.link, b.var("com.lam")
        return b.param("com.radius") - ca.sqrt((c[0] - lam * q[0]) ** 2 + (c[1] - lam * q[1]) ** 2 + COM_EPS**2)

    def n_residuals(self, cap: BodyCapacity) -> int:
        return 1

    def residuals(self, b: BodySymbols) -> ca.SX:
        return math.sqrt(self.segment_weight) * (b.var("com.lam") - 0.5)

    def values(self, f: BodyFormulation) -> Mapping[str, NDArray[np.float64]]:
        return {"com.radius": np.array([0.5 * f.foot.width - self.margin])}

    def row_bounds(self, f: BodyFormulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.zeros(1), np.full(1, np.inf)

    def variable_bounds(self, f: BodyFormulation, lbz: NDArray[np.float64], ubz: NDArray[np.float64]) -> None:
        sl = f.slices["com.lam"]
        lbz[sl], ubz[sl] = 0.0, 1.0

    def initial(self, f: BodyFormulation, z: NDArray[np.float64]) -> None:
        z[f.slices["com.lam"]] = 0.5

    def verify(self, check: PostureCheck) -> list[str]:
        m = check.metrics["com_margin"] = com_margin(check)
        if m < self.margin - TOL:
            return [f"CoM projection {m * 1e3:.1f} mm inside the support polygon (< margin {self.margin * 1e3:.0f} mm)"]
        return []
