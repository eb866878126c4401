"""The HRP-2-class URDF: generator, Pinocchio vs PyBullet, numbers, standing."""

from __future__ import annotations

import os
import subprocess
import sys
import tempfile
import warnings
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from stepopt.robot import Robot, RobotConfig, RobotModelError, default_config_path, load_robot

ROBOT_DIR = Path(__file__).resolve().parents[1] / "models" / "robot"
URDF = ROBOT_DIR / "hrp2like.urdf"


@contextmanager
def captured_output() -> Iterator[list[str]]:
    """Capture what C/C++ code prints on file descriptors 1 and 2."""
    out: list[str] = []
    sys.stdout.flush()
    sys.stderr.flush()
    saved = os.dup(1), os.dup(2)
    with tempfile.TemporaryFile() as tmp:
        os.dup2(tmp.fileno(), 1)
        os.dup2(tmp.fileno(), 2)
        try:
            yield out
        finally:
            os.dup2(saved[0], 1)
            os.dup2(saved[1], 2)
            os.close(saved[0])
            os.close(saved[1])
            tmp.seek(0)
            out.append(tmp.read().decode(errors="replace"))


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture()
def client() -> Iterator[int]:
    cid = pb.connect(pb.DIRECT)
    yield cid
    pb.disconnect(cid)


def pb_joints(body: int, cid: int) -> dict[str, int]:
    """Joint name -> PyBullet joint index."""
    return {
        pb.getJointInfo(body, j, physicsClientId=cid)[1].decode(): j
        for j in range(pb.getNumJoints(body, physicsClientId=cid))
    }


def pb_link_frame(body: int, link: int, cid: int) -> pin.SE3:
    """World placement of a PyBullet link's URDF frame (the base's too)."""
    if link >= 0:
        state = pb.getLinkState(body, link, computeForwardKinematics=True, physicsClientId=cid)
        pos, orn = state[4], state[5]
    else:  # base: PyBullet reports its inertial frame, remove the local inertial offset
        com_pos, com_orn = pb.getBasePositionAndOrientation(body, physicsClientId=cid)
        local_pos, local_orn = pb.getDynamicsInfo(body, -1, physicsClientId=cid)[3:5]
        inv_pos, inv_orn = pb.invertTransform(local_pos, local_orn)
        pos, orn = pb.multiplyTransforms(com_pos, com_orn, inv_pos, inv_orn)
    return pin.XYZQUATToSE3(np.array([*pos, *orn]))


def test_generator_reproduces_committed_files() -> None:
    result = subprocess.run(
        [sys.executable, str(ROBOT_DIR / "generate.py"), "--check"],
        capture_output=True,
        text=True,
        timeout=30,
        check=False,
    )
    assert result.returncode == 0, result.stderr


def test_urdf_loads_in_pinocchio_without_warnings() -> None:
    with warnings.catch_warnings(record=True) as caught, captured_output() as printed:
        warnings.simplefilter("always")
        model = pin.buildModelFromUrdf(str(URDF), pin.JointModelFreeFlyer())
    assert model.nq == 37 and model.nv == 36
    assert not caught
    assert printed == [""]


def test_urdf_loads_in_pybullet_without_warnings(client: int) -> None:
    with captured_output() as printed:
        body = pb.loadURDF(str(URDF), physicsClientId=client)
    assert body >= 0
    assert printed == [""]


def test_30_revolute_joints_in_the_same_order(robot: Robot, client: int) -> None:
    body = pb.loadURDF(str(URDF), physicsClientId=client)
    infos = [
        pb.getJointInfo(body, j, physicsClientId=client) for j in range(pb.getNumJoints(body, physicsClientId=client))
    ]
    revolute = tuple(i[1].decode() for i in infos if i[2] == pb.JOINT_REVOLUTE)
    assert len(revolute) == 30
    assert revolute == robot.joint_names
    assert all(
        robot.model.joints[j].shortname() in ("JointModelRX", "JointModelRY", "JointModelRZ") for j in range(2, 32)
    )
    kinds = {i[2] for i in infos}
    assert kinds == {pb.JOINT_REVOLUTE, pb.JOINT_FIXED}


