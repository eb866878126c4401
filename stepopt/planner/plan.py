"""A plan (format v1): footsteps, solver statistics and, for hand goals, the final posture.

Plans stay typed in process (:class:`Plan`, :class:`WholeBodyResult`); JSON appears only at
the wire and on disk (:meth:`Plan.to_json`, :meth:`Plan.from_json`), with the layout of
``stepopt/schemas/plan.schema.json``.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields, replace
from typing import Any

import numpy as np

from stepopt.errors import SceneError
from stepopt.footsteps.step import Footstep, Side
from stepopt.geometry.footprint import FootSize

PLAN_VERSION = 1


@dataclass(frozen=True)
class PlanStats:
    """How the plan was found.

    Attributes:
        solve_ms: Solver time of the run that produced the plan [ms].
        total_ms: Wall time of the whole planning call (search, solves, verification) [ms].
        iterations: Solver iterations of that run.
        solver: Name of the solver that produced the plan (``"sqp"``, ``"ipopt"``, …).
        status: Solver return status.
        warm: Started from the previous solution.
        verified: Passed the exact-geometry check (always true for a returned plan).
        cost: Objective value.
        solves: Solver runs in this call (step-count search, fallbacks).
        built: NLPs built during this call (0 once the solvers are prepared).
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
    built: int = 0

    def to_json(self) -> dict[str, Any]:
        return {f.name: getattr(self, f.name) for f in fields(self)}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> PlanStats:
        """Read the ``stats`` object of a plan (missing optional fields take their defaults)."""
        return cls(
            solve_ms=float(obj.get("solve_ms", 0.0)),
            total_ms=float(obj.get("total_ms", 0.0)),
            iterations=int(obj.get("iterations", 0)),
            solver=str(obj.get("solver", "")),
            status=str(obj.get("status", "")),
            warm=bool(obj.get("warm", False)),
            verified=bool(obj.get("verified", False)),
            cost=float(obj.get("cost", math.nan)),
            solves=int(obj.get("solves", 1)),
            built=int(obj.get("built", 0)),
        )


@dataclass(frozen=True)
class PlanCrossing:
    """A bar the plan steps over: its index in the scene's obstacles and the two steps on either side."""

    obstacle: int
    steps: tuple[int, int]

    def to_json(self) -> dict[str, Any]:
        return {"obstacle": self.obstacle, "steps": list(self.steps)}


@dataclass(frozen=True)
class LevelStats:
    """One solver run of a whole-body solve (a cascade level, or the weighted sum).

    Attributes:
        status: Solver return status.
        iterations: Its iterations.
        solve_ms: Its wall time [ms].
        eval_ms: Time spent in the NLP function evaluations (FK, derivatives) [ms].
    """

    status: str
    iterations: int
    solve_ms: float
    eval_ms: float

    def to_json(self) -> dict[str, Any]:
        return {
            "status": self.status,
            "iterations": self.iterations,
            "solve_ms": self.solve_ms,
            "eval_ms": self.eval_ms,
        }


@dataclass(frozen=True)
class WholeBodyResult:
    """The final posture of a hand-goal plan and what it predicts.

    Attributes:
        posture: Joint angles of the final posture [rad], by joint name.
        base: Base placement at the final posture: xyz [m] and quaternion xyzw.
        hand: Predicted gripper position [m] (independent forward kinematics).
        hand_side: The grasping hand.
        target: The hand target [m].
        com: Predicted centre of mass [m].
        residuals: Residual of every task at the solution (``level2``, ``hand`` [m], ``posture``
            [rad], ``steps``, ...).
        mode: ``"weighted"`` or ``"cascade"``.
        levels: The solver runs.
        posture_check: The independent posture verification (hand error [m], CoM margin [m],
            box and self distances [m], exact collision distances).
    """

    posture: Mapping[str, float]
    base: tuple[float, ...]
    hand: tuple[float, float, float]
    hand_side: Side
    target: tuple[float, float, float]
    com: tuple[float, float, float]
    residuals: Mapping[str, float] = field(default_factory=dict)
    mode: str = "weighted"
    levels: tuple[LevelStats, ...] = ()
    posture_check: Mapping[str, Any] = field(default_factory=dict)

    @property
    def hand_error(self) -> float:
        """Distance [m] between the predicted gripper and the target."""
        return float(np.linalg.norm(np.subtract(self.hand, self.target)))

    def to_json(self) -> dict[str, Any]:
        return {
            "posture": dict(self.posture),
            "hand": list(self.hand),
            "hand_side": self.hand_side,
            "target": list(self.target),
            "com": list(self.com),
            "residuals": dict(self.residuals),
            "mode": self.mode,
            "levels": [lv.to_json() for lv in self.levels],
            "posture_check": dict(self.posture_check),
            "base": list(self.base),
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any]) -> WholeBodyResult:
        """Read the whole-body fields of a plan object.

        Raises:
            SceneError: a field is missing or has the wrong shape (named).
        """
        try:
            posture = {str(k): float(v) for k, v in obj["posture"].items()}
            base = tuple(float(v) for v in obj["base"])
            hand = _vec3(obj["hand"], "hand")
            target = _vec3(obj["target"], "target")
            com = _vec3(obj["com"], "com")
        except KeyError as exc:
            raise SceneError(f"plan.{exc.args[0]}", "missing in a whole-body plan") from None
        except (TypeError, ValueError, AttributeError) as exc:
            raise SceneError("plan", f"malformed whole-body fields: {exc}") from None
        if len(base) != 7:
            raise SceneError("plan.base", f"{len(base)} values, expected 7 (xyz, quaternion xyzw)")
        side = obj.get("hand_side", "right")
        if side not in ("left", "right"):
            raise SceneError("plan.hand_side", f"must be 'left' or 'right', got {side!r}")
        levels = tuple(
            LevelStats(
                str(lv.get("status", "")),
                int(lv.get("iterations", 0)),
                float(lv.get("solve_ms", 0.0)),
                float(lv.get("eval_ms", 0.0)),
            )
            for lv in obj.get("levels", ())
        )
        return cls(
            posture,
            base,
            hand,
            side,
            target,
            com,
            dict(obj.get("residuals", {})),
            str(obj.get("mode", "weighted")),
            levels,
            dict(obj.get("posture_check", {})),
        )


