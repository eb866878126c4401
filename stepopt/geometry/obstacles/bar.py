"""A cylindrical bar lying on the floor, stepped over when it lies across the way."""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LineString
from shapely.geometry.base import BaseGeometry

from stepopt.errors import SceneError
from stepopt.geometry.obstacles.kind import check_fields, draw_region, number, register_obstacle, rotate_about

STYLE: Mapping[str, Any] = {"color": "#ff7f0e", "alpha": 0.85, "lw": 0}


@register_obstacle
@dataclass(frozen=True)
class Bar:
    """A cylindrical bar lying on the floor from ``(x0, y0)`` to ``(x1, y1)`` [m], radius [m].

    Its ground footprint is the segment buffered by ``radius``; footprints step
    over it, never on it. ``(V, r)`` = (its two ends, ``radius``).
    """

    x0: float
    y0: float
    x1: float
    y1: float
    radius: float

    kind: ClassVar[str] = "bar"
    label: ClassVar[str] = "bar"
    schema: ClassVar[Mapping[str, Any] | None] = None  # scene.schema.json#/$defs/bar
    fields: ClassVar[tuple[str, ...]] = ("type", "x0", "y0", "x1", "y1", "radius")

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
            [0.5 * (self.x0 + self.x1), 0.5 * (self.y0 + self.y1), math.atan2(self.y1 - self.y0, self.x1 - self.x0)]
        )

    @property
    def length(self) -> float:
        """Bar length [m]."""
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    def to_json(self) -> dict[str, Any]:
        return {"type": self.kind, "x0": self.x0, "y0": self.y0, "x1": self.x1, "y1": self.y1, "radius": self.radius}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], field: str) -> Bar:
        check_fields(obj, cls.fields, field, "a bar")
        bar = cls(
            number(obj, "x0", field),
            number(obj, "y0", field),
            number(obj, "x1", field),
            number(obj, "y1", field),
            number(obj, "radius", field, positive=True),
        )
        if bar.length < 1e-6:
            raise SceneError(field, "bar ends coincide: give x0,y0 and x1,y1 apart")
        return bar

    def moved(self, dx: float, dy: float, dtheta: float) -> Bar:
        """Turned by ``dtheta`` about its midpoint, then translated by ``(dx, dy)``."""
        ends = np.array([[self.x0, self.y0], [self.x1, self.y1]])
        a, b = rotate_about(ends, ends.mean(axis=0), dtheta) + np.array([dx, dy])
        return Bar(float(a[0]), float(a[1]), float(b[0]), float(b[1]), self.radius)

    def draw(self, ax: Any, **style: Any) -> Any:
        return draw_region(ax, self.ground_shape().buffer(self.radius), STYLE, style)
