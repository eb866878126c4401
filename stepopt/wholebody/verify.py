"""Independent check of a whole-body plan with Pinocchio (not the NLP's expressions).

The robot is placed with sole ``A`` on the last-but-one footprint: with the joints ``q_j``
and the base at identity, ``oM_base = F_A · (M_A)⁻¹`` where ``M_A`` is the sole's placement
computed by Pinocchio and ``F_A = (x_A, y_A, 0, Rz(θ_A))`` the footprint. Then, from
Pinocchio's forward kinematics of that full configuration (:func:`posture_check`, one pass:
every frame is ``oM_base`` times its placement with the base at identity), every body term's
exact check (:meth:`~stepopt.wholebody.term.BodyTerm.verify`, by default
:func:`~stepopt.wholebody.terms.default_body_terms`):

1. the other sole lies on its footprint (position within 1e-4 m, sole normal vertical and
   heading within 1e-4 rad);
2. the gripper is within ``reach_tolerance`` of the target;
3. the CoM ground projection is inside the convex hull of both footprints (shapely) by at
   least ``margins.com`` (minus 1e-6 m);
4. every joint is within its URDF limits;
5. every box-sphere is at least ``margins.box`` from every box (exact point-box distance
   minus radius) and every self-collision pair of spheres at least ``margins.self`` apart;

and, when a :class:`~stepopt.wholebody.collision.BodyCollisionModel` is given, with the URDF's
real collision shapes (coal, :mod:`stepopt.wholebody.collision`): every non-adjacent pair of link
shapes at least ``exact_collision.self_clearance`` apart and every link shape at least
``exact_collision.box_clearance`` from every box.

The footprints themselves are checked by the footstep terms (:meth:`stepopt.nlp.term.Term.verify`).
"""

from __future__ import annotations

from collections.abc import Collection, Sequence
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin

from stepopt.footsteps.step import Side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Box
from stepopt.robot import Robot
from stepopt.wholebody.collision import BodyCollisionModel, CollisionSummary
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.term import BodyTerm, PostureCheck
from stepopt.wholebody.terms import box_distance, com_margin
from stepopt.wholebody.terms import default_body_terms as _default_body_terms

__all__ = ["PostureVerification", "box_distance", "full_configuration", "posture_check", "verify_posture"]


@dataclass
class PostureVerification:
    """Result of :func:`verify_posture` (distances [m])."""

    ok: bool
    violations: list[str] = field(default_factory=list)
    hand: np.ndarray = field(default_factory=lambda: np.zeros(3))
    com: np.ndarray = field(default_factory=lambda: np.zeros(3))
    hand_error: float = float("inf")
    com_margin: float = -float("inf")
    min_box_distance: float = float("inf")
    min_self_distance: float = float("inf")
    q: np.ndarray = field(default_factory=lambda: np.zeros(0))
    exact: CollisionSummary | None = None


def _base(robot: Robot, data: pin.Data, side_a: Side, pose_a: np.ndarray) -> pin.SE3:
    """``oM_base`` with sole ``side_a`` flat on ``pose_a`` (``data`` holds the kinematics at base identity)."""
    fid = robot.frames.left_sole if side_a == "left" else robot.frames.right_sole
    F_a = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, float(pose_a[2])), np.array([pose_a[0], pose_a[1], 0.0]))
    return F_a * data.oMf[fid].inverse()


def full_configuration(
    robot: Robot, q_joints: np.ndarray, side_a: Side, pose_a: np.ndarray, data: pin.Data | None = None
) -> np.ndarray:
    """Pinocchio ``q`` with sole ``side_a`` lying flat on the footprint ``pose_a = (x, y, θ)``.

    ``data``: scratch Pinocchio data (default: a new one).
    """
    model = robot.model
    data = model.createData() if data is None else data
    q = pin.neutral(model)
    q[7:] = q_joints
    pin.framesForwardKinematics(model, data, q)
    q[:7] = pin.SE3ToXYZQUAT(_base(robot, data, side_a, pose_a))
    return q