def test_joint_limits_are_consistent(robot: Robot, client: int) -> None:
    model = robot.model
    body = pb.loadURDF(str(URDF), physicsClientId=client)
    index = pb_joints(body, client)
    lower, upper = model.lowerPositionLimit[7:], model.upperPositionLimit[7:]
    assert np.all(lower < upper)
    assert np.all(lower <= robot.q0[7:]) and np.all(robot.q0[7:] <= upper)
    assert np.all(model.effortLimit[6:] > 0) and np.all(model.velocityLimit[6:] > 0)
    for k, name in enumerate(robot.joint_names):
        info = pb.getJointInfo(body, index[name], physicsClientId=client)
        assert info[8:12] == pytest.approx((lower[k], upper[k], model.effortLimit[6 + k], model.velocityLimit[6 + k]))
    # The legs mirror each other: the right range of a roll/yaw joint is minus the left one.
    i_l, i_r = robot.joint_names.index("l_hip_roll"), robot.joint_names.index("r_hip_roll")
    assert (lower[i_r], upper[i_r]) == pytest.approx((-upper[i_l], -lower[i_l]))


def test_same_total_and_link_masses(robot: Robot, client: int) -> None:
    model = robot.model
    body = pb.loadURDF(str(URDF), physicsClientId=client)
    n = pb.getNumJoints(body, physicsClientId=client)
    masses = {-1: pb.getDynamicsInfo(body, -1, physicsClientId=client)[0]}
    masses |= {j: pb.getDynamicsInfo(body, j, physicsClientId=client)[0] for j in range(n)}
    assert sum(masses.values()) == pytest.approx(58.0, abs=1e-9)
    assert pin.computeTotalMass(model) == pytest.approx(sum(masses.values()), abs=1e-12)
    # Pinocchio merges links attached by fixed joints into their moving parent.
    moving_mass = {name: 0.0 for name in ("root_joint", *robot.joint_names)}
    for link, mass in masses.items():
        j = link
        while j >= 0 and pb.getJointInfo(body, j, physicsClientId=client)[2] == pb.JOINT_FIXED:
            j = pb.getJointInfo(body, j, physicsClientId=client)[16]
        name = "root_joint" if j < 0 else pb.getJointInfo(body, j, physicsClientId=client)[1].decode()
        moving_mass[name] += mass
    for name, mass in moving_mass.items():
        assert model.inertias[model.getJointId(name)].mass == pytest.approx(mass, abs=1e-12), name


def test_frame_placements_match_pybullet(robot: Robot, client: int) -> None:
    model, data = robot.model, robot.data
    body = pb.loadURDF(str(URDF), useFixedBase=True, physicsClientId=client)
    index = pb_joints(body, client)
    rng = np.random.default_rng(3)
    for _ in range(10):
        q = pin.randomConfiguration(model, -np.ones(model.nq), np.ones(model.nq))
        q[:3] = rng.uniform(-1.0, 1.0, 3)
        base = pin.XYZQUATToSE3(q[:7])
        local_pos, local_orn = pb.getDynamicsInfo(body, -1, physicsClientId=client)[3:5]
        com = base * pin.XYZQUATToSE3(np.array([*local_pos, *local_orn]))
        pb.resetBasePositionAndOrientation(body, com.translation, pin.SE3ToXYZQUAT(com)[3:], physicsClientId=client)
        for k, name in enumerate(robot.joint_names):
            pb.resetJointState(body, index[name], q[7 + k], physicsClientId=client)
        pin.framesForwardKinematics(model, data, q)
        links = [(-1, "base_link")] + [
            (j, pb.getJointInfo(body, j, physicsClientId=client)[12].decode())
            for j in range(pb.getNumJoints(body, physicsClientId=client))
        ]
        for link, link_name in links:
            expected = data.oMf[model.getFrameId(link_name, pin.BODY)]
            actual = pb_link_frame(body, link, client)
            assert np.allclose(actual.translation, expected.translation, atol=1e-6), link_name
            assert np.allclose(actual.rotation, expected.rotation, atol=1e-6), link_name


