"""The sole footprint: a rectangle of given length and width centred on the sole frame."""

from __future__ import annotations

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
