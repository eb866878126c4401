"""Independent check of a whole-body plan with Pinocchio (not the NLP's expressions).

The robot is placed with sole ``A`` on the last-but-one footprint: with the joints ``q_j``
and the base at identity, ``oM_base = F_A · (M_A)⁻¹`` where ``M_A`` is the sole's placement
computed by Pinocchio and ``F_A = (x_A, y_A, 0, Rz(θ_A))`` the footprint. Then, from
Pinocchio's forward kinematics of that full configuration:

1. the other sole lies on its footprint (position within 1e-4 m, sole normal vertical and
   heading within 1e-4 rad);
2. the gripper is within ``reach_tolerance`` of the target;
3. the CoM ground projection is inside the convex hull of both footprints (shapely) by at
   least ``margins.com`` (minus 1e-6 m);
4. every joint is within its URDF limits;
5. every box-sphere is at least ``margins.box`` from every box (exact point-box distance
   minus radius) and every self-collision pair of spheres at least ``margins.self`` apart;
6. with the URDF's real collision shapes (coal, :mod:`stepopt.wholebody.collision`), when a
   :class:`~stepopt.wholebody.collision.BodyCollisionModel` is given: every non-adjacent pair
   of link shapes at least ``exact_collision.self_clearance`` apart and every link shape at
   least ``exact_collision.box_clearance`` from every box.

The footprints themselves are checked by :func:`stepopt.planner.verify.verify_plan`.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import shapely

from stepopt.footsteps.step import Side
from stepopt.geometry.exact import footprint_polygon
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Box
from stepopt.robot import Robot
from stepopt.wholebody.collision import BodyCollisionModel, CollisionReport
from stepopt.wholebody.config import WholeBodyConfig

POSE_TOL = 1e-4  # [m], [rad]
LIMIT_TOL = 1e-6  # [rad]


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
    exact: CollisionReport | None = None


def box_distance(point: np.ndarray, box: Box) -> float:
    """Euclidean distance [m] of a point to a solid box (negative inside: minus the depth)."""
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    d = point - np.array([box.x, box.y, box.z])
    local = np.array([c * d[0] + s * d[1], -s * d[0] + c * d[1], d[2]])
    h = 0.5 * np.array([box.sx, box.sy, box.sz])
    out = np.abs(local) - h
    if np.all(out <= 0):
        return float(out.max())
    return float(np.linalg.norm(np.maximum(out, 0.0)))


def full_configuration(robot: Robot, q_joints: np.ndarray, side_a: Side, pose_a: np.ndarray,
                       data: pin.Data | None = None) -> np.ndarray:
    """Pinocchio ``q`` with sole ``side_a`` lying flat on the footprint ``pose_a = (x, y, θ)``.

    ``data``: scratch Pinocchio data (default: a new one).
    """
    model = robot.model
    data = model.createData() if data is None else data
    q = pin.neutral(model)
    q[7:] = q_joints
    fid = robot.frames.left_sole if side_a == "left" else robot.frames.right_sole
    pin.framesForwardKinematics(model, data, q)
    M_a = data.oMf[fid]
    F_a = pin.SE3(pin.utils.rpyToMatrix(0.0, 0.0, float(pose_a[2])), np.array([pose_a[0], pose_a[1], 0.0]))
    q[:7] = pin.SE3ToXYZQUAT(F_a * M_a.inverse())
    return q


def verify_posture(robot: Robot, config: WholeBodyConfig, foot: FootSize, q_joints: np.ndarray,
                   side_a: Side, pose_a: np.ndarray, pose_b: np.ndarray, hand_side: Side,
                   target: np.ndarray, boxes: list[Box],
                   collision: BodyCollisionModel | None = None,
                   data: pin.Data | None = None) -> PostureVerification:
    """Check the final posture standing on footprints ``pose_a`` (foot ``side_a``) and ``pose_b``.

    Args:
        collision: The URDF's collision shapes; ``None`` skips the exact check (6).
        data: Scratch Pinocchio data of ``robot.model`` (default: a new one, about 0.3 ms).
    """
    model = robot.model
    data = model.createData() if data is None else data
    v: list[str] = []
    q = full_configuration(robot, q_joints, side_a, pose_a, data)
    pin.framesForwardKinematics(model, data, q)
    com = pin.centerOfMass(model, data, q).copy()
    fid_b = robot.frames.right_sole if side_a == "left" else robot.frames.left_sole
    M_b = data.oMf[fid_b]
    eb = np.abs(M_b.translation - np.array([pose_b[0], pose_b[1], 0.0]))
    tilt = float(np.linalg.norm(M_b.rotation[:2, 2]))
    yaw_err = abs(float(np.arctan2(np.sin(np.arctan2(M_b.rotation[1, 0], M_b.rotation[0, 0]) - pose_b[2]),
                                   np.cos(np.arctan2(M_b.rotation[1, 0], M_b.rotation[0, 0]) - pose_b[2]))))
    if eb.max() > POSE_TOL or tilt > POSE_TOL or yaw_err > POSE_TOL:
        v.append(f"other sole off its footprint: position error {eb.round(5).tolist()} m, "
                 f"tilt {tilt:.2e}, yaw error {yaw_err:.2e} rad")
    gid = robot.frames.right_gripper if hand_side == "right" else robot.frames.left_gripper
    hand = data.oMf[gid].translation.copy()
    herr = float(np.linalg.norm(hand - np.asarray(target, float)))
    if herr > config.reach_tolerance:
        v.append(f"gripper {herr * 1e3:.1f} mm from the target (> {config.reach_tolerance * 1e3:.1f} mm)")
    hull = shapely.convex_hull(shapely.union(footprint_polygon(pose_a, foot), footprint_polygon(pose_b, foot)))
    pt = shapely.Point(com[0], com[1])
    margin = float(hull.exterior.distance(pt)) * (1.0 if hull.contains(pt) else -1.0)
    if margin < config.margins.com - 1e-6:
        v.append(f"CoM projection {margin * 1e3:.1f} mm inside the support polygon "
                 f"(< margin {config.margins.com * 1e3:.0f} mm)")
    lo, hi = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    for i in np.nonzero((q_joints < lo - LIMIT_TOL) | (q_joints > hi + LIMIT_TOL))[0]:
        v.append(f"joint {robot.joint_names[i]} = {q_joints[i]:.4f} rad outside [{lo[i]:.4f}, {hi[i]:.4f}]")
    centres = {}
    for s in config.spheres:
        M = data.oMf[model.getFrameId(s.frame)]
        centres[s.name] = M.act(np.asarray(s.offset, float))
    dbox = float("inf")
    for k, b in enumerate(boxes):
        for name in config.box_spheres:
            d = box_distance(centres[name], b) - config.sphere(name).radius
            dbox = min(dbox, d)
            if d < config.margins.box - 1e-6:
                v.append(f"body sphere {name} is {d * 1e3:.1f} mm from box {k} (< {config.margins.box * 1e3:.0f} mm)")
    dself = float("inf")
    for a, b in config.self_pairs:
        d = float(np.linalg.norm(centres[a] - centres[b])) - config.sphere(a).radius - config.sphere(b).radius
        dself = min(dself, d)
        if d < config.margins.self - 1e-6:
            v.append(f"self-collision: spheres {a} and {b} are {d * 1e3:.1f} mm apart")
    exact = None
    if collision is not None:
        cc = config.exact_collision
        exact = collision.report(q, boxes)
        for p in exact.self_contacts(cc.self_clearance):
            v.append(f"self-collision of the link shapes {p.a} and {p.b}: distance {p.distance * 1e3:.1f} mm "
                     f"(< {cc.self_clearance * 1e3:.0f} mm)")
        for p in exact.box_contacts(cc.box_clearance):
            v.append(f"link shape {p.a} is {p.distance * 1e3:.1f} mm from {p.b} (< {cc.box_clearance * 1e3:.0f} mm)")
    return PostureVerification(not v, v, hand, com, herr, margin, dbox, dself, q, exact)
