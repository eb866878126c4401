"""Scripted scene changes: a person moving things while the robot walks.

An EVENTS file is a JSON list (or ``{"events": [...]}``) of timed changes::

    [{"t": 5.0,  "goal": {"x": 2.0, "y": 0.3, "theta": 0.0}},
     {"t": 12.0, "move": {"obstacle": 2, "dx": 0.15, "dy": 0.0, "dtheta": 0.0}}]

- ``t``: simulation time [s] at which the change happens (>= 0);
- ``goal``: the new goal, as in a scene (a stance ``{"x","y","theta"}`` or a
  hand target ``{"hand": [x, y, z], "side"}``);
- ``move``: obstacle ``obstacle`` (index in the scene's ``obstacles``) is
  translated by ``(dx, dy)`` [m] and turned by ``dtheta`` [rad] about its
  centre (defaults 0).

:func:`apply_event` gives the changed :class:`~stepopt.scene.Scene`;
:class:`EventScript` hands out the events that are due as time advances.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from stepopt.errors import SceneError
from stepopt.geometry.obstacles import Obstacle
from stepopt.scene import Goal, Scene, parse_goal


class EventsError(SceneError):
    """An EVENTS script is malformed; ``field`` is the JSON path (``events[1].move.dx``)."""

    def to_json(self) -> dict:
        return {"error": {"code": "invalid_events", "field": self.field, "message": self.message}}


@dataclass(frozen=True)
class Move:
    """Translate obstacle ``obstacle`` by ``(dx, dy)`` [m] and turn it by ``dtheta`` [rad] about its centre."""

    obstacle: int
    dx: float = 0.0
    dy: float = 0.0
    dtheta: float = 0.0

    def to_json(self) -> dict:
        return {"obstacle": self.obstacle, "dx": self.dx, "dy": self.dy, "dtheta": self.dtheta}


@dataclass(frozen=True)
class Event:
    """One scripted change at time ``t`` [s]: a new ``goal`` or a ``move``."""

    t: float
    goal: Goal | None = None
    move: Move | None = None

    def to_json(self) -> dict:
        out: dict[str, Any] = {"t": self.t}
        if self.goal is not None:
            out["goal"] = self.goal.to_json()
        if self.move is not None:
            out["move"] = self.move.to_json()
        return out


def _number(obj: dict, key: str, field: str, default: float | None = None) -> float:
    if key not in obj:
        if default is None:
            raise EventsError(f"{field}.{key}", "missing number")
        return default
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)) or not math.isfinite(v):
        raise EventsError(f"{field}.{key}", f"expected a finite number, got {v!r}")
    return float(v)


def parse_events(obj: Any, scene: Scene | None = None) -> tuple[Event, ...]:
    """Validate an EVENTS object; return the events sorted by time (stable).

    Args:
        obj: A list of events, or ``{"events": [...]}``.
        scene: If given, obstacle indices are checked against it.

    Raises:
        EventsError: naming the first offending field.
    """
    if isinstance(obj, dict) and "events" in obj:
        obj = obj["events"]
    if not isinstance(obj, list):
        raise EventsError("events", f"expected a list of events, got {type(obj).__name__}")
    out = []
    for i, e in enumerate(obj):
        f = f"events[{i}]"
        if not isinstance(e, dict):
            raise EventsError(f, f"expected an object {{t, goal | move}}, got {type(e).__name__}")
        t = _number(e, "t", f)
        if t < 0.0:
            raise EventsError(f"{f}.t", f"must be >= 0 s, got {t}")
        unknown = sorted(set(e) - {"t", "goal", "move"})
        if unknown:
            raise EventsError(f, f"unknown key(s) {unknown}; an event has t and goal or move")
        if ("goal" in e) == ("move" in e):
            raise EventsError(f, "give exactly one of 'goal' or 'move'")
        if "goal" in e:
            try:
                goal = parse_goal(e["goal"], f"{f}.goal")
            except SceneError as exc:
                raise EventsError(exc.field, exc.message) from None
            out.append(Event(t, goal=goal))
            continue
        m = e["move"]
        if not isinstance(m, dict):
            raise EventsError(f"{f}.move", "expected {obstacle, dx, dy, dtheta}")
        k = m.get("obstacle")
        if isinstance(k, bool) or not isinstance(k, int) or k < 0:
            raise EventsError(f"{f}.move.obstacle", f"expected an obstacle index >= 0, got {k!r}")
        if scene is not None and k >= len(scene.obstacles):
            raise EventsError(f"{f}.move.obstacle", f"the scene has {len(scene.obstacles)} obstacles; no index {k}")
        unknown = sorted(set(m) - {"obstacle", "dx", "dy", "dtheta"})
        if unknown:
            raise EventsError(f"{f}.move", f"unknown key(s) {unknown}; a move has obstacle, dx, dy, dtheta")
        mv = Move(
            k,
            _number(m, "dx", f"{f}.move", 0.0),
            _number(m, "dy", f"{f}.move", 0.0),
            _number(m, "dtheta", f"{f}.move", 0.0),
        )
        out.append(Event(t, move=mv))
    return tuple(sorted(out, key=lambda ev: ev.t))


def load_events(path: str | Path, scene: Scene | None = None) -> tuple[Event, ...]:
    """Read and validate an EVENTS file (see :func:`parse_events`)."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise EventsError("file", f"cannot read {path}: {exc.strerror}") from None
    try:
        obj = json.loads(text)
    except json.JSONDecodeError as exc:
        raise EventsError("file", f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    return parse_events(obj, scene)


def moved(obstacle: Obstacle, move: Move) -> Obstacle:
    """``obstacle`` turned by ``dtheta`` about its centre, then translated by ``(dx, dy)``.

    Centre: the circle centre, the bar midpoint, the box centre, the polygon's vertex mean
    (each kind's :meth:`~stepopt.geometry.obstacles.Obstacle.moved`).
    """
    if not callable(getattr(obstacle, "moved", None)):
        raise EventsError("move", f"cannot move an obstacle of kind {type(obstacle).__name__}")
    return obstacle.moved(move.dx, move.dy, move.dtheta)


def apply_event(scene: Scene, event: Event) -> Scene:
    """The scene after ``event`` (pure; the start stance is kept)."""
    if event.goal is not None:
        return scene.with_goal(event.goal)
    assert event.move is not None
    k = event.move.obstacle
    if k >= len(scene.obstacles):
        raise EventsError("move.obstacle", f"the scene has {len(scene.obstacles)} obstacles; no index {k}")
    obs = list(scene.obstacles)
    obs[k] = moved(obs[k], event.move)
    return scene.with_obstacles(tuple(obs))


class EventScript:
    """Hands out scripted events as simulation time passes.

    Example::

        script = EventScript(load_events("bar.events.json", scene))
        for ev in script.due(t):          # each event once, in time order
            scene = apply_event(scene, ev)
    """

    def __init__(self, events: tuple[Event, ...] = ()) -> None:
        self.events = tuple(sorted(events, key=lambda ev: ev.t))
        self._next = 0

    def due(self, t: float) -> list[Event]:
        """Events with ``event.t <= t`` [s] not handed out before."""
        out = []
        while self._next < len(self.events) and self.events[self._next].t <= t + 1e-9:
            out.append(self.events[self._next])
            self._next += 1
        return out

    @property
    def pending(self) -> int:
        """Number of events not handed out yet."""
        return len(self.events) - self._next

    @property
    def last_time(self) -> float:
        """Time of the last event [s] (0 without events)."""
        return self.events[-1].t if self.events else 0.0
