"""Posture task: every joint toward a reference angle (lowest priority).

    e = q_j - q_j*,   J = [0_(nj x 6)  I_nj],   ė* = -K e      [rad]

Only the actuated joints (``q[7:]``); the free-flyer is left to the other tasks.
"""

from __future__ import annotations

import numpy as np
import pinocchio as pin

from stepopt.control.errors import ControlError
from stepopt.control.kinematics import Kinematics
from stepopt.control.task import Task, TaskTerm


class PostureTask(Task):
    """Joint angles toward ``reference`` (nq - 7,) [rad]."""

    def __init__(self, model: pin.Model, reference: np.ndarray, gain: float, name: str = "posture") -> None:
        super().__init__(name, gain)
        self._nj = model.nv - 6
        self._J = np.hstack([np.zeros((self._nj, 6)), np.eye(self._nj)])
        self.reference = np.zeros(self._nj)
        self.set_target(reference)

    @property
    def dim(self) -> int:
        return self._nj

    def set_target(self, reference: np.ndarray) -> None:
        """Reference joint angles (nq - 7,) [rad], in the order of ``q[7:]``."""
        ref = np.asarray(reference, dtype=float).ravel()
        if ref.shape != (self._nj,):
            raise ControlError(f"posture task: reference has {ref.size} values, the model has {self._nj} joints")
        self.reference = ref.copy()

    def evaluate(self, kin: Kinematics) -> TaskTerm:
        e = kin.q[7:] - self.reference
        return TaskTerm(self._J, e, -self.gain * e)
