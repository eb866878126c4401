"""Stack of tasks (stepopt.control) on the real HRP-2-class model."""

from __future__ import annotations

import math

import numpy as np
import pinocchio as pin
import pytest

from stepopt.config import ConfigError
from stepopt.control import (
    ComTask,
    ControlError,
    FrameTask,
    GazeTask,
    OrientationTask,
    PositionTask,
    PostureTask,
    SolverConfig,
    StackOfTasks,
    WalkingController,
    WalkingControllerConfig,
    WaypointTrajectory,
)
from stepopt.robot import load_robot
from stepopt.walking import PatternGenerator, Stance

DT = 0.005  # [s]


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def _placement(robot, q, frame: str) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId(frame)].copy()


def _com(robot, q) -> np.ndarray:
    return pin.centerOfMass(robot.model, robot.model.createData(), q).copy()


def _feet_stack(robot, q, config: SolverConfig = SolverConfig()) -> tuple[StackOfTasks, list]:
    """Stack with both soles held where they are at ``q`` (priorities 1 and 2)."""
    sot = StackOfTasks(robot.model, config)
    feet = []
    for i, frame in enumerate(("l_sole", "r_sole")):
        task = FrameTask(robot.model, frame, gain=50.0)
        task.set_target(_placement(robot, q, frame))
        sot.add(task, i + 1)
        feet.append(task)
    return sot, feet


def _run(sot: StackOfTasks, q: np.ndarray, cycles: int) -> tuple[np.ndarray, list]:
    history = []
    for _ in range(cycles):
        qd, reports = sot.solve(q, DT)
        q = sot.integrate(q, qd, DT)
        history.append((q, qd, reports))
    return q, history


def _perturbed_q0(robot) -> np.ndarray:
    """``q0`` with every joint moved by ``0.05 sin(k)`` [rad], ``k`` its rank in name order (away from any
    symmetry, and the same perturbation whatever order the Pinocchio version gives the joints)."""
    q = robot.q0.copy()
    rank = {name: k for k, name in enumerate(sorted(robot.joint_names))}
    q[7:] += 0.05 * np.sin([rank[name] for name in robot.joint_names])
    return q


def test_one_task_is_the_pseudo_inverse_law(robot):
    """Equation (1): one task, no damping, no active limit -> q̇ = J⁺ ė*."""
    q = _perturbed_q0(robot)
    sot = StackOfTasks(robot.model, SolverConfig(damping=0.0, singular_damping=0.0, limits=False))
    task = PositionTask(robot.model, "l_gripper", gain=10.0)
    M = _placement(robot, q, "l_gripper")
    task.set_target(pin.SE3(M.rotation, M.translation + [0.02, -0.01, 0.03]))
    sot.add(task, 1)
    qd, _ = sot.solve(q, DT)
    term = task.evaluate(sot.kinematics)
    assert np.allclose(qd, np.linalg.pinv(term.J) @ term.velocity, atol=1e-10)


def test_lower_priority_task_leaves_higher_levels_unchanged(robot):
    """Adding gripper, gaze and posture below feet/CoM/waist leaves their J_i q̇ unchanged to 1e-9."""
    q = _perturbed_q0(robot)
    sot, feet = _feet_stack(robot, q)
    M = _placement(robot, q, "r_sole")
    feet[1].set_target(pin.SE3(M.rotation, M.translation + [0.01, -0.01, 0.01]), np.array([0.3, 0, 0.2, 0, 0, 0.1]))
    com = ComTask(gain=10.0)
    com.set_target(_com(robot, q) + [0.01, 0.01, -0.01], [0.1, 0.0, 0.0])
    waist = OrientationTask(robot.model, "base_link", gain=10.0)
    waist.set_target(pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.05, 0.1), np.zeros(3)))
    sot.add(com, 3)
    sot.add(waist, 4)
    higher = [*feet, com, waist]
    qd_before, _ = sot.solve(q, DT)
    achieved = [t.evaluate(sot.kinematics).J @ qd_before for t in higher]

    gripper = FrameTask(robot.model, "l_gripper", gain=50.0)
    gripper.set_target(pin.SE3(pin.rpy.rpyToMatrix(0.3, -0.5, 0.2), np.array([0.8, 0.6, 1.2])))  # out of reach
    gaze = GazeTask(robot.model, "head_cam_left", gain=20.0)
    gaze.set_target([0.5, -2.0, 0.3])
    posture = PostureTask(robot.model, robot.q0_joints[::-1].copy(), gain=50.0)
    sot.add(gripper, 5)
    sot.add(gaze, 6)
    sot.add(posture, 7)
    qd_after, reports = sot.solve(q, DT)
    assert np.abs(qd_after - qd_before).max() > 0.1  # [rad/s]: the lower tasks did move the robot
    assert any(r.saturated for r in reports[4:])  # ... up to the joint limits
    for task, before in zip(higher, achieved):
        after = task.evaluate(sot.kinematics).J @ qd_after
        assert np.abs(after - before).max() < 1e-9, task.name
    assert [r.priority for r in reports] == [1, 2, 3, 4, 5, 6, 7]


