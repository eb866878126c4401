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
        dx_max_beside_bar: Longest forward step just before and just after the stride over a
            bar (the feet come together on each side) [m].
        coupled: Also require ``dx/dx_max + (|dy| - w_nom)/(w_max - w_nom) ≤ 1``: a leg does
            not reach full length and full width at once (no zig-zag along the box corner),
            and ``dx/dx_max + |dθ|/dθ_out ≤ turn_coupling``: turning shortens the stride.
        turn_coupling: Right-hand side of the stride-turn coupling.
    """

    dx_max: float = 0.25
    dx_min: float = -0.15
    width_min: float = 0.16
    width_max: float = 0.30
    width_nominal: float = 0.19
    dtheta_out: float = 0.40
    dtheta_in: float = 0.15
    dx_max_crossing: float = 0.42
    dx_max_beside_bar: float = 0.08
    coupled: bool = True
    turn_coupling: float = 1.25

    def box(self, side: Side, crossing: bool = False) -> tuple[np.ndarray, np.ndarray]:
        """Lower and upper bounds of ``(dx, dy, dθ)`` for a step of foot ``side``."""
        dx_max = self.dx_max_crossing if crossing else self.dx_max
        if side == "left":
            return (
                np.array([self.dx_min, self.width_min, -self.dtheta_in]),
                np.array([dx_max, self.width_max, self.dtheta_out]),
            )
        return (
            np.array([self.dx_min, -self.width_max, -self.dtheta_out]),
            np.array([dx_max, -self.width_min, self.dtheta_in]),
        )

    def coupling(self, side: Side, q: np.ndarray, crossing: bool = False) -> float:
        """``dx/dx_max + (σ dy - w_nom)/(w_max - w_nom)`` of a step ``q`` (must be ≤ 1 when coupled)."""
        sgn = 1.0 if side == "left" else -1.0
        reach = self.dx_max_crossing if crossing else self.dx_max
        return float(q[0] / reach + (sgn * q[1] - self.width_nominal) / (self.width_max - self.width_nominal))

    def turn_coupling_value(self, q: np.ndarray, crossing: bool = False) -> float:
        """``dx/dx_max + |dθ|/dθ_out`` of a step ``q`` (must be ≤ ``turn_coupling`` when coupled)."""
        reach = self.dx_max_crossing if crossing else self.dx_max
        return float(q[0] / reach + abs(q[2]) / self.dtheta_out)

    def nominal(self, side: Side) -> np.ndarray:
        """Step in place: ``(0, ±width_nominal, 0)``."""
        return np.array([0.0, self.width_nominal if side == "left" else -self.width_nominal, 0.0])
