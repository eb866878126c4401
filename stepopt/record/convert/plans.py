"""Plan replies and solve stats, read from the reply JSON (the library does not build wire messages).

The recorded request and reply are the wire protocol's payloads, built and parsed by the
app layer (``services/recording.py``). Here they are plain dicts: a reply is the plan
(format v1, ``stepopt/schemas/plan.schema.json``) with its ``request_id``, or an error
``{"error": {"code", "message", "field"}}``; the solve stats and the footstep drawing are
read from it, so they need neither the protocol nor the planner's internals (only the
names of the plan's ``stats`` fields: ``solve_ms``, ``total_ms``, ``iterations``,
``status``, ``built``, ``warm``).
"""

from __future__ import annotations

from collections.abc import Mapping
from typing import Any

from stepopt.errors import SceneError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.footprint import FootSize
from stepopt.record.convert.footsteps import footsteps_scene
from stepopt.record.foxglove import stamp


def reply_status(reply: Mapping[str, Any]) -> str:
    """``"ok"`` for a plan reply, else the reply's error code."""
    error = reply.get("error")
    return str(error.get("code", "internal")) if isinstance(error, Mapping) else "ok"


def reply_footsteps(reply: Mapping[str, Any]) -> tuple[tuple[Footstep, ...], FootSize, int]:
    """``(footsteps, sole size, committed count)`` of a plan reply.

    Raises:
        SceneError: not a plan reply, or a malformed footstep or sole size (the field named).
    """
    if reply_status(reply) != "ok":
        raise SceneError("reply", f"an error reply ({reply_status(reply)}) carries no footsteps")
    steps = tuple(
        Footstep.from_json(s, field=f"reply.footsteps[{i}]") for i, s in enumerate(reply.get("footsteps", ()))
    )
    foot = reply.get("foot") or {}
    try:
        size = FootSize(float(foot["length"]), float(foot["width"]))
    except (KeyError, TypeError, ValueError):
        raise SceneError("reply.foot", f"expected {{'length', 'width'}} [m], got {foot!r}") from None
    committed = int(reply.get("committed", 0))
    if not 0 <= committed <= len(steps):
        raise SceneError("reply.committed", f"{committed} committed steps of {len(steps)}")
    return steps, size, committed


def reply_footsteps_scene(t_ns: int, reply: Mapping[str, Any]) -> dict[str, Any]:
    """The footsteps of a plan reply as a ``foxglove.SceneUpdate`` (topic ``/stepopt/viz/footsteps``).

    Raises:
        SceneError: not a plan reply (see :func:`reply_footsteps`).
    """
    steps, foot, committed = reply_footsteps(reply)
    return footsteps_scene(t_ns, steps, foot, committed, str(reply.get("request_id", "")))


def solve_stats_message(
    t_ns: int, request_id: str, reply: Mapping[str, Any], wall_ms: float, built: int | None = None
) -> dict[str, Any]:
    """The solve stats of one planning call (topic ``/stepopt/plan/stats``), from its reply.

    Args:
        t_ns: Time of the reply [ns], on the recorder's clock.
        request_id: The request answered.
        reply: The reply payload: a plan (its ``stats`` are read) or an error.
        wall_ms: Wall time of the call [ms] (an error's ``solve_ms`` and ``total_ms``).
        built: NLPs built during the call, when the caller counted them; default the plan's
            ``stats.built`` (0 for an error).

    Raises:
        ValueError: ``built`` < 0.
    """
    if built is not None and built < 0:
        raise ValueError(f"built = {built}: the number of NLPs built during the call is >= 0")
    status = reply_status(reply)
    if status == "ok":
        s = reply.get("stats") or {}
        return {
            "timestamp": stamp(t_ns),
            "request_id": request_id,
            "status": "ok",
            "solve_ms": float(s.get("solve_ms", 0.0)),
            "total_ms": float(s.get("total_ms", wall_ms)),
            "iterations": int(s.get("iterations", 0)),
            "built": int(built if built is not None else s.get("built", 0)),
            "warm": bool(s.get("warm", False)),
            "steps": len(reply.get("footsteps", ())),
            "committed": int(reply.get("committed", 0)),
            "solver": str(s.get("solver", "")),
            "solver_status": str(s.get("status", "")),
        }
    return {
        "timestamp": stamp(t_ns),
        "request_id": request_id,
        "status": status,
        "solve_ms": float(wall_ms),
        "total_ms": float(wall_ms),
        "iterations": 0,
        "built": int(built or 0),
        "warm": False,
        "steps": 0,
        "committed": 0,
        "solver": "",
        "solver_status": "",
    }
