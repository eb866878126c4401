"""The robot's kinematics in the frame of one sole (CasADi), for the whole-body NLP.

The whole-body NLP fixes the free-flyer by placing sole ``A`` (the support foot of the
final stance's first footprint) on its footprint ``(x_A, y_A, θ_A)``:

    oM_A = (x_A, y_A, 0, Rz(θ_A)),      oM_f(q_j) = oM_A · AM_f(q_j),

so every body point is a function of the joint angles ``q_j`` [rad] in the frame of ``A``
(:meth:`stepopt.kinematics.CasadiKinematics.relative_placements`), composed with a planar
transform. Nothing here depends on the scene.
"""

from __future__ import annotations

from dataclasses import dataclass

import casadi as ca
import numpy as np

from stepopt.footsteps.step import Side, other_side
from stepopt.kinematics import CasadiKinematics
from stepopt.robot import Robot
from stepopt.wholebody.config import WholeBodyConfig


@dataclass(frozen=True)
class SoleFrameKinematics:
    """Body quantities in the frame of sole ``reference`` as functions of ``q_j``.

    ``fn(q_j) -> (p_other [3], R_other [3×3], p_left_gripper [3], p_right_gripper [3],
    c [3] (CoM), S [3×m] (sphere centres, columns in ``sphere_names`` order))`` [m].
    """

    reference: Side
    fn: ca.Function
    sphere_names: tuple[str, ...]


def sole_frame_kinematics(robot: Robot, kin: CasadiKinematics, config: WholeBodyConfig,
                          reference: Side) -> SoleFrameKinematics:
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
    fn = ca.Function(f"body_in_{reference}_sole", [qj],
                     [p_o, R_o, placements[rc.left_gripper][0], placements[rc.right_gripper][0], c, S],
                     ["q_joints"], ["p_other", "R_other", "p_lgrip", "p_rgrip", "com", "spheres"])
    return SoleFrameKinematics(reference, fn, tuple(s.name for s in config.spheres))


def reference_side(first: Side, n: int) -> Side:
    """Foot of the last-but-one footprint of an ``n``-step plan starting with ``first``.

    The footprints on the ground at the end are ``ground[n-1]`` and ``ground[n]`` with
    ``ground[0]`` the start support (the foot that does not move first).
    """
    last = first if n % 2 == 1 else other_side(first)
    return other_side(last)
