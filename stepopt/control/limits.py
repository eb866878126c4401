"""Joint position and velocity limits as a box on the joint velocities.

For joint j at ``q_j`` with limits ``[q_min, q_max]`` shrunk by a margin
``μ``, URDF speed ``v_max`` scaled by ``α``, position gain ``γ`` in (0, 1] and
control period ``dt``::

    lo_j = max(-α v_max,  γ (q_min + μ - q_j) / dt)
    hi_j = min( α v_max,  γ (q_max - μ - q_j) / dt)

so one explicit Euler step ``q + dt q̇`` with ``lo <= q̇ <= hi`` never leaves
``[q_min + μ, q_max - μ]`` (it covers at most the fraction ``γ`` of the distance
to a limit). If ``q`` is already outside, the box points back inside
(``lo = hi`` at the speed limit when even that is not enough).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stepopt.control.config import SolverConfig


@dataclass(frozen=True)
class JointLimits:
    """Position [rad or m] and velocity [rad/s or m/s] limits of the actuated joints (``q[7:]``, ``q̇[6:]``)."""

    q_min: np.ndarray
    q_max: np.ndarray
    v_max: np.ndarray

    @classmethod
    def from_model(cls, model: pin.Model) -> JointLimits:
        """Limits read from the URDF (through the Pinocchio model)."""
        return cls(
            model.lowerPositionLimit[7:].copy(),
            model.upperPositionLimit[7:].copy(),
            model.velocityLimit[6:].copy(),
        )

    def velocity_box(self, q: np.ndarray, dt: float, cfg: SolverConfig) -> tuple[np.ndarray, np.ndarray]:
        """``(lo, hi)`` (nj,) bounds on the joint velocities at ``q`` (see module docstring)."""
        qj = q[7:]
        v = cfg.velocity_scale * self.v_max
        g = cfg.position_gain / dt
        lo = np.maximum(-v, g * (self.q_min + cfg.position_margin - qj))
        hi = np.minimum(v, g * (self.q_max - cfg.position_margin - qj))
        lo = np.minimum(lo, v)  # beyond q_max: come back at full speed at most
        hi = np.maximum(hi, -v)
        hi = np.maximum(hi, lo)
        return lo, hi

    def contains(self, q: np.ndarray, tol: float = 0.0) -> bool:
        """True if every joint of ``q`` (nq,) is within its position limits (± ``tol``)."""
        qj = q[7:]
        return bool(np.all(qj >= self.q_min - tol) and np.all(qj <= self.q_max + tol))
