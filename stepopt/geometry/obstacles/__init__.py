"""Obstacles on the ground, as the footprints see them: one kind per module, a registry by scene type.

Every obstacle has an exact ground shape (a shapely geometry, used to verify
plans) and a *rounded convex polygon* description ``(V, r)`` used inside the
NLP: the set of points within ``r`` [m] of the convex hull of the vertices
``V`` (m×2, counter-clockwise). This covers all kinds with one formula:

- circular hole (:mod:`.circle_hole`): one vertex (the centre), ``r`` = radius;
- bar lying on the floor (:mod:`.bar`): two vertices (its ends), ``r`` = bar radius;
- convex polygon hole (:mod:`.polygon_hole`): its vertices, ``r = 0``;
- box (table, cabinet; :mod:`.box`): the four corners of its ground footprint, ``r = 0``.

What a kind provides (parse, JSON, move, draw) is the :class:`ObstacleKind` protocol of
:mod:`.kind`; :func:`register_obstacle` adds a kind (see :mod:`.kind` for an example).
"""

from __future__ import annotations

import shapely
from shapely.geometry.base import BaseGeometry

from stepopt.geometry.obstacles.bar import Bar
from stepopt.geometry.obstacles.box import Box
from stepopt.geometry.obstacles.circle_hole import CircleHole
from stepopt.geometry.obstacles.kind import (
    ObstacleKind,
    obstacle_from_json,
    obstacle_kinds,
    register_obstacle,
    unregister_obstacle,
)
from stepopt.geometry.obstacles.polygon_hole import PolygonHole

Obstacle = CircleHole | PolygonHole | Bar | Box | ObstacleKind
"""Any obstacle: a built-in kind, or a registered one (anything with the :class:`ObstacleKind` protocol)."""


def exact_distance(obstacle: Obstacle, shape: BaseGeometry) -> float:
    """Exact Euclidean distance [m] between an obstacle's ground region and a shape.

    ``d = dist(shape, core) - r`` where the core is the obstacle's point, segment or
    polygon and ``r`` its rounding radius; negative values are penetration bounds
    (0 when the shapes intersect and ``r = 0``).
    """
    return float(shapely.distance(obstacle.ground_shape(), shape)) - obstacle.ground_radius


__all__ = [
    "Bar",
    "Box",
    "CircleHole",
    "Obstacle",
    "ObstacleKind",
    "PolygonHole",
    "exact_distance",
    "obstacle_from_json",
    "obstacle_kinds",
    "register_obstacle",
    "unregister_obstacle",
]