def posture_check(
    robot: Robot,
    config: WholeBodyConfig,
    foot: FootSize,
    q_joints: np.ndarray,
    side_a: Side,
    pose_a: np.ndarray,
    pose_b: np.ndarray,
    hand_side: Side,
    target: np.ndarray,
    boxes: Sequence[Box],
    data: pin.Data | None = None,
) -> PostureCheck:
    """The posture standing on footprints ``pose_a`` (foot ``side_a``) and ``pose_b``, placed by Pinocchio."""
    model = robot.model
    data = model.createData() if data is None else data
    q = pin.neutral(model)
    q[7:] = q_joints
    pin.framesForwardKinematics(model, data, q)
    com_local = pin.centerOfMass(model, data, q, False)
    T = _base(robot, data, side_a, pose_a)
    q[:7] = pin.SE3ToXYZQUAT(T)
    R, p = T.rotation, T.translation

    def world(fid: int) -> pin.SE3:
        return T * data.oMf[fid]

    fid_b = robot.frames.right_sole if side_a == "left" else robot.frames.left_sole
    Mb = world(fid_b)
    grippers = {
        "left": world(robot.frames.left_gripper).translation.copy(),
        "right": world(robot.frames.right_gripper).translation.copy(),
    }
    centres = {}
    for s in config.spheres:
        M = data.oMf[model.getFrameId(s.frame)]
        centres[s.name] = R @ M.act(np.asarray(s.offset, float)) + p
    return PostureCheck(
        q,
        np.asarray(q_joints, dtype=float),
        (np.asarray(pose_a, float), np.asarray(pose_b, float)),
        (Mb.translation.copy(), Mb.rotation.copy()),
        grippers,
        R @ com_local + p,
        centres,
        np.asarray(target, dtype=float),
        hand_side,
        tuple(boxes),
        foot,
    )


def verify_posture(
    robot: Robot,
    config: WholeBodyConfig,
    foot: FootSize,
    q_joints: np.ndarray,
    side_a: Side,
    pose_a: np.ndarray,
    pose_b: np.ndarray,
    hand_side: Side,
    target: np.ndarray,
    boxes: list[Box],
    collision: BodyCollisionModel | None = None,
    data: pin.Data | None = None,
    terms: Sequence[BodyTerm] | None = None,
    selected: Collection[tuple[str, str]] = (),
) -> PostureVerification:
    """Check the final posture standing on footprints ``pose_a`` (foot ``side_a``) and ``pose_b``.

    Args:
        collision: The URDF's collision shapes; ``None`` skips the exact shape check.
        data: Scratch Pinocchio data of ``robot.model`` (default: a new one, about 0.3 ms).
        terms: The body terms whose exact checks run (default: the built-in ones of ``config``).
        selected: Link-shape pairs whose smallest distance is reported apart (the NLP's sphere pairs').
    """
    terms = list(terms) if terms is not None else _default_body_terms(config, robot)
    check = posture_check(robot, config, foot, q_joints, side_a, pose_a, pose_b, hand_side, target, boxes, data)
    v: list[str] = []
    for t in terms:
        v += t.verify(check)
    got = check.metrics
    herr = got.get("hand_error", float(np.linalg.norm(check.hand_position - check.target)))
    margin = got["com_margin"] if "com_margin" in got else com_margin(check)
    dbox, dself = got.get("min_box_distance", float("inf")), got.get("min_self_distance", float("inf"))
    exact = None
    if collision is not None:
        cc = config.exact_collision
        exact = collision.summary(check.q, boxes, cc.self_clearance, cc.box_clearance, selected)
        for p in exact.self_contacts:
            v.append(
                f"self-collision of the link shapes {p.a} and {p.b}: distance {p.distance * 1e3:.1f} mm "
                f"(< {cc.self_clearance * 1e3:.0f} mm)"
            )
        for p in exact.box_contacts:
            v.append(f"link shape {p.a} is {p.distance * 1e3:.1f} mm from {p.b} (< {cc.box_clearance * 1e3:.0f} mm)")
    return PostureVerification(
        not v, v, check.hand_position.copy(), check.com, herr, margin, dbox, dself, check.q, exact
    )
