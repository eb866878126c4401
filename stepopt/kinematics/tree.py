"""Topology of a Pinocchio kinematic tree: ancestors and paths between joints.

Joint 0 is the universe; ``parents[j] < j`` for every other joint. A path
from joint ``a`` down to a descendant ``j`` is the list of joints in
``(a, j]``, ordered from ``a`` towards ``j``.
"""

from __future__ import annotations

from dataclasses import dataclass

import pinocchio as pin

from stepopt.kinematics.joints import KinematicsError


@dataclass(frozen=True)
class KinematicTree:
    """Parent indices of a model's joints (``parents[0] = 0`` is the universe)."""

    parents: tuple[int, ...]

    @classmethod
    def from_model(cls, model: pin.Model) -> KinematicTree:
        return cls(tuple(int(p) for p in model.parents))

    def ancestors(self, j: int) -> list[int]:
        """``[j, λ(j), λ(λ(j)), ..., 0]``."""
        chain = [j]
        while j != 0:
            j = self.parents[j]
            chain.append(j)
        return chain

    def common_ancestor(self, a: int, b: int) -> int:
        """Deepest joint that is an ancestor of (or equal to) both ``a`` and ``b``."""
        up_a = set(self.ancestors(a))
        for j in self.ancestors(b):
            if j in up_a:
                return j
        return 0

    def path(self, ancestor: int, j: int) -> list[int]:
        """Joints in ``(ancestor, j]`` from the ancestor down to ``j``.

        Raises:
            KinematicsError: ``ancestor`` is not an ancestor of ``j``.
        """
        down: list[int] = []
        while j != ancestor:
            if j == 0:
                raise KinematicsError(f"joint {ancestor} is not an ancestor of the requested joint")
            down.append(j)
            j = self.parents[j]
        return down[::-1]
