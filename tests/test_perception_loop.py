"""Perception closes the loop: the walk follows the bar and the ball as the head cameras see them.

Closed-loop runs are short (a few simulated seconds, in process, 320x240 at 5 Hz): the world's
bar or ball is moved at t = 0 without telling the loop, so whatever the plan does about the
true place comes from the cameras. The camera mount is exact here and its extrinsic has a
calibrated size of uncertainty (calibration itself is tested in test_perception_calibration.py).
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np
import pinocchio as pin
import pytest
from loopkit import CountingPlanner
from shapely.geometry import LineString, Polygon

from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Bar
from stepopt.loop import InProcessPlanner
from stepopt.loop.events import Event, Move
from stepopt.loop.gaze import bar_ahead
from stepopt.perception.estimates import ExtrinsicSigma
from stepopt.perception.extrinsic import Extrinsic
from stepopt.planning import GoalPlanner
from stepopt.robot import Robot, load_robot
from stepopt.scene import HandGoal, Scene, parse_scene
from stepopt.sim.cameras import CameraParams, MountError
from stepopt.sim.perception_link import MirrorWorld, StereoConfig, StereoProcessor, world_truth
from stepopt.sim.runner import SimConfig, Simulation

pytestmark = pytest.mark.sim

START = {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}}
BAR_X, MOVE = 0.8, 0.12


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


def exact_stereo(robot: Robot, trace: bool = True) -> StereoConfig:
    """Exact mount, the extrinsic's uncertainty of a calibration (1 mm, 0.1°)."""
    ext = Extrinsic.nominal(robot, sigma=ExtrinsicSigma(0.001, math.radians(0.1)))
    return StereoConfig(camera=CameraParams(), mount_error=MountError(), extrinsic=ext, keep_trace=trace)


def bar_scene() -> Scene:
    return parse_scene(
        {
            "version": 1,
            "start": START,
            "goal": {"x": 1.6, "y": 0.0, "theta": 0.0},
            "obstacles": [{"type": "bar", "x0": BAR_X, "y0": -1.0, "x1": BAR_X, "y1": 1.0, "radius": 0.025}],
        }
    )


def sole_gap(robot: Robot, steps: Sequence[Footstep], bar: Bar) -> float:
    """Smallest distance [m] from the soles of ``steps`` to ``bar`` (negative: a sole on it)."""
    hl, hw = 0.5 * robot.config.sole_length, 0.5 * robot.config.sole_width
    corners = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    axis = LineString([(bar.x0, bar.y0), (bar.x1, bar.y1)])
    gaps = []
    for f in steps:
        R = np.array([[math.cos(f.theta), -math.sin(f.theta)], [math.sin(f.theta), math.cos(f.theta)]])
        sole = Polygon(corners @ R.T + np.array([f.x, f.y]))
        gaps.append(sole.distance(axis) - bar.radius if not sole.intersects(axis) else -bar.radius)
    return min(gaps)


