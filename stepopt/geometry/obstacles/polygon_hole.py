"""A convex polygonal hole in the floor; its vertices [m], stored counter-clockwise."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from stepopt.errors import SceneError
from stepopt.geometry.obstacles.kind import check_fields, draw_region, register_obstacle, rotate_about

MAX_VERTICES = 32
STYLE: Mapping[str, Any] = {"color": "0.25", "alpha": 0.8, "lw": 0}


def convex_ccw(vertices: list[tuple[float, float]], field: str) -> tuple[tuple[float, float], ...]:
    """Check a polygon is simple, convex, non-degenerate; return it counter-clockwise.

    Shoelace area ``2A = Σ x_i y_{i+1} - x_{i+1} y_i`` (negative: clockwise, reversed),
    then every turn ``e_i × e_{i+1}`` of consecutive edges must be ``>= 0``. Plain
    Python: for a handful of vertices it is ten times faster than numpy (a service
    parses one scene per request).

    Raises:
        SceneError: zero area, repeated vertices or a concave polygon (field ``field``).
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


@register_obstacle
@dataclass(frozen=True)
class PolygonHole:
    """A convex polygonal hole; ``vertices`` counter-clockwise [m]; ``(V, r)`` = (the vertices, 0)."""

    vertices: tuple[tuple[float, float], ...]

    kind: ClassVar[str] = "polygon_hole"
    label: ClassVar[str] = "hole"
    schema: ClassVar[Mapping[str, Any] | None] = None  # scene.schema.json#/$defs/polygon_hole
    fields: ClassVar[tuple[str, ...]] = ("type", "vertices")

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

    def to_json(self) -> dict[str, Any]:
        return {"type": self.kind, "vertices": [list(v) for v in self.vertices]}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], field: str) -> PolygonHole:
        check_fields(obj, cls.fields, field, "a polygon_hole")
        verts = obj.get("vertices")
        if not isinstance(verts, list) or not 3 <= len(verts) <= MAX_VERTICES:
            raise SceneError(f"{field}.vertices", f"expected a list of 3 to {MAX_VERTICES} [x, y] pairs")
        pts = []
        for j, p in enumerate(verts):
            f = f"{field}.vertices[{j}]"
            if (
                not isinstance(p, list)
                or len(p) != 2
                or any(isinstance(c, bool) or not isinstance(c, (int, float)) for c in p)
            ):
                raise SceneError(f, "expected [x, y] numbers")
            if not all(math.isfinite(c) for c in p):
                raise SceneError(f, "must be finite")
            pts.append((float(p[0]), float(p[1])))
        return cls(convex_ccw(pts, f"{field}.vertices"))

    def moved(self, dx: float, dy: float, dtheta: float) -> PolygonHole:
        """Turned by ``dtheta`` about the mean of its vertices, then translated by ``(dx, dy)``."""
        V = np.array(self.vertices, dtype=float)
        W = rotate_about(V, V.mean(axis=0), dtheta) + np.array([dx, dy])
        return PolygonHole(tuple((float(x), float(y)) for x, y in W))

    def draw(self, ax: Any, **style: Any) -> Any:
        return draw_region(ax, self.ground_shape(), STYLE, style)
