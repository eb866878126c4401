"""Centre-of-mass task.

    e = S (c - c*),   J = S J_com,   ė* = S ċ* - K e

with ``S`` selecting x, y, z (``axes="xyz"``) or only the ground projection
(``axes="xy"``) [m].
"""

from __future__ import annotations

import numpy as np

from stepopt.control.errors import ControlError
from stepopt.control.kinematics import Kinematics
from stepopt.control.task import Task, TaskTerm


class ComTask(Task):
    """CoM position (3D) or its horizontal projection (2D)."""

    def __init__(self, gain: float, axes: str = "xyz", name: str = "com") -> None:
        if axes not in ("xyz", "xy"):
            raise ControlError(f"CoM task: axes {axes!r} must be 'xyz' or 'xy'")
        super().__init__(name, gain)
        self.axes = axes
        self._n = len(axes)
        self.target = np.zeros(3)
        self.target_velocity = np.zeros(3)

    @property
    def dim(self) -> int:
        return self._n

    def set_target(self, com: np.ndarray, velocity: np.ndarray | None = None) -> None:
        """Target CoM (3,) [m] and velocity (3,) [m/s], world frame (z ignored with ``axes="xy"``)."""
        self.target = np.asarray(com, dtype=float).reshape(3).copy()
        self.target_velocity = np.zeros(3) if velocity is None else np.asarray(velocity, dtype=float).reshape(3).copy()

    def evaluate(self, kin: Kinematics) -> TaskTerm:
        n = self._n
        e = kin.com[:n] - self.target[:n]
        return TaskTerm(kin.com_jacobian[:n], e, self.target_velocity[:n] - self.gain * e)
