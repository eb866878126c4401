"""CasADi kinematics vs Pinocchio on the HRP-2-class model (and a small mixed-joint model)."""

from __future__ import annotations

import casadi as ca
import numpy as np
import pinocchio as pin
import pytest

from stepopt.kinematics import CasadiKinematics, KinematicsError
from stepopt.robot import Robot, load_robot

FRAMES = ("l_sole", "r_sole", "l_gripper", "r_gripper", "head_cam_left", "head_cam_right", "chest", "l_finger")
N_CONFIGS = 50
TOL = 1e-9


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture(scope="module")
def kin(robot: Robot) -> CasadiKinematics:
    return CasadiKinematics(robot.model)


@pytest.fixture(scope="module")
def configs(robot: Robot) -> list[np.ndarray]:
    """Random configurations within the joint limits, random base pose."""
    model = robot.model
    rng = np.random.default_rng(11)
    lower, upper = model.lowerPositionLimit.copy(), model.upperPositionLimit.copy()
    lower[:3], upper[:3] = -2.0, 2.0
    out = []
    for _ in range(N_CONFIGS):
        q = pin.randomConfiguration(model, lower, upper)
        q[:3] = rng.uniform(-2.0, 2.0, 3)
        out.append(q)
    return out


def placement(f: ca.Function, *args: np.ndarray) -> pin.SE3:
    p, R = f(*args)
    return pin.SE3(np.array(R), np.array(p).ravel())


def assert_se3_close(actual: pin.SE3, expected: pin.SE3, tol: float = TOL) -> None:
    assert np.abs(actual.translation - expected.translation).max() < tol
    assert np.abs(actual.rotation - expected.rotation).max() < tol


def test_frame_placements_match_pinocchio(robot: Robot, kin: CasadiKinematics, configs: list[np.ndarray]) -> None:
    model, data = robot.model, robot.data
    functions = {name: kin.frame_placement(name) for name in FRAMES}
    for q in configs:
        pin.framesForwardKinematics(model, data, q)
        for name, f in functions.items():
            assert_se3_close(placement(f, q), data.oMf[model.getFrameId(name)])


def test_base_pose_variants_match_pinocchio(robot: Robot, kin: CasadiKinematics, configs: list[np.ndarray]) -> None:
    model, data = robot.model, robot.data
    f_rpy = kin.frame_placement_base("l_gripper", "rpy")
    f_mat = kin.frame_placement_base("l_gripper", "matrix")
    c_rpy = kin.com_base("rpy")
    fid = model.getFrameId("l_gripper")
    for q in configs:
        pin.framesForwardKinematics(model, data, q)
        base = pin.XYZQUATToSE3(q[:7])
        rpy = pin.rpy.matrixToRpy(base.rotation)
        expected = data.oMf[fid]
        assert_se3_close(placement(f_rpy, base.translation, rpy, q[7:]), expected)
        assert_se3_close(placement(f_mat, base.translation, base.rotation, q[7:]), expected)
        com = np.array(c_rpy(base.translation, rpy, q[7:])).ravel()
        assert np.abs(com - pin.centerOfMass(model, data, q)).max() < TOL


def test_com_matches_pinocchio(robot: Robot, kin: CasadiKinematics, configs: list[np.ndarray]) -> None:
    com = kin.com()
    assert kin.total_mass == pytest.approx(pin.computeTotalMass(robot.model), abs=1e-12)
    for q in configs:
        expected = pin.centerOfMass(robot.model, robot.data, q)
        assert np.abs(np.array(com(q)).ravel() - expected).max() < TOL


def test_relative_placements_match_pinocchio(robot: Robot, kin: CasadiKinematics, configs: list[np.ndarray]) -> None:
    model, data = robot.model, robot.data
    targets = ("l_sole", "l_gripper", "r_gripper", "head_cam_left", "r_sole")
    single = {name: kin.relative_placement(name, "r_sole") for name in targets}
    multi = kin.relative_placements(targets, "r_sole")
    cam_in_gripper = kin.relative_placement("head_cam_right", "l_gripper")
    com_rel = kin.com_relative("r_sole")
    r_sole = model.getFrameId("r_sole")
    for q in configs:
        pin.framesForwardKinematics(model, data, q)
        oMr = data.oMf[r_sole]
        outputs = multi(q[7:])
        for k, name in enumerate(targets):
            expected = oMr.inverse() * data.oMf[model.getFrameId(name)]
            assert_se3_close(placement(single[name], q[7:]), expected)
            assert_se3_close(pin.SE3(np.array(outputs[2 * k + 1]), np.array(outputs[2 * k]).ravel()), expected)
        expected = data.oMf[model.getFrameId("l_gripper")].inverse() * data.oMf[model.getFrameId("head_cam_right")]
        assert_se3_close(placement(cam_in_gripper, q[7:]), expected)
        com = oMr.actInv(pin.centerOfMass(model, data, q))
        assert np.abs(np.array(com_rel(q[7:])).ravel() - com).max() < TOL