def test_a_bar_moved_unseen_is_perceived_and_the_crossing_steps_follow_it(robot: Robot) -> None:
    """The bar is 12 cm further than the loop is told: the first plan would put a sole on it; the cameras
    see it within a frame or two, the loop sends it as an obstacle update, the replanned steps clear it."""
    scene = bar_scene()
    true_bar = Bar(BAR_X + MOVE, -1.0, BAR_X + MOVE, 1.0, 0.025)
    told = GoalPlanner().plan(scene)
    assert sole_gap(robot, told.footsteps, true_bar) < 0.0  # the property is not given for free
    config = SimConfig(max_time=2.0, perception=exact_stereo(robot))
    sim = Simulation(
        scene, InProcessPlanner(config.loop.planner), (Event(0.0, move=Move(0, dx=MOVE)),), config, robot=robot
    )
    axis_error: list[float] = []

    def look(s: Simulation, m) -> None:  # type: ignore[no-untyped-def]
        ahead = bar_ahead(s.loop.scene, s.loop.pg.schedule, s.t)
        if ahead is not None:
            cam = s.perception.processor.pose.camera_pose(m.q)  # type: ignore[union-attr]
            p = cam.actInv(ahead.point)
            axis_error.append(math.degrees(math.atan2(math.hypot(p[0], p[1]), p[2])))

    sim.on_cycle = look
    s = sim.run()
    assert s.perception is not None
    bar = s.perception["objects"]["bar"]
    assert bar["sent"] >= 1 and s.obstacles_perceived >= 1 and s.plan_changes_applied >= 1
    known = sim.loop.scene.obstacles[0]
    assert isinstance(known, Bar) and abs(known.x0 - true_bar.x0) < 0.01  # the loop's bar is the true one
    assert sole_gap(robot, sim.loop.pg.schedule.steps, true_bar) > 0.01  # the plan now clears the true bar
    assert not s.fell
    # The gaze keeps the bar in view (the neck at 0 sees the floor from 2.4 m only): seen in most frames.
    assert bar["frames"]["seen"] >= 0.8 * s.perception["frames_processed"]
    # The neck turns the camera toward the crossing point: 63° off-axis at the start; about 15° (the neck
    # pitch stops at 45°, the point is 59° below the horizon 0.8 m ahead) once turned.
    assert axis_error[0] > 50.0 and np.median(axis_error) < 25.0
    errs = [r["bar"]["error"] for r in s.perception["trace"] if "error" in r.get("bar", {})]
    assert max(errs) < 0.01


def test_a_ball_moved_unseen_becomes_the_hand_target(robot: Robot) -> None:
    """The ball lies 10 cm left of where the loop is told: the perceived centre becomes the goal (replanned),
    within the error of a ball seen 1.7 m away on the floor (1-3 cm at 320x240), not the truth itself."""
    told = (1.3, -0.25, 0.05)
    scene = parse_scene({"version": 1, "start": START, "goal": {"hand": list(told), "side": "right"}, "obstacles": []})
    moved = HandGoal((1.3, -0.15, 0.05), "right")
    planner = CountingPlanner()
    config = SimConfig(max_time=2.5, perception=exact_stereo(robot))
    sim = Simulation(scene, planner, (Event(0.0, goal=moved),), config, robot=robot)
    s = sim.run()
    true_ball = sim.truth.ball.position  # type: ignore[union-attr]
    goal = np.asarray(sim.loop.scene.goal.point)
    assert s.perception is not None and s.perception["objects"]["ball"]["sent"] >= 1
    assert s.retargets >= 1 and planner.requests >= 2
    assert np.linalg.norm(goal - true_ball) < 0.03
    assert np.linalg.norm(goal - true_ball) > 0.0
    assert np.linalg.norm(goal - np.array(told)) > 0.07
    assert s.events_applied == 0  # the move was seen, not told
    assert not s.fell


def test_the_mirror_world_renders_what_the_plant_renders(robot: Robot) -> None:
    """The perception process's own world, set to the simulation's truth, gives the same images."""
    scene = parse_scene(
        {
            "version": 1,
            "start": START,
            "goal": {"hand": [1.2, -0.2, 0.05], "side": "right"},
            "obstacles": [{"type": "bar", "x0": 0.9, "y0": -1.0, "x1": 0.9, "y1": 1.0, "radius": 0.025}],
        }
    )
    config = exact_stereo(robot, trace=False)
    sim = Simulation(scene, InProcessPlanner(), (), SimConfig(perception=config), robot=robot)
    mirror = MirrorWorld(scene, robot)
    try:
        w = sim.plant.world
        w.move_obstacle(0, Bar(1.0, -1.0, 1.1, 1.0, 0.025))  # moved, turned
        w.place_ball(np.array([1.1, -0.1, 0.3]))
        for _ in range(150):  # falling, turning
            w.step()
        q = robot.standing_at(scene.left, scene.right)
        q[7 + robot.joint_names.index("neck_pitch")] = 0.6
        w.set_configuration(q)
        truth = world_truth(w, q, 1.0)
        mirror.apply(truth)
        a = StereoProcessor(w, scene, config).camera.render(1.0).images
        b = StereoProcessor(mirror.world, scene, config).camera.render(1.0).images
        diff = np.abs(a.left.astype(int) - b.left.astype(int))
        assert diff.mean() < 0.5 and (diff > 30).mean() < 0.002
        assert np.abs(a.left.astype(int) - a.right.astype(int)).mean() > 1.0  # two different views
    finally:
        mirror.close()
        sim.plant.close()