def test_sole_is_a_024_by_014_box_on_the_sole_plane(robot: Robot, client: int) -> None:
    assert (robot.config.sole_length, robot.config.sole_width) == (0.24, 0.14)
    body = pb.loadURDF(str(URDF), physicsClientId=client)
    index = {
        pb.getJointInfo(body, j, physicsClientId=client)[12].decode(): j
        for j in range(pb.getNumJoints(body, physicsClientId=client))
    }
    for side in ("l", "r"):
        (shape,) = pb.getCollisionShapeData(body, index[f"{side}_foot"], physicsClientId=client)
        assert shape[2] == pb.GEOM_BOX
        assert shape[3][:2] == pytest.approx((0.24, 0.14))
    # The sole frame sits at the centre of the bottom face of the foot box.
    pin.framesForwardKinematics(robot.model, robot.data, robot.q0)
    for side in ("l", "r"):
        foot = robot.model.frames[robot.model.getFrameId(f"{side}_foot")]
        geometry = pin.buildGeomFromUrdf(robot.model, str(URDF), pin.COLLISION)
        (box,) = [g for g in geometry.geometryObjects if g.parentFrame == robot.model.getFrameId(f"{side}_foot")]
        sole = robot.model.frames[robot.model.getFrameId(f"{side}_sole")].placement
        bottom = box.placement.translation - np.array([0.0, 0.0, box.geometry.halfSide[2]])
        assert np.allclose(bottom, sole.translation, atol=1e-12)
        assert foot.parentJoint == robot.model.frames[robot.model.getFrameId(f"{side}_sole")].parentJoint


def test_half_sitting_soles_flat_feet_apart_and_com_height(robot: Robot) -> None:
    model, data = robot.model, robot.data
    pin.framesForwardKinematics(model, data, robot.q0)
    left, right = data.oMf[robot.frames.left_sole], data.oMf[robot.frames.right_sole]
    for sole in (left, right):
        assert sole.translation[2] == pytest.approx(0.0, abs=1e-12)
        assert np.allclose(sole.rotation, np.eye(3), atol=1e-12)
    assert left.translation[1] - right.translation[1] == pytest.approx(0.19, abs=1e-9)
    com = pin.centerOfMass(model, data, robot.q0)
    assert 0.75 <= com[2] <= 0.87
    # The CoM projects inside the support polygon (between the two soles).
    half = np.array([robot.config.sole_length, robot.config.sole_width]) / 2
    assert abs(com[0] - left.translation[0]) < half[0] / 2
    assert abs(com[1]) < 0.01
    knee = robot.joint_names.index("l_knee")
    assert 0.4 <= robot.q0[7 + knee] <= 1.0


def test_standing_straight_the_robot_is_about_154_m_tall(robot: Robot, client: int) -> None:
    body = pb.loadURDF(str(URDF), basePosition=[0.0, 0.0, 0.705], physicsClientId=client)
    links = range(-1, pb.getNumJoints(body, physicsClientId=client))
    top = max(pb.getAABB(body, j, physicsClientId=client)[1][2] for j in links)
    bottom = min(pb.getAABB(body, j, physicsClientId=client)[0][2] for j in links)
    assert top - bottom == pytest.approx(1.54, abs=0.03)


def test_stereo_cameras_are_optical_frames_014_apart(robot: Robot) -> None:
    pin.framesForwardKinematics(robot.model, robot.data, robot.q0)
    left, right = robot.data.oMf[robot.frames.left_camera], robot.data.oMf[robot.frames.right_camera]
    baseline = left.actInv(right.translation)
    assert baseline == pytest.approx([0.14, 0.0, 0.0], abs=1e-12)  # right camera along +x (right)
    assert left.rotation[:, 2] == pytest.approx([1.0, 0.0, 0.0], abs=1e-12)  # z forward
    assert left.rotation[:, 1] == pytest.approx([0.0, 0.0, -1.0], abs=1e-12)  # y down
    assert 1.3 < left.translation[2] < 1.5


def test_grippers_are_below_the_hands(robot: Robot) -> None:
    pin.framesForwardKinematics(robot.model, robot.data, robot.q0)
    for side, frame in (("l", robot.frames.left_gripper), ("r", robot.frames.right_gripper)):
        hand = robot.data.oMf[robot.model.getFrameId(f"{side}_hand")]
        grip = robot.data.oMf[frame]
        assert hand.actInv(grip.translation) == pytest.approx([0.0, 0.0, -0.13], abs=1e-12)


