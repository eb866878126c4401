"""Scenes (format v1): start stance, goal, obstacles. Parsing and validation.

A scene is a JSON object (schema in ``stepopt/schemas/scene.schema.json``,
documented in ``docs/scene.md``)::

    {"version": 1,
     "start": {"left": {"x","y","theta"}, "right": {"x","y","theta"}},
     "goal": {"x","y","theta"}            # stance: midpoint of the last two soles, mean heading
           | {"hand": [x,y,z], "side": "right"|"left"},
     "obstacles": [{"type": "circle_hole"|"polygon_hole"|"bar"|"box", ...}],
     "foot": {"length", "width"},         # optional, default 0.24 × 0.14
     "first": "left"|"right"}             # optional: which foot steps first

All lengths [m], angles [rad], world frame, sole centres.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.errors import SceneError
from stepopt.footsteps.step import Side, number_field, pose_from_json
from stepopt.geometry.footprint import FootSize, footprints_overlap
from stepopt.geometry.obstacles import Bar, Box, CircleHole, Obstacle, PolygonHole

SCENE_VERSION = 1
MAX_OBSTACLES = 64
MAX_POLYGON_VERTICES = 32


@dataclass(frozen=True)
class StanceGoal:
    """Goal stance: midpoint ``(x, y)`` [m] of the last two soles and their mean heading ``theta`` [rad]."""

    x: float
    y: float
    theta: float

    @property
    def pose(self) -> np.ndarray:
        return np.array([self.x, self.y, self.theta])

    def to_json(self) -> dict:
        return {"x": self.x, "y": self.y, "theta": self.theta}


@dataclass(frozen=True)
class HandGoal:
    """Grasp goal: the gripper of ``side`` reaches ``point`` (x, y, z) [m]."""

    point: tuple[float, float, float]
    side: Side = "right"

    def to_json(self) -> dict:
        return {"hand": list(self.point), "side": self.side}


Goal = StanceGoal | HandGoal


@dataclass(frozen=True)
class Scene:
    """A validated planning problem."""

    left: np.ndarray
    right: np.ndarray
    goal: Goal
    obstacles: tuple[Obstacle, ...] = ()
    foot: FootSize = field(default_factory=FootSize)
    first: Side | None = None

    def start_pose(self, side: Side) -> np.ndarray:
        """Start pose of foot ``side``."""
        return self.left if side == "left" else self.right

    def with_goal(self, goal: Goal) -> Scene:
        """The same scene with another goal."""
        return Scene(self.left, self.right, goal, self.obstacles, self.foot, self.first)

    def with_obstacles(self, obstacles: tuple[Obstacle, ...]) -> Scene:
        """The same scene with other obstacles."""
        return Scene(self.left, self.right, self.goal, tuple(obstacles), self.foot, self.first)

    def to_json(self) -> dict:
        out: dict[str, Any] = {
            "version": SCENE_VERSION,
            "start": {"left": _pose_json(self.left), "right": _pose_json(self.right)},
            "goal": self.goal.to_json(),
            "obstacles": [o.to_json() for o in self.obstacles],
            "foot": self.foot.to_json(),
        }
        if self.first is not None:
            out["first"] = self.first
        return out


def _pose_json(p: np.ndarray) -> dict:
    return {"x": float(p[0]), "y": float(p[1]), "theta": float(p[2])}


def _num(obj: dict, key: str, field: str, positive: bool = False) -> float:
    """A finite number ``obj[key]`` (strictly positive if asked); :class:`SceneError` otherwise."""
    v = number_field(obj, key, field)
    if positive and v <= 0:
        raise SceneError(f"{field}.{key}", f"must be > 0, got {v}")
    return v


def _obj(v: Any, field: str) -> dict:
    if not isinstance(v, dict):
        raise SceneError(field, f"expected an object, got {type(v).__name__}")
    return v


def _convex_ccw(vertices: list[tuple[float, float]], field: str) -> tuple[tuple[float, float], ...]:
    """Check a polygon is simple, convex, non-degenerate; return it counter-clockwise.

    Shoelace area ``2A = Σ x_i y_{i+1} - x_{i+1} y_i`` (negative: clockwise, reversed),
    then every turn ``e_i × e_{i+1}`` of consecutive edges must be ``>= 0``. Plain
    Python: for a handful of vertices it is ten times faster than numpy (a service
    parses one scene per request).
    """
    v = list(vertices)
    n = len(v)
    area2 = sum(v[i][0] * v[(i + 1) % n][1] - v[(i + 1) % n][0] * v[i][1] for i in range(n))
    if abs(area2) < 1e-8:
        raise SceneError(field, "polygon has zero area")
    if area2 < 0:
        v.reverse()
    e = [(v[(i + 1) % n][0] - v[i][0], v[(i + 1) % n][1] - v[i][1]) for i in range(n)]
    if any(math.hypot(ex, ey) < 1e-9 for ex, ey in e):
        raise SceneError(field, "polygon has repeated vertices")
    if any(e[i][0] * e[(i + 1) % n][1] - e[i][1] * e[(i + 1) % n][0] < -1e-12 for i in range(n)):
        raise SceneError(field, "polygon must be convex (split a concave hole into convex polygon_holes)")
    return tuple(v)


def parse_obstacle(o: Any, field: str) -> Obstacle:
    """Parse one obstacle object; raise :class:`SceneError` naming the field."""
    o = _obj(o, field)
    kind = o.get("type")
    if kind == "circle_hole":
        return CircleHole(_num(o, "x", field), _num(o, "y", field), _num(o, "radius", field, True))
    if kind == "polygon_hole":
        verts = o.get("vertices")
        if not isinstance(verts, list) or not 3 <= len(verts) <= MAX_POLYGON_VERTICES:
            raise SceneError(f"{field}.vertices",
                             f"expected a list of 3 to {MAX_POLYGON_VERTICES} [x, y] pairs")
        pts = []
        for j, p in enumerate(verts):
            f = f"{field}.vertices[{j}]"
            if (not isinstance(p, list) or len(p) != 2
                    or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in p)):
                raise SceneError(f, "expected [x, y] numbers")
            if not all(math.isfinite(c) for c in p):
                raise SceneError(f, "must be finite")
            pts.append((float(p[0]), float(p[1])))
        return PolygonHole(_convex_ccw(pts, f"{field}.vertices"))
    if kind == "bar":
        bar = Bar(*(_num(o, k, field) for k in ("x0", "y0", "x1", "y1")), _num(o, "radius", field, True))
        if bar.length < 1e-6:
            raise SceneError(field, "bar ends coincide: give x0,y0 and x1,y1 apart")
        return bar
    if kind == "box":
        return Box(_num(o, "x", field), _num(o, "y", field), _num(o, "z", field),
                   _num(o, "sx", field, True), _num(o, "sy", field, True), _num(o, "sz", field, True),
                   _num(o, "yaw", field) if "yaw" in o else 0.0)
    raise SceneError(f"{field}.type",
                     f"unknown obstacle type {kind!r}; expected circle_hole, polygon_hole, bar or box")


def parse_goal(g: Any, field: str = "goal") -> Goal:
    """Parse a stance goal ``{"x","y","theta"}`` or a hand goal ``{"hand": [x,y,z], "side"}``."""
    g = _obj(g, field)
    if "hand" in g:
        h = g["hand"]
        if (not isinstance(h, list) or len(h) != 3
                or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in h)):
            raise SceneError(f"{field}.hand", "expected [x, y, z] numbers")
        if not all(math.isfinite(c) for c in h):
            raise SceneError(f"{field}.hand", "must be finite")
        side = g.get("side", "right")
        if side not in ("left", "right"):
            raise SceneError(f"{field}.side", f"must be 'left' or 'right', got {side!r}")
        return HandGoal((float(h[0]), float(h[1]), float(h[2])), side)
    p = pose_from_json(g, field)
    return StanceGoal(float(p[0]), float(p[1]), float(p[2]))


def parse_scene(obj: Any) -> Scene:
    """Validate a scene object (format v1) and return a :class:`Scene`.

    Raises:
        SceneError: naming the first offending field (JSON path) and what to change.
    """
    obj = _obj(obj, "scene")
    version = obj.get("version", SCENE_VERSION)
    if version != SCENE_VERSION or isinstance(version, bool):
        raise SceneError("version", f"unsupported scene version {version!r}; this planner reads version 1")
    start = _obj(obj.get("start"), "start") if "start" in obj else None
    if start is None:
        raise SceneError("start", "missing start stance {\"left\": pose, \"right\": pose}")
    for key in ("left", "right"):
        if key not in start:
            raise SceneError(f"start.{key}", "missing start pose")
    left = pose_from_json(start["left"], "start.left")
    right = pose_from_json(start["right"], "start.right")
    if "goal" not in obj:
        raise SceneError("goal", "missing goal: {\"x\",\"y\",\"theta\"} or {\"hand\": [x,y,z]}")
    goal = parse_goal(obj["goal"])
    foot = FootSize()
    if "foot" in obj:
        f = _obj(obj["foot"], "foot")
        foot = FootSize(_num(f, "length", "foot", True), _num(f, "width", "foot", True))
    obstacles_raw = obj.get("obstacles", [])
    if not isinstance(obstacles_raw, list):
        raise SceneError("obstacles", f"expected a list, got {type(obstacles_raw).__name__}")
    if len(obstacles_raw) > MAX_OBSTACLES:
        raise SceneError("obstacles", f"{len(obstacles_raw)} obstacles; at most {MAX_OBSTACLES}")
    obstacles = tuple(parse_obstacle(o, f"obstacles[{i}]") for i, o in enumerate(obstacles_raw))
    first = obj.get("first")
    if first is not None and first not in ("left", "right"):
        raise SceneError("first", f"must be 'left' or 'right', got {first!r}")
    if footprints_overlap(left, right, foot):
        raise SceneError("start", "start feet overlap: place the left and right soles apart")
    rel_y = -math.sin(right[2]) * (left[0] - right[0]) + math.cos(right[2]) * (left[1] - right[1])
    if rel_y <= 0:
        raise SceneError("start", "left foot is not to the left of the right foot")
    return Scene(left, right, goal, obstacles, foot, first)


def load_scene(path: str | Path) -> Scene:
    """Read and validate a scene file; raise :class:`SceneError` (field ``file``) on I/O or JSON errors."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise SceneError("file", f"cannot read {path}: {exc.strerror}") from None
    try:
        obj = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise SceneError("file", f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    return parse_scene(obj)


def _reject_constant(name: str) -> float:
    raise SceneError("file", f"{name} is not valid JSON; use finite numbers")