def test_gaze_moves_the_neck_only(robot: Robot) -> None:
    """The gaze task's Jacobian has the neck's columns only (looking down never bends the chest, whose mass
    would sway the walk; the CoM task still compensates the head); the camera then looks at the point."""
    from stepopt.control import GazeTask, Kinematics, WalkingController
    from stepopt.walking import PatternGenerator, Stance

    kin = Kinematics(robot.model)
    kin.update(robot.q0)
    m = robot.model
    neck = {m.joints[m.getJointId(n)].idx_v for n in ("neck_yaw", "neck_pitch")}
    target = np.array([0.7, 0.0, 0.0])
    for joints, expected in ((("neck_yaw", "neck_pitch"), neck), (None, None)):
        task = GazeTask(m, robot.config.left_camera, 10.0, joints=joints)
        task.set_target(target)
        cols = set(np.flatnonzero(np.abs(task.evaluate(kin).J).sum(axis=0) > 1e-9).tolist())
        if expected is not None:
            assert cols == expected
        else:
            assert m.joints[m.getJointId("chest_pitch")].idx_v in cols  # unmasked, the chest would bend
    scene = bar_scene()
    pg = PatternGenerator(Stance.of(scene.left, scene.right), [])
    ctrl = WalkingController(robot)
    ctrl.settle(pg.sample())
    far = np.array([2.0, 0.0, 0.0])  # 35° below the horizon: inside the neck's pitch range (45°)
    ctrl.set_gaze_target(far)
    for _ in range(200):
        q = ctrl.step(pg.step())
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    cam = data.oMf[robot.model.getFrameId(robot.config.left_camera)]
    p = cam.actInv(far)
    assert math.atan2(math.hypot(p[0], p[1]), p[2]) < math.radians(1.0)


def test_gaze_targets_past_the_neck_stops_are_moved_where_it_can_look() -> None:
    """A bar 0.8 m ahead is 59° below the horizon; the neck pitches 45°: the target turns up to the reachable
    direction (the stack no longer re-solves for a joint on its stop every cycle), seen from the neck's base."""
    from stepopt.loop.gaze import NeckLimits, reachable

    limits = NeckLimits(pitch=(-0.52, 0.785), yaw=(-0.785, 0.785), margin=0.08)
    cam = np.array([0.1, 0.07, 1.4])
    R = np.eye(3)

    def angles(p: np.ndarray, R: np.ndarray = R) -> tuple[float, float]:
        d = R.T @ (p - cam)
        return math.atan2(d[1], d[0]), math.atan2(-d[2], math.hypot(d[0], d[1]))

    near = np.array([0.9, 0.07, 0.025])
    moved = reachable(near, cam, R, limits)
    assert angles(moved)[1] == pytest.approx(0.785 - 0.08, abs=1e-9) and angles(moved)[0] == pytest.approx(0.0)
    far = np.array([3.0, -0.5, 0.025])
    assert np.array_equal(reachable(far, cam, R, limits), far)  # reachable: unchanged
    side = np.array([0.6, 3.0, 1.4])  # 80° to the left, at eye height
    assert angles(reachable(side, cam, R, limits))[0] == pytest.approx(0.785 - 0.08, abs=1e-9)
    turned = pin.rpy.rpyToMatrix(0.0, 0.0, 1.0)  # the chest turned 57° to the left: now within reach
    assert np.allclose(reachable(side, cam, turned, limits), side)
    assert reachable(np.array([0.2, 0.0, 0.025]), cam, R, limits) is None  # under the head: released
    assert reachable(np.array([-1.0, 0.3, 0.025]), cam, R, limits) is None  # behind the neck: released