def _converge_case(robot, name: str):
    """(task, priority-3 target setter, error function) for each task kind, feet held."""
    model, q = robot.model, robot.q0.copy()
    if name == "swing_foot":
        task = FrameTask(model, "r_sole", gain=20.0)
        task.set_target(pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, 0.2), np.array([0.1, -0.12, 0.05])))
    elif name == "com":
        task = ComTask(gain=20.0)
        task.set_target(_com(robot, q) + [0.02, 0.04, -0.02])
    elif name == "com_xy":
        task = ComTask(gain=20.0, axes="xy")
        task.set_target(_com(robot, q) + [-0.01, -0.05, 0.3])
    elif name == "waist":
        task = OrientationTask(model, "base_link", gain=20.0)
        task.set_target(pin.SE3(pin.rpy.rpyToMatrix(0.03, 0.05, 0.15), np.zeros(3)))
    elif name == "gaze":
        task = GazeTask(model, "head_cam_left", gain=20.0)
        task.set_target([2.0, 0.8, 0.6])
    elif name == "gripper":
        task = FrameTask(model, "l_gripper", gain=20.0)
        M = _placement(robot, q, "l_gripper")
        task.set_target(pin.SE3(M.rotation @ pin.exp3(np.array([0.0, 0.3, 0.1])), M.translation + [0.1, 0.0, 0.1]))
    elif name == "posture":
        ref = robot.q0_joints
        arms = [i for i, n in enumerate(robot.joint_names) if n.startswith(("l_sh", "r_sh", "l_el", "r_el", "neck"))]
        ref[arms] += 0.2
        task = PostureTask(model, ref, gain=20.0)
    else:
        raise AssertionError(name)
    return q, task


@pytest.mark.parametrize("name", ["swing_foot", "com", "com_xy", "waist", "gaze", "gripper", "posture"])
def test_task_converges_on_reachable_target(robot, name):
    q, task = _converge_case(robot, name)
    sot, feet = _feet_stack(robot, q)
    if name == "swing_foot":
        sot.remove(feet[1])
    sot.add(task, 3)
    if name != "posture":
        sot.add(PostureTask(robot.model, robot.q0_joints, gain=1.0), 4)
    q, _ = _run(sot, q, 300)  # 1.5 s at K = 20 /s: e(T) ~ e(0) exp(-30)
    sot.kinematics.update(q)
    assert np.linalg.norm(task.evaluate(sot.kinematics).error) < 1e-6
    for foot in feet:
        if foot in sot:
            assert np.linalg.norm(foot.evaluate(sot.kinematics).error) < 1e-6
    assert sot.limits.contains(q)


def _straight_right_leg(robot) -> np.ndarray:
    q = robot.q0.copy()
    for joint in ("r_hip_pitch", "r_knee", "r_ankle_pitch"):
        q[7 + robot.joint_names.index(joint)] = 0.0
    q[7 + robot.joint_names.index("r_knee")] = 1e-4  # almost straight: singular for vertical motion
    return q


def test_damping_bounds_velocity_at_straight_knee(robot):
    """Pulling a straight leg's sole down (out of reach): damped q̇ stays bounded, undamped explodes."""
    q = _straight_right_leg(robot)

    def stack(config):
        sot = StackOfTasks(robot.model, config)
        waist = FrameTask(robot.model, "base_link", gain=20.0)
        waist.set_target(_placement(robot, q, "base_link"))
        foot = FrameTask(robot.model, "r_sole", gain=20.0)
        M = _placement(robot, q, "r_sole")
        foot.set_target(pin.SE3(M.rotation, M.translation - [0.0, 0.0, 0.03]))
        sot.add(waist, 1)
        sot.add(foot, 2)
        return sot

    damped = stack(SolverConfig(limits=False))
    undamped = stack(SolverConfig(damping=0.0, singular_damping=0.0, limits=False))
    qd_damped, _ = damped.solve(q, DT)
    qd_undamped, _ = undamped.solve(q, DT)
    assert np.abs(qd_undamped).max() > 100.0  # [rad/s]: what the plain pseudo-inverse asks
    assert np.abs(qd_damped).max() < 20.0
    _, history = _run(damped, q, 300)
    peak = max(np.abs(qd).max() for _, qd, _ in history)
    assert np.isfinite(peak) and peak < 20.0


