"""The sole footprint: a rectangle of given length and width centred on the sole frame."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.geometry.se2 import Pose, transform_points


@dataclass(frozen=True)
class FootSize:
    """Sole rectangle.

    Attributes:
        length: Extent along the sole x axis (forward) [m].
        width: Extent along the sole y axis (left) [m].
    """

    length: float = 0.24
    width: float = 0.14

    @property
    def half_extents(self) -> tuple[float, float]:
        """Half length and half width ``(a, b)`` [m]."""
        return 0.5 * self.length, 0.5 * self.width

    def corners_local(self) -> NDArray[np.float64]:
        """Corners (4×2, counter-clockwise) in the sole frame [m]."""
        a, b = self.half_extents
        return np.array([[a, b], [-a, b], [-a, -b], [a, -b]])

    def corners(self, pose: Pose) -> NDArray[np.float64]:
        """Corners (4×2, counter-clockwise) in the world frame [m] of a sole at ``pose``."""
        return transform_points(np.asarray(pose, dtype=float), self.corners_local())

    def to_json(self) -> dict:
        return {"length": self.length, "width": self.width}


def footprints_overlap(pose_a: Pose, pose_b: Pose, size: FootSize) -> bool:
    """Whether two sole rectangles at ``pose_a`` and ``pose_b`` touch or overlap (exact).

    Separating-axis test: two convex polygons are apart (distance > 0) exactly when
    the projections of their corners on one of their edge normals — here the sole
    axes ``u = (cos θ, sin θ)`` and ``v = (-sin θ, cos θ)`` of either sole — leave a
    gap. Plain Python, for single checks (request validation); the verification of
    whole plans uses shapely (:mod:`stepopt.geometry.exact`).
    """
    a, b = size.half_extents

    def corners(p: Pose) -> list[tuple[float, float]]:
        c, s = math.cos(p[2]), math.sin(p[2])
        return [(p[0] + c * x - s * y, p[1] + s * x + c * y) for x, y in ((a, b), (-a, b), (-a, -b), (a, -b))]

    ca_, cb_ = corners(pose_a), corners(pose_b)
    for th in (pose_a[2], pose_b[2]):
        c, s = math.cos(th), math.sin(th)
        for nx, ny in ((c, s), (-s, c)):
            pa = [nx * x + ny * y for x, y in ca_]
            pb = [nx * x + ny * y for x, y in cb_]
            if max(pa) < min(pb) or max(pb) < min(pa):
                return False
    return True
