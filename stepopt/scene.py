"""Scenes (format v1): start stance, goal, obstacles. Parsing and validation.

A scene is a JSON object (schema in ``stepopt/schemas/scene.schema.json``,
documented in ``docs/scene.md``)::

    {"version": 1,
     "start": {"left": {"x","y","theta"}, "right": {"x","y","theta"}},
     "goal": {"x","y","theta"}            # stance: midpoint of the last two soles, mean heading
           | {"hand": [x,y,z], "side": "right"|"left"},
     "obstacles": [{"type": "circle_hole"|"polygon_hole"|"bar"|"box"|<a registered kind>, ...}],
     "foot": {"length", "width"},         # optional, default 0.24 × 0.14
     "first": "left"|"right"}             # optional: which foot steps first

All lengths [m], angles [rad], world frame, sole centres. Every key is checked: an unknown
one is an error that names it and suggests the nearest known key. Obstacle kinds are those
registered in :mod:`stepopt.geometry.obstacles`.
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.errors import SceneError
from stepopt.footsteps.step import Side, pose_from_json
from stepopt.geometry.footprint import FootSize, footprints_overlap
from stepopt.geometry.obstacles import Obstacle, obstacle_from_json
from stepopt.geometry.obstacles.kind import check_fields, number
from stepopt.geometry.obstacles.polygon_hole import MAX_VERTICES

SCENE_VERSION = 1
MAX_OBSTACLES = 64
MAX_POLYGON_VERTICES = MAX_VERTICES
SCENE_KEYS = ("version", "name", "description", "start", "goal", "obstacles", "foot", "first")
POSE_KEYS = ("x", "y", "theta")
HAND_GOAL_KEYS = ("hand", "side")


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


def _obj(v: Any, field: str) -> dict:
    if not isinstance(v, dict):
        raise SceneError(field, f"expected an object, got {type(v).__name__}")
    return v


def _pose(obj: Any, field: str) -> np.ndarray:
    """A pose ``{"x", "y", "theta"}`` with no other key."""
    check_fields(_obj(obj, field), POSE_KEYS, field, "a pose")
    return pose_from_json(obj, field)


def parse_obstacle(o: Any, field: str) -> Obstacle:
    """Parse one obstacle object by its ``type`` (the registered kinds); raise :class:`SceneError` naming the field."""
    return obstacle_from_json(o, field)


def parse_goal(g: Any, field: str = "goal") -> Goal:
    """Parse a stance goal ``{"x","y","theta"}`` or a hand goal ``{"hand": [x,y,z], "side"}``."""
    g = _obj(g, field)
    if "hand" in g:
        check_fields(g, HAND_GOAL_KEYS, field, "a hand goal")
        h = g["hand"]
        if (
            not isinstance(h, list)
            or len(h) != 3
            or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in h)
        ):
            raise SceneError(f"{field}.hand", "expected [x, y, z] numbers")
        if not all(math.isfinite(c) for c in h):
            raise SceneError(f"{field}.hand", "must be finite")
        side = g.get("side", "right")
        if side not in ("left", "right"):
            raise SceneError(f"{field}.side", f"must be 'left' or 'right', got {side!r}")
        return HandGoal((float(h[0]), float(h[1]), float(h[2])), side)
    check_fields(g, POSE_KEYS, field, "a stance goal")
    p = pose_from_json(g, field)
    return StanceGoal(float(p[0]), float(p[1]), float(p[2]))


def parse_scene(obj: Any, default_foot: FootSize | None = None) -> Scene:
    """Validate a scene object (format v1) and return a :class:`Scene`.

    Every object's keys are checked (an unknown key is an error naming it, with the nearest
    known key); :func:`validate_scene` also checks the JSON Schema (what files go through).

    Args:
        obj: The parsed JSON.
        default_foot: The sole when the scene gives no ``foot`` (default 0.24 × 0.14 m; a
            robot config's sole, see :func:`stepopt.robot.load_robot`).

    Raises:
        SceneError: naming the first offending field (JSON path) and what to change.
    """
    obj = _obj(obj, "scene")
    check_fields(obj, SCENE_KEYS, "", "a scene")
    version = obj.get("version", SCENE_VERSION)
    if version != SCENE_VERSION or isinstance(version, bool):
        raise SceneError("version", f"unsupported scene version {version!r}; this planner reads version 1")
    start = _obj(obj.get("start"), "start") if "start" in obj else None
    if start is None:
        raise SceneError("start", 'missing start stance {"left": pose, "right": pose}')
    check_fields(start, ("left", "right"), "start", "the start stance")
    for key in ("left", "right"):
        if key not in start:
            raise SceneError(f"start.{key}", "missing start pose")
    left = _pose(start["left"], "start.left")
    right = _pose(start["right"], "start.right")
    if "goal" not in obj:
        raise SceneError("goal", 'missing goal: {"x","y","theta"} or {"hand": [x,y,z]}')
    goal = parse_goal(obj["goal"])
    foot = default_foot or FootSize()
    if "foot" in obj:
        f = _obj(obj["foot"], "foot")
        check_fields(f, ("length", "width"), "foot", "the foot")
        foot = FootSize(number(f, "length", "foot", True), number(f, "width", "foot", True))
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


def validate_scene(obj: Any) -> None:
    """Check a scene object against the JSON Schema ``stepopt/schemas/scene.schema.json`` (with the
    registered obstacle kinds), then parse it (what a schema cannot tell: convex polygons, start soles
    apart).

    Raises:
        SceneError: the first violation, naming the field (an unknown key with the nearest known one).
    """
    from stepopt.scene_schema import validate_scene_json

    validate_scene_json(obj)
    parse_scene(obj)


def read_scene_json(path: str | Path) -> Any:
    """The JSON of a scene file (strict: no ``NaN``/``Infinity``); :class:`SceneError` (field ``file``) otherwise."""
    try:
        text = Path(path).read_text()
    except OSError as exc:
        raise SceneError("file", f"cannot read {path}: {exc.strerror}") from None
    try:
        obj = json.loads(text, parse_constant=_reject_constant)
    except json.JSONDecodeError as exc:
        raise SceneError("file", f"invalid JSON at line {exc.lineno} column {exc.colno}: {exc.msg}") from None
    return obj


def load_scene(path: str | Path, default_foot: FootSize | None = None) -> Scene:
    """Read a scene file, check it against the JSON Schema and parse it (see :func:`parse_scene`).

    Raises:
        SceneError: field ``file`` on I/O or JSON errors, else the offending field.
    """
    from stepopt.scene_schema import validate_scene_json

    obj = read_scene_json(path)
    validate_scene_json(obj)
    return parse_scene(obj, default_foot)


def _reject_constant(name: str) -> float:
    raise SceneError("file", f"{name} is not valid JSON; use finite numbers")
