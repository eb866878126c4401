"""Obstacles drawn in 3D (holes, bars, boxes), each entity carrying the obstacle's JSON in its metadata.

The metadata (``{"obstacle": <scene JSON of the obstacle>, "index": "<i>"}``) lets a
reader (the report) recover the exact obstacle from the drawing: the topic is the
ground truth of where things were as the session went on.
"""

from __future__ import annotations

import json
import math
from collections.abc import Sequence
from typing import Any, TypedDict

from stepopt.geometry.obstacles import Bar, Box, CircleHole, Obstacle, PolygonHole
from stepopt.record import foxglove as fx

HOLE_DEPTH = 0.01
"""Thickness of the dark disc or plate that marks a hole [m] (drawn just below the floor)."""


class Primitives(TypedDict, total=False):
    """Primitive lists of an entity: the keyword arguments of :func:`stepopt.record.foxglove.entity` that draw."""

    cylinders: list[dict[str, Any]]
    cubes: list[dict[str, Any]]
    triangles: list[dict[str, Any]]
    lines: list[dict[str, Any]]


def bar_axis_quat(theta: float) -> dict[str, float]:
    """Orientation whose z axis is horizontal at heading ``θ`` [rad]: ``q = q_z(θ) q_y(π/2)``.

    ``q_z(θ) = (0, 0, s, c)``, ``q_y(π/2) = (0, a, 0, a)`` with ``s, c = sin θ/2, cos θ/2``,
    ``a = √½``; the product is ``(-s a, c a, s a, c a)`` (x, y, z, w).
    """
    s, c, a = math.sin(0.5 * theta), math.cos(0.5 * theta), math.sqrt(0.5)
    return fx.quat(-s * a, c * a, s * a, c * a)


def obstacle_primitives(o: Obstacle) -> Primitives:
    """The primitives drawing ``o`` (keyword arguments of :func:`stepopt.record.foxglove.entity`)."""
    if isinstance(o, CircleHole):
        return {
            "cylinders": [fx.cylinder(fx.pose(o.x, o.y, -0.5 * HOLE_DEPTH), 2.0 * o.radius, HOLE_DEPTH, fx.OBSTACLE)]
        }
    if isinstance(o, PolygonHole):
        return {
            "triangles": [fx.triangle_list(fx.fan(o.vertices, z=0.001), fx.OBSTACLE)],
            "lines": [fx.line(o.vertices, (0.0, 0.0, 0.0, 1.0), 0.01, fx.LINE_LOOP)],
        }
    if isinstance(o, Bar):
        x, y, theta = (float(v) for v in o.pose)
        p = {"position": fx.vec3(x, y, o.radius), "orientation": bar_axis_quat(theta)}
        return {"cylinders": [fx.cylinder(p, 2.0 * o.radius, o.length, fx.BAR)]}
    if isinstance(o, Box):
        return {"cubes": [fx.cube(fx.pose(o.x, o.y, o.z, o.yaw), (o.sx, o.sy, o.sz), fx.BOX)]}
    raise TypeError(f"cannot draw obstacle of type {type(o).__name__}: expected CircleHole, PolygonHole, Bar or Box")


def obstacles_scene(t_ns: int, obstacles: Sequence[Obstacle]) -> dict[str, Any]:
    """All ``obstacles`` as a ``foxglove.SceneUpdate`` (topic ``/stepopt/viz/obstacles``).

    Every earlier entity is deleted first, so the update is the whole current set
    (entity ``obstacle/<i>`` for obstacle ``i`` of the scene).
    """
    entities = [
        fx.entity(
            t_ns,
            f"obstacle/{i}",
            metadata={"obstacle": json.dumps(o.to_json()), "index": str(i)},
            **obstacle_primitives(o),
        )
        for i, o in enumerate(obstacles)
    ]
    return fx.scene_update(entities, deletions=[fx.delete_all(t_ns)])
