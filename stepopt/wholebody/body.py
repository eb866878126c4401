"""The robot's kinematics in the frame of one sole (CasADi), for the whole-body NLP.

The whole-body NLP fixes the free-flyer by placing sole ``A`` (the support foot of the
final stance's first footprint) on its footprint ``(x_A, y_A, θ_A)``:

    oM_A = (x_A, y_A, 0, Rz(θ_A)),      oM_f(q_j) = oM_A · AM_f(q_j),

so every body point is a function of the joint angles ``q_j`` [rad] in the frame of ``A``
(:meth:`stepopt.kinematics.CasadiKinematics.relative_placements`), composed with a planar
transform. Nothing here depends on the scene.
"""

from __future__ import annotations

import hashlib
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stepopt.footsteps.step import Side, other_side
from stepopt.kinematics import CasadiKinematics
from stepopt.robot import Robot
from stepopt.wholebody.config import WholeBodyConfig


@dataclass(frozen=True)
class SoleFrame:
    """The robot's quantities in the frame of sole ``A`` for some joint angles (CasADi expressions) [m].

    Attributes:
        other_position: Sole ``B``'s position ``p_B`` (3).
        other_rotation: Sole ``B``'s rotation ``R_B`` (3×3).
        grippers: Grasp points ``{"left", "right"}`` (3 each).
        com: Centre of mass ``c`` (3).
        spheres: Body sphere centres by name (3 each).
    """

    other_position: ca.SX
    other_rotation: ca.SX
    grippers: dict[str, ca.SX]
    com: ca.SX
    spheres: dict[str, ca.SX]


@dataclass(frozen=True)
class SoleFrameKinematics:
    """Body quantities in the frame of sole ``reference`` as functions of ``q_j``.

    ``fn(q_j) -> (p_other [3], R_other [3×3], p_left_gripper [3], p_right_gripper [3],
    c [3] (CoM), S [3×m] (sphere centres, columns in ``sphere_names`` order))`` [m].
    """

    reference: Side
    fn: ca.Function
    sphere_names: tuple[str, ...]

    def at(self, q_joints: ca.SX) -> SoleFrame:
        """The quantities at the joint angles ``q_joints`` (symbols or expressions)."""
        p_o, R_o, p_l, p_r, c, S = self.fn(q_joints)
        return SoleFrame(
            p_o, R_o, {"left": p_l, "right": p_r}, c, {name: S[:, i] for i, name in enumerate(self.sphere_names)}
        )


def sole_frame_kinematics(
    robot: Robot, kin: CasadiKinematics, config: WholeBodyConfig, reference: Side
) -> SoleFrameKinematics:
    """Build :class:`SoleFrameKinematics` for the sole of foot ``reference``."""
    rc = robot.config
    ref = rc.left_sole if reference == "left" else rc.right_sole
    other = rc.right_sole if reference == "left" else rc.left_sole
    frames = [other, rc.left_gripper, rc.right_gripper] + sorted({s.frame for s in config.spheres})
    F = kin.relative_placements(frames, ref)
    qj = ca.SX.sym("q_joints", kin.nq_joints)
    out = F(qj)
    placements = {name: (out[2 * i], out[2 * i + 1]) for i, name in enumerate(frames)}
    c = kin.com_relative(ref)(qj)
    centres = []
    for s in config.spheres:
        p, R = placements[s.frame]
        centres.append(p + ca.mtimes(R, ca.DM(np.asarray(s.offset, float))))
    S = ca.horzcat(*centres)
    p_o, R_o = placements[other]
    fn = ca.Function(
        f"body_in_{reference}_sole",
        [qj],
        [p_o, R_o, placements[rc.left_gripper][0], placements[rc.right_gripper][0], c, S],
        ["q_joints"],
        ["p_other", "R_other", "p_lgrip", "p_rgrip", "com", "spheres"],
    )
    return SoleFrameKinematics(reference, fn, tuple(s.name for s in config.spheres))


def reference_side(first: Side, n: int) -> Side:
    """Foot of the last-but-one footprint of an ``n``-step plan starting with ``first``.

    The footprints on the ground at the end are ``ground[n-1]`` and ``ground[n]`` with
    ``ground[0]`` the start support (the foot that does not move first).
    """
    last = first if n % 2 == 1 else other_side(first)
    return other_side(last)


def model_digest(robot: Robot) -> str:
    """Digest of what fixes the robot's kinematics: joint types, axes and placements, inertias, frames, and
    the sole and gripper frames the whole-body NLP uses (a few milliseconds: no CasADi)."""
    model = robot.model
    h = hashlib.sha256()
    for j in range(model.njoints):
        joint = model.joints[j]
        h.update(joint.shortname().encode())
        axis = getattr(joint, "axis", None)
        if axis is not None:
            h.update(np.asarray(axis, dtype=float).tobytes())
        h.update(np.asarray(model.jointPlacements[j].homogeneous).tobytes())
        inertia = model.inertias[j]
        h.update(np.r_[inertia.mass, np.asarray(inertia.lever), np.asarray(inertia.inertia).ravel()].tobytes())
    for f in model.frames:
        h.update(f.name.encode())
        h.update(np.int64(f.parentJoint).tobytes())
        h.update(np.asarray(f.placement.homogeneous).tobytes())
    rc = robot.config
    h.update(repr((rc.left_sole, rc.right_sole, rc.left_gripper, rc.right_gripper)).encode())
    return h.hexdigest()[:20]
