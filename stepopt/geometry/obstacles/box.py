"""A box standing on the floor (table, cabinet): footprints stay off its ground rectangle."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, replace
from functools import cached_property
from typing import Any, ClassVar

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Polygon
from shapely.geometry.base import BaseGeometry

from stepopt.geometry.obstacles.kind import check_fields, draw_region, number, register_obstacle
from stepopt.geometry.se2 import rotation

STYLE: Mapping[str, Any] = {"color": "#8c564b", "alpha": 0.8, "lw": 0}


@register_obstacle
@dataclass(frozen=True)
class Box:
    """A box standing on the floor (table, cabinet): centre ``(x, y, z)``, size ``(sx, sy, sz)`` [m], ``yaw`` [rad].

    Footprints must stay off its ground footprint (the rotated ``sx × sy`` rectangle);
    ``(V, r)`` = (its four ground corners, 0).
    """

    x: float
    y: float
    z: float
    sx: float
    sy: float
    sz: float
    yaw: float = 0.0

    kind: ClassVar[str] = "box"
    label: ClassVar[str] = "box"
    schema: ClassVar[Mapping[str, Any] | None] = None  # scene.schema.json#/$defs/box
    fields: ClassVar[tuple[str, ...]] = ("type", "x", "y", "z", "sx", "sy", "sz", "yaw")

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

    @property
    def top(self) -> float:
        """Height of its top face [m]: ``z + sz / 2``."""
        return self.z + 0.5 * self.sz

    def rounded_polygon(self) -> tuple[NDArray[np.float64], float]:
        return self.corners(), 0.0

    def to_json(self) -> dict[str, Any]:
        return {
            "type": self.kind,
            "x": self.x,
            "y": self.y,
            "z": self.z,
            "sx": self.sx,
            "sy": self.sy,
            "sz": self.sz,
            "yaw": self.yaw,
        }

    @classmethod
    def from_json(cls, obj: Mapping[str, Any], field: str) -> Box:
        check_fields(obj, cls.fields, field, "a box")
        return cls(
            number(obj, "x", field),
            number(obj, "y", field),
            number(obj, "z", field),
            number(obj, "sx", field, True),
            number(obj, "sy", field, True),
            number(obj, "sz", field, True),
            number(obj, "yaw", field) if "yaw" in obj else 0.0,
        )

    def moved(self, dx: float, dy: float, dtheta: float) -> Box:
        """Turned by ``dtheta`` about its centre, then translated by ``(dx, dy)``."""
        return replace(self, x=self.x + dx, y=self.y + dy, yaw=self.yaw + dtheta)

    def draw(self, ax: Any, **style: Any) -> Any:
        return draw_region(ax, self.ground_shape(), STYLE, style)