def test_stands_still_under_gravity_in_pybullet(robot: Robot, client: int) -> None:
    pb.setPhysicsEngineParameter(fixedTimeStep=1e-3, physicsClientId=client)
    pb.setGravity(0.0, 0.0, -9.81, physicsClientId=client)
    pb.createMultiBody(0.0, pb.createCollisionShape(pb.GEOM_PLANE, physicsClientId=client), physicsClientId=client)
    q0 = robot.q0
    body = pb.loadURDF(str(URDF), basePosition=q0[:3], baseOrientation=q0[3:7], physicsClientId=client)
    index = pb_joints(body, client)
    joints = [index[name] for name in robot.joint_names]
    for j, angle in zip(joints, q0[7:]):
        pb.resetJointState(body, j, angle, physicsClientId=client)
    efforts = [pb.getJointInfo(body, j, physicsClientId=client)[10] for j in joints]
    pb.setJointMotorControlArray(
        body, joints, pb.POSITION_CONTROL, targetPositions=list(q0[7:]), forces=efforts, physicsClientId=client
    )
    start = pb_link_frame(body, -1, client)
    assert start.translation == pytest.approx(q0[:3], abs=1e-6)
    for _ in range(5000):  # 5 s at 1 kHz
        pb.stepSimulation(physicsClientId=client)
    end = pb_link_frame(body, -1, client)
    assert abs(end.translation[2] - start.translation[2]) < 0.02
    assert np.linalg.norm(end.translation[:2] - start.translation[:2]) < 0.02
    assert end.rotation[2, 2] > np.cos(0.05)  # upright within 0.05 rad


def test_load_robot_default_path_is_the_bundled_model(robot: Robot) -> None:
    assert default_config_path() == ROBOT_DIR / "hrp2like.robot.toml"
    assert robot.config.urdf_path == URDF
    assert robot.model.names[1] == "root_joint"
    assert len(robot.joint_names) == 30 and robot.q0.shape == (37,)


def test_missing_config_raises_a_domain_error(tmp_path: Path) -> None:
    with pytest.raises(RobotModelError, match="not found"):
        load_robot(tmp_path / "nope.robot.toml")
    bad = tmp_path / "bad.robot.toml"
    text = (ROBOT_DIR / "hrp2like.robot.toml").read_text()
    bad.write_text(text.replace('urdf = "hrp2like.urdf"', f'urdf = "{URDF}"').replace('"l_sole"', '"l_foot_typo"'))
    with pytest.raises(RobotModelError, match="l_foot_typo"):
        load_robot(bad)


def test_config_is_frozen() -> None:
    config = RobotConfig.from_toml(default_config_path())
    with pytest.raises(AttributeError):
        config.sole_length = 0.3  # type: ignore[misc]
    with pytest.raises(TypeError):
        config.reference_posture["l_knee"] = 0.0  # type: ignore[index]


def test_a_second_humanoid_with_other_names_and_soles_works_through_its_config(tmp_path: Path, client: int) -> None:
    """Nothing depends on the bundled model's names or sizes: a humanoid whose every link and joint
    is renamed ("kid_…") and whose soles are 0.18 × 0.10 m loads from its own robot config, stands on
    its soles, matches PyBullet's joint order, and its CasADi kinematics match Pinocchio's."""
    from stepopt.kinematics import CasadiKinematics
    from tests.kid_robot import make_kid

    make_kid(tmp_path)
    kid = load_robot(tmp_path / "kid.robot.toml")
    assert kid.config.sole_length == pytest.approx(0.18) and kid.config.sole_width == pytest.approx(0.10)
    assert all(name.startswith("kid_") for name in kid.joint_names) and len(kid.joint_names) == 30
    pin.framesForwardKinematics(kid.model, kid.data, kid.q0)
    left, right = kid.data.oMf[kid.frames.left_sole], kid.data.oMf[kid.frames.right_sole]
    assert abs(left.translation[2]) < 1e-9 and abs(right.translation[2]) < 1e-9  # standing on z = 0
    body = pb.loadURDF(str(tmp_path / "kid.urdf"), physicsClientId=client)
    revolute = [
        n
        for n, j in sorted(pb_joints(body, client).items(), key=lambda kv: kv[1])
        if pb.getJointInfo(body, j, physicsClientId=client)[2] == pb.JOINT_REVOLUTE
    ]
    assert revolute == list(kid.joint_names)
    kin = CasadiKinematics(kid.model)
    rng = np.random.default_rng(5)
    for name in ("kid_l_sole", "kid_r_gripper", "kid_head_cam_left"):
        f = kin.frame_placement(name)
        for _ in range(5):
            q = pin.randomConfiguration(kid.model, -np.ones(kid.model.nq), np.ones(kid.model.nq))
            q[:3] = rng.uniform(-1, 1, 3)
            pin.framesForwardKinematics(kid.model, kid.data, q)
            p, R = f(q)
            expected = kid.data.oMf[kid.model.getFrameId(name)]
            assert np.abs(np.array(p).ravel() - expected.translation).max() < 1e-9
            assert np.abs(np.array(R) - expected.rotation).max() < 1e-9
