"""A circular hole in the floor: centre ``(x, y)`` and ``radius`` [m]."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Point
from shapely.geometry.base import BaseGeometry

from stepopt.geometry.obstacles.kind import check_fields, number, register_obstacle

STYLE: Mapping[str, Any] = {"color": "0.25", "alpha": 0.8, "lw": 0}


@register_obstacle
@dataclass(frozen=True)
class CircleHole:
    """A circular hole of centre ``(x, y)`` [m] and ``radius`` [m]; ``(V, r)`` = (the centre, ``radius``)."""

    x: float
    y: float
    radius: float

    kind: ClassVar[str] = "circle_hole"
    label: ClassVar[str] = "hole"
    schema: ClassVar[Mapping[str, Any] | None] = None  # scene.schema.json#/$defs/circle_hole
    fields: ClassVar[tuple[str, ...]] = ("type", "x", "y", "radius")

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

    def to_json(self) -> dict[str, Any]:
        return {"type": self.kind, "x": self.x, "y": self.y, "radius": self.radius}

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], field: str) -> CircleHole:
        check_fields(obj, cls.fields, field, "a circle_hole")
        return cls(number(obj, "x", field), number(obj, "y", field), number(obj, "radius", field, positive=True))

    def moved(self, dx: float, dy: float, dtheta: float) -> CircleHole:
        """Translated by ``(dx, dy)`` [m] (a turn about its centre changes nothing)."""
        return replace(self, x=self.x + dx, y=self.y + dy)

    def draw(self, ax: Any, **style: Any) -> Any:
        from matplotlib.patches import Circle

        return ax.add_patch(Circle((self.x, self.y), self.radius, **{**STYLE, **style}))