def test_relative_placement_involves_only_the_branch_joints(robot: Robot, kin: CasadiKinematics) -> None:
    qj = ca.SX.sym("qj", kin.nq_joints)
    p, R = kin.relative_placement("l_sole", "r_sole")(qj)
    used = set(np.nonzero(np.array(ca.DM(ca.jacobian(ca.vertcat(p, ca.vec(R)), qj).sparsity(), 1)).any(axis=0))[0])
    legs = {k for k, name in enumerate(robot.joint_names) if any(s in name for s in ("hip", "knee", "ankle"))}
    assert used == legs
    p, R = kin.relative_placement("l_gripper", "l_hand")(qj)
    assert ca.jacobian(ca.vertcat(p, ca.vec(R)), qj).nnz() == 0


def test_joint_jacobians_match_pinocchio(robot: Robot, kin: CasadiKinematics, configs: list[np.ndarray]) -> None:
    """d p / d q_joints from CasADi AD vs Pinocchio's LOCAL_WORLD_ALIGNED frame Jacobians."""
    model, data = robot.model, robot.data
    p_b, rpy_b, qj = ca.SX.sym("p", 3), ca.SX.sym("rpy", 3), ca.SX.sym("qj", kin.nq_joints)
    p, _ = kin.frame_placement_base("r_gripper")(p_b, rpy_b, qj)
    c = kin.com_base()(p_b, rpy_b, qj)
    p_rel, _ = kin.relative_placement("l_gripper", "r_sole")(qj)
    c_rel = kin.com_relative("r_sole")(qj)
    jac = ca.Function("jacobians", [p_b, rpy_b, qj], [ca.jacobian(p, qj), ca.jacobian(c, qj)])
    jac_rel = ca.Function("jacobians_rel", [qj], [ca.jacobian(p_rel, qj), ca.jacobian(c_rel, qj)])
    grip, l_grip, r_sole = (model.getFrameId(n) for n in ("r_gripper", "l_gripper", "r_sole"))
    lwa = pin.ReferenceFrame.LOCAL_WORLD_ALIGNED
    for q in configs[:20]:
        base = pin.XYZQUATToSE3(q[:7])
        J_p, J_c = (np.array(J) for J in jac(base.translation, pin.rpy.matrixToRpy(base.rotation), q[7:]))
        pin.computeJointJacobians(model, data, q)
        pin.framesForwardKinematics(model, data, q)
        assert np.abs(J_p - pin.getFrameJacobian(model, data, grip, lwa)[:3, 6:]).max() < TOL
        assert np.abs(J_c - pin.jacobianCenterOfMass(model, data, q)[:, 6:]).max() < TOL
        # Relative position p = R_r^T (p_f - p_r): dp/dq_k = R_r^T (v_f - v_r - w_r x (p_f - p_r)).
        oMr, oMf = data.oMf[r_sole], data.oMf[l_grip]
        J_r = pin.getFrameJacobian(model, data, r_sole, lwa)[:, 6:]
        J_f = pin.getFrameJacobian(model, data, l_grip, lwa)[:3, 6:]
        d = oMf.translation - oMr.translation
        expected = oMr.rotation.T @ (J_f - J_r[:3] - np.cross(J_r[3:].T, d).T)
        J_p_rel, J_c_rel = (np.array(J) for J in jac_rel(q[7:]))
        assert np.abs(J_p_rel - expected).max() < TOL
        com = data.com[0]
        expected_c = oMr.rotation.T @ (data.Jcom[:, 6:] - J_r[:3] - np.cross(J_r[3:].T, com - oMr.translation).T)
        assert np.abs(J_c_rel - expected_c).max() < TOL


