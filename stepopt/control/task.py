"""What a task gives the stack: a Jacobian, an error and a desired error rate.

For a task with feature ``s(q)`` and reference ``s*(t)``::

    e = s - s*                      (2)
    ė* = ṡ* - K e                  (first-order convergence at rate K [1/s])

and the stack asks for ``J q̇ = ė* + ...``, i.e. ``J q̇ = ṡ* - K e`` (``J = ∂s/∂q``):
the paper's ``λ_i ė_i`` with a feed-forward term.
"""

from __future__ import annotations

from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np

from stepopt.control.errors import ControlError
from stepopt.control.kinematics import Kinematics


@dataclass(frozen=True)
class TaskTerm:
    """One task evaluated at one configuration.

    Attributes:
        J: Task Jacobian (m, nv).
        error: ``e = s - s*`` (m,).
        velocity: Desired task velocity ``ṡ* - K e`` (m,).
    """

    J: np.ndarray
    error: np.ndarray
    velocity: np.ndarray


class Task(ABC):
    """Base class: a named task with a gain ``K`` [1/s].

    Subclasses implement :meth:`evaluate`; their targets are set explicitly
    by the caller (``set_target``) and are the only state they keep.
    """

    def __init__(self, name: str, gain: float) -> None:
        if not (np.isfinite(gain) and gain >= 0.0):
            raise ControlError(f"task {name!r}: gain {gain} must be >= 0 [1/s]")
        self.name = name
        self.gain = float(gain)

    @property
    @abstractmethod
    def dim(self) -> int:
        """Task dimension ``m``."""

    @abstractmethod
    def evaluate(self, kin: Kinematics) -> TaskTerm:
        """Jacobian, error and desired velocity at ``kin.q`` (kinematics already updated)."""

    def __repr__(self) -> str:
        return f"{type(self).__name__}({self.name!r}, dim={self.dim}, gain={self.gain})"
