"""Symbolic forward kinematics (CasADi) of a Pinocchio model.

Pinocchio's PyPI wheels have no ``pinocchio.casadi``; this rebuilds the
forward pass from the model's numbers: joint placements, joint axes, frame
placements and body inertias. For frame ``f`` on joint ``j``:

    oM_j = oM_λ(j) · jointPlacement_j · X_j(q_j),      oM_f = oM_j · jMf.

Three parameterisations of the configuration are offered:

- ``q``: Pinocchio's layout (free-flyer ``xyz [m]``, quaternion ``xyzw``,
  then the joints), functions :meth:`CasadiKinematics.frame_placement` and
  :meth:`CasadiKinematics.com`;
- ``(p_base, rpy_base | R_base, q_joints)``: the free-flyer motion given as
  a position and roll-pitch-yaw angles or a rotation matrix, functions
  ``*_base``;
- ``q_joints`` only, relative to a frame of the robot (for instance a sole
  placed on a footprint): ``relative_placement`` and ``com_relative``.
  These go up the tree from the reference frame to the common ancestor and
  down again, so the free-flyer never appears.

``q_joints`` is ``q`` without the root free-flyer's 7 coordinates (all of
``q`` for a fixed-base model). All functions are ``casadi.Function`` built
from ``SX`` graphs; call them on ``MX`` symbols to embed them in an NLP.
"""

from __future__ import annotations

import re
from collections.abc import Sequence
from typing import Literal

import casadi as ca
import pinocchio as pin

from stepopt.kinematics.com import MassDistribution, center_of_mass
from stepopt.kinematics.joints import KinematicsError, joint_transform
from stepopt.kinematics.spatial import Expr, Transform, compose, from_se3, identity, inverse, relative, rpy_to_matrix
from stepopt.kinematics.tree import KinematicTree

BaseOrientation = Literal["rpy", "matrix"]


def _ident(name: str) -> str:
    """A CasADi-safe identifier from a frame name (letters, digits, single underscores)."""
    return re.sub(r"_+", "_", re.sub(r"\W", "_", name)).strip("_") or "frame"


