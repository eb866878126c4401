"""Centre of mass of a multibody from its joint placements.

With ``m_j`` the mass and ``c_j`` the centre of mass of body ``j`` in its
joint frame (Pinocchio ``model.inertias[j]``; links attached by fixed joints
are already merged in), and ``M_j = (p_j, R_j)`` the placement of joint ``j``
in some frame ``F``, the CoM in ``F`` is

    c = Σ_j m_j (p_j + R_j c_j) / Σ_j m_j     [m].
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stepopt.kinematics.joints import KinematicsError
from stepopt.kinematics.spatial import Expr, Transform, act, constant


@dataclass(frozen=True)
class MassDistribution:
    """Body masses [kg] and centres of mass [m] (in their joint frames), by joint index."""

    masses: tuple[float, ...]
    levers: tuple[np.ndarray, ...]

    @classmethod
    def from_model(cls, model: pin.Model) -> MassDistribution:
        masses = tuple(float(model.inertias[j].mass) for j in range(model.njoints))
        levers = tuple(np.array(model.inertias[j].lever, dtype=float) for j in range(model.njoints))
        if sum(masses[1:]) <= 0.0:
            raise KinematicsError("the model has no mass: give the URDF links <inertial> elements")
        return cls(masses, levers)

    @property
    def total_mass(self) -> float:
        """``Σ_j m_j`` over the moving bodies (joints 1..n) [kg]."""
        return float(sum(self.masses[1:]))


def center_of_mass(placements: Mapping[int, Transform], mass: MassDistribution) -> Expr:
    """``c = Σ_j m_j (p_j + R_j c_j) / Σ_j m_j`` over the joints in ``placements`` [m].

    ``placements`` must hold every joint with a non-zero mass (joint 0, the
    universe, is ignored as in Pinocchio).
    """
    total = None
    for j, M in placements.items():
        if j == 0 or mass.masses[j] == 0.0:
            continue
        term = mass.masses[j] * act(M, constant(mass.levers[j].reshape(3, 1)))
        total = term if total is None else total + term
    missing = [j for j in range(1, len(mass.masses)) if mass.masses[j] != 0.0 and j not in placements]
    if missing or total is None:
        raise KinematicsError(f"center_of_mass needs the placements of all massive joints, missing {missing}")
    return total / mass.total_mass
