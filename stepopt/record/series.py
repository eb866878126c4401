"""A session as arrays and stepopt types: what the report's figures (and notebooks) plot.

:func:`load_series` reads a session once and returns a :class:`SessionSeries`. Times
``t`` are seconds since the session's first message (``log_time``), so every series
shares one axis; robot-state series also keep the walk's own time ``walk_t``.
"""

from __future__ import annotations

import json
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.errors import SceneError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Obstacle
from stepopt.record.errors import RecordingError
from stepopt.record.reader import RecordedMessage, SessionFile, open_session
from stepopt.record.topics import (
    EXECUTED_STEPS,
    OBSTACLES,
    PERCEIVED,
    PLAN_REPLY,
    PLAN_REQUEST,
    ROBOT_STATE,
    SOLVE_STATS,
)
from stepopt.scene import Scene, parse_obstacle, parse_scene


@dataclass(frozen=True)
class PlanEvent:
    """A reply that carried a plan: when [s], its request id, its footsteps, how many were committed."""

    t: float
    request_id: str
    footsteps: tuple[Footstep, ...]
    committed: int


@dataclass(frozen=True)
class StateSeries:
    """Robot state over time (K samples).

    Attributes:
        t: Session time (K,) [s]; walk_t: the walk's own time (K,) [s].
        com, com_planned: (K, 3) [m]. zmp, zmp_planned: (K, 2) [m] (zmp NaN where not valid).
        zmp_error: (K,) [m] (NaN where not valid).
        support_min, support_max: Support polygon bounds (K, 2) ``(x, y)`` [m] (NaN without support).
        last: The last state message (joint names and positions, base pose).
    """

    t: np.ndarray
    walk_t: np.ndarray
    com: np.ndarray
    com_planned: np.ndarray
    zmp: np.ndarray
    zmp_planned: np.ndarray
    zmp_error: np.ndarray
    support_min: np.ndarray
    support_max: np.ndarray
    last: dict[str, Any]


@dataclass(frozen=True)
class SessionSeries:
    """Everything the report plots.

    Attributes:
        path: The session file.
        session: Its ``stepopt.session`` metadata.
        t0: ``log_time`` of its first message [ns] (time origin of every ``t``).
        scenes: ``(t, request_id, scene)`` of each plan request, in order.
        plans: Replies that carried a plan, in order.
        obstacles: Obstacles as simulated: ``(t, obstacles)`` at each update (from their drawing's metadata).
        executed: Landed steps: ``(t, index, planned, measured)``, poses ``(x, y, θ)``.
        stats: Solve stats arrays: ``t``, ``solve_ms``, ``total_ms``, ``iterations``, ``built``, ``warm``, ``ok``.
        state: Robot state series, or ``None`` if the session has none.
        perceived_bar: Perceived bar centres ``(t (N,), xy (N, 2), obstacle index (N,))``, or ``None``.
        perception_t: Times of every perception frame, the bar seen or not (F,) [s].
        t_end: Time of the session's last message read [s].
    """

    path: Path
    session: dict[str, str]
    t0: int
    scenes: list[tuple[float, str, Scene]]
    plans: list[PlanEvent]
    obstacles: list[tuple[float, tuple[Obstacle, ...]]]
    executed: list[tuple[float, int, np.ndarray, np.ndarray, str]]
    stats: dict[str, np.ndarray] = field(default_factory=dict)
    state: StateSeries | None = None
    perceived_bar: tuple[np.ndarray, np.ndarray, np.ndarray] | None = None
    perception_t: np.ndarray = field(default_factory=lambda: np.zeros(0))
    t_end: float = 0.0


def _xy(d: dict[str, Any]) -> list[float]:
    return [float(d["x"]), float(d["y"])]


def _xyz(d: dict[str, Any]) -> list[float]:
    return [float(d["x"]), float(d["y"]), float(d["z"])]


def _pose(d: dict[str, Any]) -> np.ndarray:
    return np.array([float(d["x"]), float(d["y"]), float(d["theta"])])