class CasadiKinematics:
    """CasADi forward kinematics and CoM of a Pinocchio model.

    Args:
        model: A Pinocchio model; if joint 1 is a ``JointModelFreeFlyer`` it
            is treated as the floating base.

    Attributes:
        nq: Size of Pinocchio's ``q``.
        nq_joints: Size of ``q_joints`` (``nq - 7`` with a free-flyer).
        has_free_flyer: Whether joint 1 is a free-flyer.
        total_mass: Sum of the body masses [kg].
    """

    def __init__(self, model: pin.Model) -> None:
        self.model = model
        self._tree = KinematicTree.from_model(model)
        self._mass = MassDistribution.from_model(model)
        self._placements = tuple(from_se3(model.jointPlacements[j]) for j in range(model.njoints))
        self.has_free_flyer = model.njoints > 1 and model.joints[1].shortname() == "JointModelFreeFlyer"
        self._root = 1 if self.has_free_flyer else 0
        self.nq = int(model.nq)
        self.nq_joints = self.nq - (7 if self.has_free_flyer else 0)
        self.total_mass = self._mass.total_mass

    # ------------------------------------------------------------ internals
    def _frame(self, name: str) -> tuple[int, Transform]:
        if not self.model.existFrame(name):
            raise KinematicsError(f"frame {name!r} is not in model {self.model.name!r}; check the frame name")
        frame = self.model.frames[self.model.getFrameId(name)]
        return int(frame.parentJoint), from_se3(frame.placement)

    def _local(self, j: int, q: Expr) -> Transform:
        """``jointPlacement_j · X_j(q_j)``; ``q`` is the full configuration."""
        joint = self.model.joints[j]
        return compose(self._placements[j], joint_transform(joint, q[joint.idx_q : joint.idx_q + joint.nq]))

    def _chain(self, ancestor: int, j: int, q: Expr) -> Transform:
        """``aM_j``: product of the local transforms on the path ``(a, j]``."""
        M = identity()
        for k in self._tree.path(ancestor, j):
            M = compose(M, self._local(k, q))
        return M

    def _all_from(self, root: int, q: Expr, root_pose: Transform | None = None) -> dict[int, Transform]:
        """Placements of ``root`` and of all joints below it in the frame of ``root``.

        With ``root_pose`` given, everything is in the world instead and
        ``root_pose`` is the root joint's own motion (``oM_root = placement · root_pose``).
        """
        out: dict[int, Transform] = {}
        if root_pose is None:
            out[root] = identity()
        else:
            out[root] = compose(self._placements[root], root_pose)
        for j in range(root + 1, self.model.njoints):
            parent = self._tree.parents[j]
            if parent in out:
                out[j] = compose(out[parent], self._local(j, q))
        return out

    def _q_full(self, q_joints: Expr) -> Expr:
        """Pinocchio ``q`` from ``q_joints`` with an identity free-flyer (unused by ``_chain``)."""
        if not self.has_free_flyer:
            return q_joints
        return ca.vertcat(ca.DM([0, 0, 0, 0, 0, 0, 1]), q_joints)

    def _base_symbols(self, orientation: BaseOrientation) -> tuple[list[ca.SX], list[str], Transform]:
        if not self.has_free_flyer:
            raise KinematicsError("base-pose functions need a model whose joint 1 is a free-flyer")
        p = ca.SX.sym("p_base", 3)
        if orientation == "rpy":
            o = ca.SX.sym("rpy_base", 3)
            return [p, o], ["p_base", "rpy_base"], Transform(p, rpy_to_matrix(o))
        if orientation == "matrix":
            o = ca.SX.sym("R_base", 3, 3)
            return [p, o], ["p_base", "R_base"], Transform(p, o)
        raise KinematicsError(f"orientation must be 'rpy' or 'matrix', got {orientation!r}")

    def _relative(self, frame: str, reference_frame: str, q: Expr) -> Transform:
        j_f, jMf = self._frame(frame)
        j_r, jMr = self._frame(reference_frame)
        a = self._tree.common_ancestor(j_f, j_r)
        if a < self._root:
            raise KinematicsError(
                f"frames {frame!r} and {reference_frame!r} must both hang below the floating base "
                "for a joint-only relative placement"
            )
        aMf = compose(self._chain(a, j_f, q), jMf)
        aMr = compose(self._chain(a, j_r, q), jMr)
        return relative(aMr, aMf)

    # ------------------------------------------------------------ placements
    def frame_placement(self, frame: str) -> ca.Function:
        """World placement of a frame, ``q -> (p [m], R)`` with ``oM_f(q)``.

        ``q`` is Pinocchio's configuration (``nq`` rows).
        """
        q = ca.SX.sym("q", self.nq)
        j, jMf = self._frame(frame)
        M = compose(self._chain(0, j, q), jMf)
        return ca.Function(f"placement_{_ident(frame)}", [q], [M.p, M.R], ["q"], ["p", "R"])

    def frame_placement_base(self, frame: str, orientation: BaseOrientation = "rpy") -> ca.Function:
        """World placement with the base pose given explicitly.

        ``(p_base [m], rpy_base [rad] | R_base, q_joints) -> (p, R)``; the base
        pose is the free-flyer motion, ``oM_f = (p_base, R_base) · baseM_f(q_joints)``
        with ``R_base = Rz(yaw) Ry(pitch) Rx(roll)`` for ``"rpy"``.
        """
        base, names, base_pose = self._base_symbols(orientation)
        qj = ca.SX.sym("q_joints", self.nq_joints)
        j, jMf = self._frame(frame)
        oMroot = compose(self._placements[1], base_pose)
        M = compose(compose(oMroot, self._chain(1, j, self._q_full(qj))), jMf)
        return ca.Function(f"placement_base_{_ident(frame)}", [*base, qj], [M.p, M.R], [*names, "q_joints"], ["p", "R"])

    def relative_placement(self, frame: str, reference_frame: str) -> ca.Function:
        """Placement of ``frame`` in ``reference_frame``, ``q_joints -> (p [m], R)``.

        ``refM_f = (aM_ref)^-1 · aM_f`` with ``a`` the deepest common ancestor
        joint of both frames: only the joints on the two branches below ``a``
        enter the expression.
        """
        qj = ca.SX.sym("q_joints", self.nq_joints)
        M = self._relative(frame, reference_frame, self._q_full(qj))
        return ca.Function(
            f"placement_{_ident(frame)}_in_{_ident(reference_frame)}", [qj], [M.p, M.R], ["q_joints"], ["p", "R"]
        )

    def relative_placements(self, frames: Sequence[str], reference_frame: str) -> ca.Function:
        """Placements of several frames in ``reference_frame`` in one function.

        ``q_joints -> (p_<frame>, R_<frame>, ...)`` in the order of ``frames``
        (output names use the frame names with non-word characters as ``_``).
        """
        qj = ca.SX.sym("q_joints", self.nq_joints)
        q = self._q_full(qj)
        outputs: list[Expr] = []
        names: list[str] = []
        for frame in frames:
            M = self._relative(frame, reference_frame, q)
            outputs += [M.p, M.R]
            names += [f"p_{_ident(frame)}", f"R_{_ident(frame)}"]
        return ca.Function(f"placements_in_{_ident(reference_frame)}", [qj], outputs, ["q_joints"], names)

    # ------------------------------------------------------------ centre of mass
    def com(self) -> ca.Function:
        """World CoM, ``q -> c [m]``, ``c = Σ m_j oM_j c_j / Σ m_j``."""
        q = ca.SX.sym("q", self.nq)
        c = center_of_mass(self._all_from(0, q), self._mass)
        return ca.Function("com", [q], [c], ["q"], ["c"])

    def com_base(self, orientation: BaseOrientation = "rpy") -> ca.Function:
        """World CoM with the base pose given, ``(p_base, rpy_base | R_base, q_joints) -> c [m]``."""
        base, names, base_pose = self._base_symbols(orientation)
        qj = ca.SX.sym("q_joints", self.nq_joints)
        c = center_of_mass(self._all_from(1, self._q_full(qj), root_pose=base_pose), self._mass)
        return ca.Function("com_base", [*base, qj], [c], [*names, "q_joints"], ["c"])

    def com_relative(self, reference_frame: str) -> ca.Function:
        """CoM in ``reference_frame``, ``q_joints -> c [m]``.

        ``c_ref = (rootM_ref)^-1 c_root`` with ``c_root`` the CoM in the frame
        of the floating base (or of the universe for a fixed-base model).
        """
        qj = ca.SX.sym("q_joints", self.nq_joints)
        q = self._q_full(qj)
        j_r, jMr = self._frame(reference_frame)
        if j_r < self._root:
            raise KinematicsError(f"reference frame {reference_frame!r} must hang below the floating base")
        placements = self._all_from(self._root, q)
        c_root = center_of_mass(placements, self._mass)
        rootMref = compose(placements[j_r], jMr)
        inv = inverse(rootMref)
        c = inv.p + ca.mtimes(inv.R, c_root)
        return ca.Function(f"com_in_{_ident(reference_frame)}", [qj], [c], ["q_joints"], ["c"])
