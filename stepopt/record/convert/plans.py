"""Plan requests, replies and solve stats, as the planner sees them (wire protocol v1).

The recorded request and reply are the protocol's payloads themselves
(:mod:`services.protocol.messages`), so a session holds exactly what went over the wire
and replay parses them as the service does.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from typing import Any

from stepopt.errors import InfeasibleError, SceneError, StepoptError
from stepopt.footsteps.step import Footstep
from stepopt.planner.plan import Plan
from services.protocol.messages import ErrorCode, PlanRequest, ProtocolError, error_message, plan_reply
from stepopt.record.foxglove import stamp
from stepopt.scene import Scene


def plan_request_message(scene: Scene | Mapping[str, Any], committed: Sequence[Footstep], request_id: str, *,
                         client_id: str | None = None, timeout_ms: float | None = None) -> dict[str, Any]:
    """The request ``plan(scene, committed)`` as its wire payload, with ``request_id``.

    ``scene`` is a :class:`~stepopt.scene.Scene` or already its JSON (format v1).
    """
    scene_json = scene.to_json() if isinstance(scene, Scene) else dict(scene)
    return PlanRequest(scene_json, tuple(s.to_json() for s in committed), request_id, client_id,
                       timeout_ms).to_json()


def plan_reply_message(plan: Plan, request_id: str, plan_ms: float | None = None) -> dict[str, Any]:
    """The OK reply carrying ``plan`` (format v1) for ``request_id``; ``plan_ms`` [ms] the call's wall time."""
    return plan_reply(plan.to_json(), request_id, plan_ms)


def error_code(error: StepoptError) -> str:
    """The protocol error code of a planning failure (as the planner service maps it)."""
    if isinstance(error, ProtocolError):
        return error.code
    if isinstance(error, SceneError):
        return ErrorCode.INVALID_REQUEST
    if isinstance(error, InfeasibleError):
        return ErrorCode.INFEASIBLE
    return ErrorCode.INTERNAL


def error_reply_message(error: StepoptError, request_id: str) -> dict[str, Any]:
    """The error reply for a failed planning call ``request_id``, as the planner service words it."""
    if isinstance(error, ProtocolError):
        return error_message(error.code, error.message, error.field, request_id)
    if isinstance(error, InfeasibleError):
        return error_message(ErrorCode.INFEASIBLE, error.reason, "", request_id)
    if isinstance(error, SceneError):
        field = error.field if error.field.startswith("committed") else f"scene.{error.field}"
        return error_message(ErrorCode.INVALID_REQUEST, error.message, field, request_id)
    return error_message(ErrorCode.INTERNAL, f"planner raised {type(error).__name__}: {error}", "", request_id)


def reply_status(reply: Mapping[str, Any]) -> str:
    """``"ok"`` for a plan reply, else the reply's error code."""
    error = reply.get("error")
    return str(error.get("code", "internal")) if isinstance(error, Mapping) else "ok"


def solve_stats_message(t_ns: int, request_id: str, outcome: Plan | StepoptError, wall_ms: float,
                        built: int = 0) -> dict[str, Any]:
    """The solve stats of one planning call (topic ``/stepopt/plan/stats``).

    Args:
        t_ns: Time of the reply [ns], on the recorder's clock.
        request_id: The request answered.
        outcome: The plan, or the error the planner raised.
        wall_ms: Wall time of the call [ms] (the plan's own ``total_ms`` is used for a plan).
        built: NLPs built during the call (``len(cache)`` after minus before); 0 if all were cached.
    """
    if built < 0:
        raise ValueError(f"built = {built}: the number of NLPs built during the call is >= 0")
    if isinstance(outcome, Plan):
        s = outcome.stats
        return {"timestamp": stamp(t_ns), "request_id": request_id, "status": "ok", "solve_ms": float(s.solve_ms),
                "total_ms": float(s.total_ms), "iterations": int(s.iterations), "built": int(built),
                "warm": bool(s.warm), "steps": len(outcome.footsteps), "committed": int(outcome.committed),
                "solver": str(s.solver), "solver_status": str(s.status)}
    return {"timestamp": stamp(t_ns), "request_id": request_id, "status": error_code(outcome),
            "solve_ms": float(wall_ms), "total_ms": float(wall_ms), "iterations": 0, "built": int(built),
            "warm": False, "steps": 0, "committed": 0, "solver": "", "solver_status": ""}