def _state_series(msgs: list[RecordedMessage], t0: int) -> StateSeries | None:
    if not msgs:
        return None
    t = np.array([(m.log_time - t0) * 1e-9 for m in msgs])
    valid = np.array([bool(m.data["zmp_valid"]) for m in msgs])
    zmp = np.array([_xy(m.data["zmp"]) for m in msgs])
    zmp[~valid] = np.nan
    err = np.array([float(m.data["zmp_error"]) for m in msgs])
    err[~valid] = np.nan
    smin = np.full((len(msgs), 2), np.nan)
    smax = np.full((len(msgs), 2), np.nan)
    for i, m in enumerate(msgs):
        poly = np.array([_xy(p) for p in m.data["support"]]).reshape(-1, 2)
        if len(poly):
            smin[i], smax[i] = poly.min(axis=0), poly.max(axis=0)
    return StateSeries(
        t=t,
        walk_t=np.array([float(m.data["t"]) for m in msgs]),
        com=np.array([_xyz(m.data["com"]) for m in msgs]),
        com_planned=np.array([_xyz(m.data["com_planned"]) for m in msgs]),
        zmp=zmp,
        zmp_planned=np.array([_xy(m.data["zmp_planned"]) for m in msgs]),
        zmp_error=err,
        support_min=smin,
        support_max=smax,
        last=msgs[-1].data,
    )


def load_series(session: SessionFile | str | Path) -> SessionSeries:
    """Read the series of a session (finished or recovered).

    Raises:
        RecordingError: a recorded scene, plan or obstacle cannot be parsed.
    """
    s = session if isinstance(session, SessionFile) else open_session(session)
    topics = [
        PLAN_REQUEST.name,
        PLAN_REPLY.name,
        SOLVE_STATS.name,
        OBSTACLES.name,
        EXECUTED_STEPS.name,
        ROBOT_STATE.name,
        PERCEIVED.name,
    ]
    by = s.by_topic(topics)
    all_times = [m.log_time for ms in by.values() for m in ms]
    t0 = min(all_times) if all_times else 0

    def rel(m: RecordedMessage) -> float:  # [s] since the first message
        return (m.log_time - t0) * 1e-9

    try:
        scenes = [
            (rel(m), str(m.data.get("request_id", "")), parse_scene(m.data["scene"]))
            for m in by.get(PLAN_REQUEST.name, [])
        ]
        plans = [
            PlanEvent(
                rel(m),
                str(m.data.get("request_id", "")),
                tuple(Footstep.from_json(f) for f in m.data["footsteps"]),
                int(m.data.get("committed", 0)),
            )
            for m in by.get(PLAN_REPLY.name, [])
            if "footsteps" in m.data
        ]
        obstacles = []
        for m in by.get(OBSTACLES.name, []):
            found: list[tuple[int, Obstacle]] = []
            for e in m.data["entities"]:
                meta = {kv["key"]: kv["value"] for kv in e["metadata"]}
                if "obstacle" in meta:
                    found.append(
                        (int(meta.get("index", len(found))), parse_obstacle(json.loads(meta["obstacle"]), e["id"]))
                    )
            obstacles.append((rel(m), tuple(o for _, o in sorted(found, key=lambda p: p[0]))))
    except (SceneError, KeyError, json.JSONDecodeError) as e:
        raise RecordingError(f"{s.path}: a recorded scene, plan or obstacle cannot be read back: {e}") from None
    executed = [
        (rel(m), int(m.data["index"]), _pose(m.data["planned"]), _pose(m.data["measured"]), str(m.data["side"]))
        for m in by.get(EXECUTED_STEPS.name, [])
    ]
    st = by.get(SOLVE_STATS.name, [])
    stats = {
        "t": np.array([rel(m) for m in st]),
        "solve_ms": np.array([float(m.data["solve_ms"]) for m in st]),
        "total_ms": np.array([float(m.data["total_ms"]) for m in st]),
        "iterations": np.array([int(m.data["iterations"]) for m in st]),
        "built": np.array([int(m.data["built"]) for m in st]),
        "warm": np.array([bool(m.data["warm"]) for m in st]),
        "ok": np.array([m.data["status"] == "ok" for m in st]),
    }
    bars = [
        (rel(m), _xy(o["position"]), int(o["obstacle"]))
        for m in by.get(PERCEIVED.name, [])
        for o in m.data["objects"]
        if o["kind"] == "bar"
    ]
    perceived = None
    if bars:
        perceived = (np.array([b[0] for b in bars]), np.array([b[1] for b in bars]), np.array([b[2] for b in bars]))
    frames = np.array([rel(m) for m in by.get(PERCEIVED.name, [])])
    t_end = (max(all_times) - t0) * 1e-9 if all_times else 0.0
    return SessionSeries(
        s.path,
        s.session,
        t0,
        scenes,
        plans,
        obstacles,
        executed,
        stats,
        _state_series(by.get(ROBOT_STATE.name, []), t0),
        perceived,
        frames,
        t_end,
    )
