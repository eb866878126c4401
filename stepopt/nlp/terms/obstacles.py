"""Obstacle avoidance (the paper's eq. 9): every footprint stays off holes, boxes and bars.

Each step has ``K`` obstacle slots (:mod:`stepopt.nlp.slots`): the formulate stage puts the
obstacles nearest to that step's seed there, each a rounded convex polygon of at most ``M``
vertices (circle hole: its centre and radius; bar: its axis and radius; polygon hole and
box footprint: their vertices). Rows, for every step ``i`` and slot ``j``:

    sep_w(p_i, slot_ij) ≥ margin_ij

with :func:`~stepopt.geometry.smooth.rect_slot_separation`, a lower bound of the exact
distance. Empty slots and parked steps are parked rows. The exact check measures the
distance of every footprint to every obstacle of the scene (not only those in its slots):
a plan that went near an obstacle it was not given fails verification.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
import shapely
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.smooth import rect_slot_separation
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.symbols import Symbols
from stepopt.nlp.term import Term

TOL = 1e-6


class ObstacleSeparation(Term):
    """Footprints off the obstacles in their slots; the exact check against every obstacle.

    Args:
        margin: Clearance of holes and boxes [m] (the exact check's).
        bar_margin: Clearance of bars [m].
        k: Sharpness of the smooth bounds [1/m].
    """

    name = "obstacles"

    def __init__(self, margin: float, bar_margin: float, k: float = 500.0) -> None:
        self.margin = margin
        self.bar_margin = bar_margin
        self.k = k

    def key(self) -> Hashable:
        return (*super().key(), self.k)

    def parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"obstacles.slots": cap.steps * cap.obstacles * cap.slot_size}

    def n_rows(self, cap: Capacity) -> int:
        return cap.steps * cap.obstacles

    def rows(self, s: Symbols) -> ca.SX | None:
        cap = s.cap
        if cap.obstacles == 0:
            return None
        slots = s.param("obstacles.slots")
        he = s.half_extents
        # One SX function per capacity, called per (step, slot): the expression is built once.
        pose, slot = ca.SX.sym("pose", 3), ca.SX.sym("slot", cap.slot_size)
        a, b = ca.SX.sym("a"), ca.SX.sym("b")
        sep = ca.Function("sep_slot", [pose, slot, a, b],
                          [rect_slot_separation(pose, (a, b), slot, cap.vertices, self.k)])
        out = []
        z = cap.slot_size
        for i in range(cap.steps):
            for j in range(cap.obstacles):
                o = (i * cap.obstacles + j) * z
                out.append(sep(s.pose(i), slots[o: o + z], he[0], he[1]))
        return ca.vertcat(*out)

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        return {"obstacles.slots": np.asarray(f.slots, dtype=float).reshape(-1)}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        live = np.asarray(f.slot_active, dtype=bool) & (np.arange(f.cap.steps) < f.n)[:, None]
        live[: f.k] = False  # committed steps are fixed
        lb = np.where(live, f.slot_margin, -np.inf).reshape(-1)
        return lb, np.full(lb.size, np.inf)

    def margins(self, f: Formulation) -> NDArray[np.float64]:
        """The clearance of every obstacle of the scene [m]."""
        return np.array([self.bar_margin if isinstance(o, Bar) else self.margin for o in f.scene.obstacles])

    def distances(self, f: Formulation, steps: Sequence[Footstep]) -> NDArray[np.float64]:
        """Exact distances (steps × obstacles) [m] of the footprints to the scene's obstacles."""
        obstacles = f.scene.obstacles
        if not steps or not obstacles:
            return np.zeros((len(steps), len(obstacles)))
        polys = footprint_polygons(np.array([st.pose for st in steps]), f.foot)
        cores = np.array([o.ground_shape() for o in obstacles], dtype=object)
        radii = np.array([o.ground_radius for o in obstacles])
        return shapely.distance(polys[:, None], cores[None, :]) - radii[None, :]

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        d = self.distances(f, steps)
        if d.size == 0:
            return []
        m = self.margins(f)
        return [f"step {i} is {d[i, k]:.4f} m from obstacles[{k}] ({f.scene.obstacles[k].kind}; margin {m[k]} m)"
                for i, k in zip(*np.nonzero(d < m[None, :] - TOL))]