def test_joint_limits_never_exceeded_with_target_out_of_reach(robot):
    q = robot.q0.copy()
    sot, _ = _feet_stack(robot, q)
    com = ComTask(gain=50.0)
    com.set_target(_com(robot, q))
    hand = PositionTask(robot.model, "l_gripper", gain=50.0)
    hand.set_target(pin.SE3(np.eye(3), np.array([2.0, 1.0, 1.5])))  # ~2 m away
    sot.add(com, 3)
    sot.add(hand, 4)
    sot.add(PostureTask(robot.model, robot.q0_joints, gain=1.0), 5)
    lim = sot.limits
    qi = q
    saturated = set()
    for _ in range(400):
        qd, reports = sot.solve(qi, DT)
        qi = sot.integrate(qi, qd, DT)
        assert np.all(qi[7:] >= lim.q_min) and np.all(qi[7:] <= lim.q_max)
        assert np.all(np.abs(qd[6:]) <= lim.v_max)
        saturated.update(n for r in reports for n in r.saturated)
    assert saturated  # the run did push joints onto their limits
    at_limit = np.minimum(qi[7:] - lim.q_min, lim.q_max - qi[7:]) < 1e-2
    assert at_limit.any()


def _walk(steps: int, length: float, turn: float) -> list[dict]:
    """Footprints along an arc: the stance midline advances by ``length`` [m] and turns by ``turn`` [rad] per step."""
    out, mid, th = [], np.zeros(2), 0.0
    for i in range(steps):
        side = "right" if i % 2 == 0 else "left"
        if i < steps - 1:  # the last step closes the stance
            th += turn
            mid = mid + length * np.array([math.cos(th), math.sin(th)])
        y = -0.095 if side == "right" else 0.095
        foot = mid + y * np.array([-math.sin(th), math.cos(th)])
        out.append({"side": side, "x": float(foot[0]), "y": float(foot[1]), "theta": th})
    return out


def test_walking_controller_tracks_pattern_generator(robot):
    pg = PatternGenerator(Stance.from_pose(), _walk(steps=5, length=0.2, turn=0.1))
    ctrl = WalkingController(robot)
    q = ctrl.settle(pg.sample())
    worst: dict[str, float] = {}
    limits = ctrl.stack.limits
    while not pg.finished:
        sample = pg.step()
        q = ctrl.step(sample)
        assert q.shape == (robot.model.nq,) and limits.contains(q)
        for key, value in ctrl.tracking_errors(sample).items():
            worst[key] = max(worst.get(key, 0.0), value)
    assert worst["left_sole"] < 5e-3 and worst["right_sole"] < 5e-3
    assert worst["com"] < 5e-3
    assert worst["left_sole_rot"] < 5e-3 and worst["right_sole_rot"] < 5e-3 and worst["waist_rot"] < 5e-3
    final = pg.footsteps[-1]
    sole = _placement(robot, q, "l_sole" if final.side == "left" else "r_sole")
    assert np.allclose(sole.translation[:2], [final.x, final.y], atol=5e-3)


def test_walking_controller_gripper_follows_waypoint_spline(robot):
    pg = PatternGenerator(Stance.from_pose(), [])
    ctrl = WalkingController(robot)
    ctrl.settle(pg.sample())
    start = ctrl.gripper_pose("right")
    goal = pin.SE3(start.rotation @ pin.exp3(np.array([0.0, -0.4, 0.0])), start.translation + [0.15, 0.05, 0.2])
    waypoint = start.translation + [0.05, -0.1, 0.15]
    traj = WaypointTrajectory(start, goal, t0=0.1, t1=1.1, waypoints=[waypoint], waypoint_times=[0.6])
    assert np.allclose(traj(0.6).pose.translation, waypoint) and np.allclose(traj(1.1).twist, 0.0)
    ctrl.set_gripper_trajectory("right", traj)
    ctrl.set_gaze_target(goal.translation)
    errors = []
    for _ in range(300):  # 1.5 s
        sample = pg.step()
        q = ctrl.step(sample)
        ref = traj(sample.t).pose
        errors.append(np.linalg.norm(_placement(robot, q, "r_gripper").translation - ref.translation))
        if abs(sample.t - 0.6) < DT / 2:
            assert errors[-1] < 5e-3
    assert errors[-1] < 1e-4
    assert max(ctrl.tracking_errors(sample).values()) < 1e-4  # feet, CoM, waist undisturbed


def test_config_rejects_gain_above_control_rate():
    with pytest.raises(ControlError, match="1/dt"):
        WalkingControllerConfig.from_mapping({"dt": 0.005, "gains": {"com": 500.0}})
    with pytest.raises(ConfigError, match=r"controller\.solver\.dampin: unknown option; did you mean 'damping'"):
        WalkingControllerConfig.from_mapping({"solver": {"dampin": 0.1}})