def _vec3(v: Any, name: str) -> tuple[float, float, float]:
    a = tuple(float(x) for x in v)
    if len(a) != 3:
        raise ValueError(f"{name} has {len(a)} values, expected 3")
    return a[0], a[1], a[2]


@dataclass(frozen=True)
class Plan:
    """Footsteps to take, in order (not the start stance), with what is known about them.

    Attributes:
        footsteps: The steps, committed ones first.
        foot: Sole rectangle.
        stats: How the plan was found.
        goal_error_xy: Distance [m] of the final stance to a stance goal, or of the predicted
            gripper to a hand target.
        goal_error_theta: Heading error [rad] of the final stance (0 for hand goals).
        committed: How many of the first footsteps were held fixed (already started).
        crossings: Bars stepped over.
        min_feet_distance: Smallest exact distance between footprints on the ground together [m].
        min_obstacle_distance: Smallest exact distance from a footprint to an obstacle [m]
            (``inf`` without obstacles).
        wholebody: The final posture, for a hand goal.
    """

    footsteps: tuple[Footstep, ...]
    foot: FootSize
    stats: PlanStats
    goal_error_xy: float
    goal_error_theta: float
    committed: int = 0
    crossings: tuple[PlanCrossing, ...] = ()
    min_feet_distance: float = math.inf
    min_obstacle_distance: float = math.inf
    wholebody: WholeBodyResult | None = None

    def with_committed(self, committed: tuple[Footstep, ...]) -> Plan:
        """The plan with ``committed`` steps put before its footsteps (``committed = len(committed)``)."""
        return replace(self, footsteps=tuple(committed) + self.footsteps, committed=len(committed))

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "version": PLAN_VERSION,
            "footsteps": [f.to_json() for f in self.footsteps],
            "foot": self.foot.to_json(),
            "stats": self.stats.to_json(),
            "goal_error": {"xy": self.goal_error_xy, "theta": self.goal_error_theta},
            "committed": self.committed,
            "crossings": [c.to_json() for c in self.crossings],
            "clearance": {"feet": _finite(self.min_feet_distance), "obstacles": _finite(self.min_obstacle_distance)},
        }
        if self.wholebody is not None:
            out.update(self.wholebody.to_json())
        return out

    @classmethod
    def from_json(cls, obj: Any) -> Plan:
        """Read a plan object (format v1, e.g. a planner service reply); unknown fields are ignored.

        Raises:
            SceneError: naming the first malformed field.
        """
        if not isinstance(obj, Mapping):
            raise SceneError("plan", f"expected an object, got {type(obj).__name__}")
        if obj.get("version", PLAN_VERSION) != PLAN_VERSION:
            raise SceneError("plan.version", f"unsupported plan version {obj.get('version')!r}; this reads 1")
        raw = obj.get("footsteps")
        if not isinstance(raw, list):
            raise SceneError("plan.footsteps", "expected a list of {side, x, y, theta}")
        steps = tuple(Footstep.from_json(s, f"plan.footsteps[{i}]") for i, s in enumerate(raw))
        foot_obj = obj.get("foot", {})
        foot = FootSize(float(foot_obj.get("length", 0.24)), float(foot_obj.get("width", 0.14)))
        goal_error = obj.get("goal_error", {})
        clearance = obj.get("clearance", {})
        crossings = tuple(
            PlanCrossing(int(c["obstacle"]), (int(c["steps"][0]), int(c["steps"][1]))) for c in obj.get("crossings", ())
        )
        wholebody = WholeBodyResult.from_json(obj) if "posture" in obj else None
        return cls(
            steps,
            foot,
            PlanStats.from_json(obj.get("stats", {})),
            float(goal_error.get("xy", math.nan)),
            float(goal_error.get("theta", math.nan)),
            int(obj.get("committed", 0)),
            crossings,
            _distance(clearance.get("feet")),
            _distance(clearance.get("obstacles")),
            wholebody,
        )


def _finite(v: float) -> float | None:
    return v if math.isfinite(v) else None


def _distance(v: Any) -> float:
    return math.inf if v is None else float(v)
