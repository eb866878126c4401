"""Two constraints written as a user would, outside the library, with the planner's term API.

``docs/terms.md`` shows the same code. Each is a :class:`stepopt.nlp.term.Term`: its parameters, its
rows for one generic step (CasADi), its row bounds for a solve, and its exact check; the planner builds,
compiles, warm-starts and verifies it like the built-in terms.
"""

from __future__ import annotations

import math
from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
import shapely
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.se2 import midpose
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import StepSymbols, Term


class FacePoint(Term):
    """The final stance faces a point: its heading is within ``max_angle`` [rad] of the direction from
    the stance centre to ``point`` [m].

    One row per step, live on the final step ``n-1`` only (a per-solve bound): with the stance
    ``m = (p_{i-1} + p_i)/2``, heading ``h = (θ_{i-1} + θ_i)/2`` and ``u = point - m``,

        (cos h, sin h)·u - cos(max_angle) √(‖u‖² + ε²) ≥ 0.
    """

    name = "face"

    def __init__(self, point: NDArray[np.float64], max_angle: float = 0.3) -> None:
        self.point = np.asarray(point, dtype=float)
        self.max_angle = max_angle

    def key(self) -> tuple[Hashable, ...]:  # the point is a parameter: moving it rebuilds nothing
        return (*super().key(), self.max_angle)

    def shared_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"face.point": 2}

    def n_rows(self, cap: Capacity) -> int:
        return 1

    def rows(self, s: StepSymbols) -> ca.SX:
        m = 0.5 * (s.prev + s.pose)
        u = s.param("face.point") - m[0:2]
        return ca.cos(m[2]) * u[0] + ca.sin(m[2]) * u[1] - math.cos(self.max_angle) * ca.sqrt(ca.sumsqr(u) + 1e-6)

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        return {"face.point": self.point}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        lb = np.full((f.cap.steps, 1), -np.inf)
        lb[f.n - 1] = 0.0
        return lb, np.full((f.cap.steps, 1), np.inf)

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        feet = {"left": f.scene.left, "right": f.scene.right} | {st.side: st.pose for st in steps}
        m = midpose(feet["left"], feet["right"])
        u = self.point - m[:2]
        off = abs(math.atan2(math.sin(math.atan2(u[1], u[0]) - m[2]), math.cos(math.atan2(u[1], u[0]) - m[2])))
        return (
            []
            if off <= self.max_angle + 1e-6
            else [f"final stance heads {off:.3f} rad off the point {self.point.tolist()} (> {self.max_angle})"]
        )


class Corridor(Term):
    """Every footprint inside a convex polygon (a corridor, a walkway).

    The polygon's ``E`` edges are a parameter (``n_e·x ≤ c_e``, outward unit normals): the corridor can
    move without a rebuild. A sole of half extents ``(a, b)`` at ``(x, y, θ)`` is inside edge ``e`` when

        n_e·(x, y) + a |n_e·(cos θ, sin θ)| + b |n_e·(-sin θ, cos θ)| ≤ c_e      (|x| ≈ √(x² + ε²))
    """

    name = "corridor"

    def __init__(self, polygon: NDArray[np.float64]) -> None:
        self.polygon = np.asarray(polygon, dtype=float)  # ccw vertices (E×2)

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), len(self.polygon))

    def shared_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"corridor.edges": 3 * len(self.polygon)}

    def n_rows(self, cap: Capacity) -> int:
        return len(self.polygon)

    def rows(self, s: StepSymbols) -> ca.SX:
        E, (a, b), th = s.param("corridor.edges"), s.half_extents, s.pose[2]
        ex, ey = ca.vertcat(ca.cos(th), ca.sin(th)), ca.vertcat(-ca.sin(th), ca.cos(th))
        out = []
        for e in range(len(self.polygon)):
            n, c = E[3 * e : 3 * e + 2], E[3 * e + 2]
            out.append(
                c
                - ca.dot(n, s.pose[0:2])
                - a * ca.sqrt(ca.dot(n, ex) ** 2 + 1e-6)
                - b * ca.sqrt(ca.dot(n, ey) ** 2 + 1e-6)
            )
        return ca.vertcat(*out)

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        V = self.polygon
        d = np.roll(V, -1, axis=0) - V
        n = np.column_stack([d[:, 1], -d[:, 0]]) / np.linalg.norm(d, axis=1)[:, None]
        return {"corridor.edges": np.column_stack([n, np.sum(n * V, axis=1)]).reshape(-1)}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        lb = np.where(f.q_free()[:, None], 0.0, -np.inf) * np.ones((1, len(self.polygon)))
        return lb, np.full(lb.shape, np.inf)

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        corridor = shapely.Polygon(self.polygon).buffer(1e-6)
        soles = footprint_polygons(np.array([st.pose for st in steps]).reshape(-1, 3), f.foot)
        out = np.nonzero(~shapely.within(soles, corridor))[0]
        return [f"step {i} leaves the corridor" for i in out if i >= f.k]  # committed steps are not replanned
