"""Obstacles on the ground, as the footprints see them.

Every obstacle has an exact ground shape (a shapely geometry, used to verify
plans) and a *rounded convex polygon* description ``(V, r)`` used inside the
NLP: the set of points within ``r`` [m] of the convex hull of the vertices
``V`` (m×2, counter-clockwise). This covers all kinds with one formula:

- circular hole: one vertex (the centre), ``r`` = radius;
- bar lying on the floor: two vertices (its ends), ``r`` = bar radius;
- convex polygon hole: its vertices, ``r = 0``;
- box (table, cabinet): the four corners of its ground footprint, ``r = 0``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from functools import cached_property

import numpy as np
import shapely
from numpy.typing import NDArray
from shapely.geometry import LineString, Point, Polygon
from shapely.geometry.base import BaseGeometry

from stepopt.geometry.se2 import rotation


@dataclass(frozen=True)
class CircleHole:
    """A circular hole of centre ``(x, y)`` [m] and ``radius`` [m]."""

    x: float
    y: float
    radius: float

    kind = "circle_hole"

    @cached_property
    def _shape(self) -> BaseGeometry:
        return Point(self.x, self.y)

    def ground_shape(self) -> BaseGeometry:
        """Exact core of the ground region (the centre point; the region is within ``radius`` of it)."""
        return self._shape

    @property
    def ground_radius(self) -> float:
        """Distance [m] added to :meth:`ground_shape` to get the exact region."""
        return self.radius

    def rounded_polygon(self) -> tuple[NDArray[np.float64], float]:
        return np.array([[self.x, self.y]]), self.radius

    def to_json(self) -> dict:
        return {"type": self.kind, "x": self.x, "y": self.y, "radius": self.radius}


@dataclass(frozen=True)
class PolygonHole:
    """A convex polygonal hole; ``vertices`` counter-clockwise [m]."""

    vertices: tuple[tuple[float, float], ...]

    kind = "polygon_hole"

    @cached_property
    def _shape(self) -> BaseGeometry:
        return Polygon(self.vertices)

    def ground_shape(self) -> BaseGeometry:
        """Exact ground region (the polygon)."""
        return self._shape

    @property
    def ground_radius(self) -> float:
        return 0.0

    def rounded_polygon(self) -> tuple[NDArray[np.float64], float]:
        return np.array(self.vertices, dtype=float), 0.0

    def to_json(self) -> dict:
        return {"type": self.kind, "vertices": [list(v) for v in self.vertices]}


@dataclass(frozen=True)
class Bar:
    """A cylindrical bar lying on the floor from ``(x0, y0)`` to ``(x1, y1)`` [m], radius [m].

    Its ground footprint is the segment buffered by ``radius``; footprints step
    over it, never on it.
    """

    x0: float
    y0: float
    x1: float
    y1: float
    radius: float

    kind = "bar"

    @cached_property
    def _shape(self) -> BaseGeometry:
        return LineString([(self.x0, self.y0), (self.x1, self.y1)])

    def ground_shape(self) -> BaseGeometry:
        """Exact core of the ground region (the axis segment; the region is within ``radius`` of it)."""
        return self._shape

    @property
    def ground_radius(self) -> float:
        return self.radius

    def rounded_polygon(self) -> tuple[NDArray[np.float64], float]:
        return np.array([[self.x0, self.y0], [self.x1, self.y1]]), self.radius

    @property
    def pose(self) -> NDArray[np.float64]:
        """Bar frame ``(x, y, θ)``: midpoint, x axis along the bar [m, rad]."""
        return np.array(
            [0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1),
             math.atan2(self.y1 - self.y0, self.x1 - self.x0)]
        )

    @property
    def length(self) -> float:
        """Bar length [m]."""
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    def to_json(self) -> dict:
        return {"type": self.kind, "x0": self.x0, "y0": self.y0, "x1": self.x1, "y1": self.y1,
                "radius": self.radius}


@dataclass(frozen=True)
class Box:
    """A box standing on the floor (table, cabinet): centre ``(x, y, z)``, size ``(sx, sy, sz)`` [m], ``yaw`` [rad].

    Footprints must stay off its ground footprint (the rotated ``sx × sy`` rectangle).
    """

    x: float
    y: float
    z: float
    sx: float
    sy: float
    sz: float
    yaw: float = 0.0

    kind = "box"

    def corners(self) -> NDArray[np.float64]:
        """Ground-footprint corners (4×2, counter-clockwise) [m]."""
        a, b = 0.5 * self.sx, 0.5 * self.sy
        local = np.array([[a, b], [-a, b], [-a, -b], [a, -b]])
        return local @ rotation(self.yaw).T + np.array([self.x, self.y])

    @cached_property
    def _shape(self) -> BaseGeometry:
        return Polygon(self.corners())

    def ground_shape(self) -> BaseGeometry:
        """Exact ground footprint (the rotated rectangle)."""
        return self._shape

    @property
    def ground_radius(self) -> float:
        return 0.0

    def rounded_polygon(self) -> tuple[NDArray[np.float64], float]:
        return self.corners(), 0.0

    def to_json(self) -> dict:
        return {"type": self.kind, "x": self.x, "y": self.y, "z": self.z, "sx": self.sx,
                "sy": self.sy, "sz": self.sz, "yaw": self.yaw}


Obstacle = CircleHole | PolygonHole | Bar | Box


def exact_distance(obstacle: Obstacle, shape: BaseGeometry) -> float:
    """Exact Euclidean distance [m] between an obstacle's ground region and a shape.

    ``d = dist(shape, core) - r`` where the core is the obstacle's point, segment or
    polygon and ``r`` its rounding radius; negative values are penetration bounds
    (0 when the shapes intersect and ``r = 0``).
    """
    return float(shapely.distance(obstacle.ground_shape(), shape)) - obstacle.ground_radius
