"""Obstacle avoidance (the paper's eq. 9): every footprint stays off holes, boxes and bars.

Each step has ``K`` obstacle slots (:mod:`stepopt.nlp.slots`, per-step parameters): the formulate
stage puts the obstacles nearest to that step's seed there, each a rounded convex polygon of at
most ``M`` vertices (circle hole: its centre and radius; bar: its axis and radius; polygon hole
and box footprint: their vertices, split into pieces beyond ``M``). Rows, per step ``i`` and slot ``j``:

    sep_w(p_i, slot_ij) ≥ margin_ij

with :func:`~stepopt.geometry.smooth.rect_slot_separation`, a lower bound of the exact
distance. Empty slots and parked steps are parked rows. The exact check measures the
distance of every footprint to every obstacle of the scene (not only those in its slots):
a plan that went near an obstacle it was not given fails verification.
"""

from __future__ import annotations

import functools
from collections.abc import Hashable, Mapping, Sequence
from typing import Any

import casadi as ca
import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry.base import BaseGeometry

from stepopt.footsteps.step import Footstep, poses_of
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.smooth import rect_slot_separation
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.term import StepSymbols, Term

TOL = 1e-6


class ObstacleSeparation(Term):
    """Footprints off the obstacles in their slots; the exact check against every obstacle.

    Args:
        margin: Clearance of holes and boxes [m] (the exact check's).
        bar_margin: Clearance of bars [m].
        k: Sharpness of the smooth bounds [1/m].
        eps: Smoothing of ``|x|`` in the sole's support function.
    """

    name = "obstacles"

    def __init__(self, margin: float, bar_margin: float, k: float = 500.0, eps: float = 3e-3) -> None:
        self.margin = margin
        self.bar_margin = bar_margin
        self.k = k
        self.eps = eps

    def key(self) -> tuple[Hashable, ...]:
        return (*super().key(), self.k, self.eps)

    def step_parameters(self, cap: Capacity) -> Mapping[str, int]:
        return {"obstacles.slots": cap.obstacles * cap.slot_size}

    _memo: tuple[Formulation, Sequence[Footstep], NDArray[np.float64]] | None = None

    def n_rows(self, cap: Capacity) -> int:
        return cap.obstacles

    def rows(self, s: StepSymbols) -> ca.SX | None:
        cap = s.cap
        if cap.obstacles == 0:
            return None
        slots, z = s.param("obstacles.slots"), cap.slot_size
        return ca.vertcat(
            *[
                rect_slot_separation(s.pose, s.half_extents, slots[j * z : (j + 1) * z], cap.vertices, self.k, self.eps)
                for j in range(cap.obstacles)
            ]
        )

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        return {"obstacles.slots": np.asarray(f.slots, dtype=float).reshape(f.cap.steps, -1)}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        live = np.asarray(f.slot_active, dtype=bool) & f.p_free()[:, None]
        lb = np.where(live, f.slot_margin, -np.inf)
        return lb, np.full(lb.shape, np.inf)

    def margins(self, f: Formulation) -> NDArray[np.float64]:
        """The clearance of every obstacle of the scene [m]."""
        return np.array([self.bar_margin if isinstance(o, Bar) else self.margin for o in f.scene.obstacles])

    def distances(self, f: Formulation, steps: Sequence[Footstep]) -> NDArray[np.float64]:
        """Exact distances (steps × obstacles) [m] of the footprints to the scene's obstacles (the last
        result is kept: the check and the plan's statistics ask for the same steps)."""
        memo = self._memo
        if memo is not None and memo[0] is f and memo[1] is steps:
            return memo[2]
        obstacles = f.scene.obstacles
        if not steps or not obstacles:
            return np.zeros((len(steps), len(obstacles)))
        polys = footprint_polygons(poses_of(steps), f.foot)
        cores: NDArray[Any] = np.array([_ground_shape(o) for o in obstacles], dtype=object)  # type: ignore[arg-type]
        radii = np.array([o.ground_radius for o in obstacles])
        d = shapely.distance(polys[:, None], cores[None, :]) - radii[None, :]
        self._memo = (f, steps, d)
        return d

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        d = self.distances(f, steps)
        if d.size == 0:
            return []
        m = self.margins(f)
        return [
            f"step {i} is {d[i, k]:.4f} m from obstacles[{k}] ({f.scene.obstacles[k].kind}; margin {m[k]} m)"
            for i, k in zip(*np.nonzero(d < m[None, :] - TOL))
        ]


@functools.lru_cache(maxsize=4096)
def _ground_shape(o: Hashable) -> BaseGeometry:
    """The obstacle's ground core (shapely geometry, built once per obstacle value)."""
    return o.ground_shape()  # type: ignore[attr-defined]
