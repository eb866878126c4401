"""Level 2: body self-collision, pairs of body spheres kept apart (hands and elbows off the torso and thighs).

For a pair of spheres ``(s_a, r_a)``, ``(s_b, r_b)`` (centres in the frame of sole ``A``) and
``R = r_a + r_b + margin_self``, one row

    (‖s_a - s_b‖² - R²) / (2R) ≥ 0,

which has the sign of ``‖s_a - s_b‖ - R`` and its gradient at the boundary, without a square root.
The exact check measures the spheres' distances as Pinocchio places them.
"""

from __future__ import annotations

from collections.abc import Hashable, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.wholebody.config import BodyCapacity
from stepopt.wholebody.term import BodyFormulation, BodySymbols, BodyTerm, PostureCheck

TOL = 1e-6


class SelfCollision(BodyTerm):
    """Sphere pairs apart by ``margin`` [m] (see the module docstring).

    Args:
        pairs: ``((name_a, r_a), (name_b, r_b))`` [m] per pair.
        margin: Clearance between the spheres of a pair [m].
    """

    name = "self"
    level = 2

    def __init__(self, pairs: Sequence[tuple[tuple[str, float], tuple[str, float]]], margin: float) -> None:
        self.pairs = tuple(((str(a), float(ra)), (str(b), float(rb))) for (a, ra), (b, rb) in pairs)
        self.margin = margin

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.pairs, self.margin)

    def n_rows(self, cap: BodyCapacity) -> int:
        return len(self.pairs)

    def rows(self, b: BodySymbols) -> ca.SX | None:
        if not self.pairs:
            return None
        out = []
        for (a, ra), (c, rc) in self.pairs:
            R = ra + rc + self.margin
            d = b.frame.spheres[a] - b.frame.spheres[c]
            out.append((ca.sumsqr(d) - R * R) / (2.0 * R))
        return ca.vertcat(*out)

    def row_bounds(self, f: BodyFormulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        return np.zeros(len(self.pairs)), np.full(len(self.pairs), np.inf)

    def distances(self, check: PostureCheck) -> NDArray[np.float64]:
        """Distance [m] between the spheres of every pair."""
        return np.array(
            [float(np.linalg.norm(check.centres[a] - check.centres[c])) - ra - rc for (a, ra), (c, rc) in self.pairs]
        )

    def verify(self, check: PostureCheck) -> list[str]:
        d = self.distances(check)
        check.metrics["min_self_distance"] = float(d.min(initial=np.inf))
        return [
            f"self-collision: spheres {self.pairs[i][0][0]} and {self.pairs[i][1][0]} are {d[i] * 1e3:.1f} mm apart"
            for i in np.nonzero(d < self.margin - TOL)[0]
        ]
