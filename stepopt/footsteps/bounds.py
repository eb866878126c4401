"""Reachability of one step: box bounds on the relative parameters ``q_i = (dx, dy, dθ)``.

``q_i`` is the pose of step ``i`` in the frame of step ``i-1`` (the support foot).
For a left step ``dy ∈ [w_min, w_max]``, for a right step ``dy ∈ [-w_max, -w_min]``,
so the swing foot always lands on its own side and the legs never cross. Turning
outward (left foot turning left) is allowed further than turning inward.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stepopt.footsteps.step import Side


@dataclass(frozen=True)
class StepBounds:
    """HRP-2-class step limits.

    Attributes:
        dx_max: Longest forward step, sole centre to sole centre [m].
        dx_min: Longest backward step (negative) [m].
        width_min: Smallest lateral distance between sole centres [m].
        width_max: Largest lateral distance between sole centres [m].
        width_nominal: Lateral distance of a stance at rest [m].
        dtheta_out: Largest outward turn (left foot to the left) [rad].
        dtheta_in: Largest inward turn (left foot to the right) [rad].
        dx_max_crossing: Longest forward step when stepping over a bar [m].
    """

    dx_max: float = 0.25
    dx_min: float = -0.15
    width_min: float = 0.16
    width_max: float = 0.30
    width_nominal: float = 0.19
    dtheta_out: float = 0.40
    dtheta_in: float = 0.15
    dx_max_crossing: float = 0.42

    def box(self, side: Side, crossing: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of ``(dx, dy, dθ)`` for a step of foot ``side``."""
        dx_max = self.dx_max_crossing if crossing else self.dx_max
        if side == "left":
            return (np.array([self.dx_min, self.width_min, -self.dtheta_in]),
                    np.array([dx_max, self.width_max, self.dtheta_out]))
        return (np.array([self.dx_min, -self.width_max, -self.dtheta_out]),
                np.array([dx_max, -self.width_min, self.dtheta_in]))

    def nominal(self, side: Side) -> np.ndarray:
        """Step in place: ``(0, ±width_nominal, 0)``."""
        return np.array([0.0, self.width_nominal if side == "left" else -self.width_nominal, 0.0])