def test_free_flyer_jacobian_matches_pinocchio_through_the_quaternion(
    robot: Robot, kin: CasadiKinematics, configs: list[np.ndarray]
) -> None:
    """J_casadi (3 x nq) · dq/dv (nq x nv) equals Pinocchio's J (3 x nv).

    dq/dv of the free-flyer: d xyz = R v_lin, d quat_xyz = (w I + [u]x) w_loc / 2,
    d quat_w = -u . w_loc / 2 (u, w: vector and scalar parts), identity for the joints.
    """
    model, data = robot.model, robot.data
    q_sym = ca.SX.sym("q", kin.nq)
    p, _ = kin.frame_placement("head_cam_left")(q_sym)
    jac = ca.Function("jacobians", [q_sym], [ca.jacobian(p, q_sym)])
    fid = model.getFrameId("head_cam_left")
    for q in configs[:10]:
        u, w = q[3:6], q[6]
        T = np.zeros((model.nq, model.nv))
        T[:3, :3] = pin.XYZQUATToSE3(q[:7]).rotation
        T[3:6, 3:6] = 0.5 * (w * np.eye(3) + pin.skew(u))
        T[6, 3:6] = -0.5 * u
        T[7:, 6:] = np.eye(model.nv - 6)
        J = pin.computeFrameJacobian(model, data, q, fid, pin.ReferenceFrame.LOCAL_WORLD_ALIGNED)[:3]
        assert np.abs(np.array(jac(q)) @ T - J).max() < TOL


def test_mixed_joint_types_match_pinocchio() -> None:
    """Unaligned revolute, continuous, prismatic and spherical joints on a free-flyer."""
    model = pin.Model()
    rng = np.random.default_rng(5)
    joints = [
        pin.JointModelFreeFlyer(),
        pin.JointModelRevoluteUnaligned(np.array([0.0, 0.6, 0.8])),
        pin.JointModelRUBZ(),
        pin.JointModelPrismaticUnaligned(np.array([0.6, 0.0, -0.8])),
        pin.JointModelPY(),
        pin.JointModelSpherical(),
        pin.JointModelRX(),
    ]
    parent = 0
    for k, joint in enumerate(joints):
        offset = pin.SE3.Random() if k else pin.SE3.Identity()
        parent = model.addJoint(parent, joint, offset, f"j{k}")
        model.appendBodyToJoint(parent, pin.Inertia.Random(), pin.SE3.Identity())
    model.addFrame(pin.Frame("tip", parent, pin.SE3.Random(), pin.FrameType.OP_FRAME))
    model.addFrame(pin.Frame("mid", 3, pin.SE3.Random(), pin.FrameType.OP_FRAME))
    data = model.createData()
    kin = CasadiKinematics(model)
    tip, rel, com = kin.frame_placement("tip"), kin.relative_placement("tip", "mid"), kin.com()
    for _ in range(10):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        q[:3] = rng.normal(size=3)
        pin.framesForwardKinematics(model, data, q)
        oMtip, oMmid = data.oMf[model.getFrameId("tip")], data.oMf[model.getFrameId("mid")]
        assert_se3_close(placement(tip, q), oMtip)
        assert_se3_close(placement(rel, q[7:]), oMmid.inverse() * oMtip)
        assert np.abs(np.array(com(q)).ravel() - pin.centerOfMass(model, data, q)).max() < TOL


def test_unknown_frame_raises_a_domain_error(kin: CasadiKinematics) -> None:
    with pytest.raises(KinematicsError, match="l_sol"):
        kin.frame_placement("l_sol")
    with pytest.raises(KinematicsError, match="floating base"):
        kin.relative_placement("l_sole", "universe")
    with pytest.raises(KinematicsError, match="rpy"):
        kin.frame_placement_base("l_sole", "euler")  # type: ignore[arg-type]


def test_fixed_base_model_uses_all_of_q(robot: Robot) -> None:
    model = pin.buildModelFromUrdf(str(robot.config.urdf_path))
    data = model.createData()
    kin = CasadiKinematics(model)
    assert not kin.has_free_flyer and kin.nq_joints == kin.nq == 30
    with pytest.raises(KinematicsError, match="free-flyer"):
        kin.com_base()
    f, com_rel = kin.frame_placement("l_gripper"), kin.com_relative("r_sole")
    q = pin.randomConfiguration(model)
    pin.framesForwardKinematics(model, data, q)
    assert_se3_close(placement(f, q), data.oMf[model.getFrameId("l_gripper")])
    expected = data.oMf[model.getFrameId("r_sole")].actInv(pin.centerOfMass(model, data, q))
    assert np.abs(np.array(com_rel(q)).ravel() - expected).max() < TOL
