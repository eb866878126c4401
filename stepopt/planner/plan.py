"""A footstep plan (format v1) and its solver statistics."""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Any

from stepopt.footsteps.step import Footstep
from stepopt.geometry.footprint import FootSize

PLAN_VERSION = 1


@dataclass(frozen=True)
class PlanStats:
    """How the plan was found.

    Attributes:
        solve_ms: Solver time of the run that produced the plan [ms].
        total_ms: Wall time of the whole planning call (search, solves, verification) [ms].
        iterations: Solver iterations of that run.
        solver: ``"sqp"`` or ``"ipopt"``.
        status: Solver return status.
        warm: Started from the previous solution.
        verified: Passed the exact-geometry check (always true for a returned plan).
        cost: Objective value.
        solves: Solver runs in this call (step-count search, fallbacks).
    """

    solve_ms: float
    total_ms: float
    iterations: int
    solver: str
    status: str
    warm: bool
    verified: bool
    cost: float
    solves: int

    def to_json(self) -> dict:
        return dict(self.__dict__)


@dataclass(frozen=True)
class Plan:
    """Footsteps to take, in order (not the start stance), with what is known about them."""

    footsteps: tuple[Footstep, ...]
    foot: FootSize
    stats: PlanStats
    goal_error_xy: float
    goal_error_theta: float
    committed: int = 0
    crossings: tuple[dict, ...] = ()
    min_feet_distance: float = float("nan")
    min_obstacle_distance: float = float("nan")
    extra: dict[str, Any] = field(default_factory=dict)

    def to_json(self) -> dict:
        out = {
            "version": PLAN_VERSION,
            "footsteps": [f.to_json() for f in self.footsteps],
            "foot": self.foot.to_json(),
            "stats": self.stats.to_json(),
            "goal_error": {"xy": self.goal_error_xy, "theta": self.goal_error_theta},
            "committed": self.committed,
            "crossings": list(self.crossings),
            "clearance": {"feet": _finite(self.min_feet_distance),
                          "obstacles": _finite(self.min_obstacle_distance)},
        }
        out.update(self.extra)
        return out


def _finite(v: float) -> float | None:
    return v if v == v and abs(v) != float("inf") else None
