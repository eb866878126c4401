"""Grasp scenarios: whole-body plans with committed steps, the reach, the ball in PyBullet, one closed-loop run."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest
from loopkit import CountingPlanner
from shapely.geometry import Polygon

from services.commands.simulate import simulate_main
from stepopt.config import ConfigError, from_dict
from stepopt.control import ControlError, WalkingController
from stepopt.control.grasp import GraspMotion, GraspParams, GraspRelease, PlannedPosture
from stepopt.geometry.obstacles import Box, PolygonHole
from stepopt.loop import InProcessPlanner, Observation
from stepopt.loop.grasp import GraspPhase
from stepopt.planner.plan import Plan
from stepopt.planning import GoalPlanner, WalkClearance, keep_out, with_walk_clearance
from stepopt.robot import Robot, load_robot
from stepopt.scene import HandGoal, Scene, load_scene, parse_scene
from stepopt.sim.runner import SimConfig, Simulation
from stepopt.sim.world import build_world
from stepopt.walking import PatternGenerator, Stance
from stepopt.wholebody import WholeBodyConfig

pytestmark = pytest.mark.sim

SCENES = Path(__file__).resolve().parents[1] / "models" / "scenes"
START = {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}}


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture(scope="module")
def planner() -> GoalPlanner:
    return GoalPlanner()


def ground_scene(x: float = 0.9, y: float = -0.25) -> Scene:
    return parse_scene({"version": 1, "start": START, "goal": {"hand": [x, y, 0.05], "side": "right"}, "obstacles": []})


def _gripper(robot: Robot, q: np.ndarray) -> pin.SE3:
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, q)
    return data.oMf[robot.model.getFrameId("r_gripper")]


def test_goal_planner_keeps_committed_steps_and_reaches_the_ball(planner: GoalPlanner, robot: Robot) -> None:
    scene = ground_scene()
    first = planner.plan(scene)
    committed = list(first.footsteps[:2])
    moved = scene.with_goal(HandGoal((1.0, -0.05, 0.05), "right"))
    plan = planner.plan(moved, committed)
    assert plan.committed == 2 and list(plan.footsteps[:2]) == committed
    sides = [s.side for s in plan.footsteps]
    assert all(a != b for a, b in zip(sides, sides[1:])), sides
    posture = PlannedPosture.from_plan(robot, plan, "right")
    assert np.linalg.norm(posture.gripper.translation - [1.0, -0.05, 0.05]) < 0.01
    # The planned posture stands on the plan's last two footprints.
    data = robot.model.createData()
    pin.framesForwardKinematics(robot.model, data, posture.q)
    last = {s.side: s for s in plan.footsteps}
    for side, frame in (("left", "l_sole"), ("right", "r_sole")):
        p = data.oMf[robot.model.getFrameId(frame)].translation
        assert np.allclose(p[:2], [last[side].x, last[side].y], atol=5e-3) and abs(p[2]) < 5e-3
    # A stance goal still goes to the footstep planner.
    stance = parse_scene({"version": 1, "start": START, "goal": {"x": 0.5, "y": 0.0, "theta": 0.0}})
    assert "posture" not in planner.plan(stance).to_json()


def test_a_replan_after_walked_steps_keeps_their_warm_start_unless_the_target_moved_far() -> None:
    """A hand goal replanned with the plan's first steps committed starts warm from its remaining steps and keeps
    their count for a target 1.4 cm off (cold, such replans searched the count again and planned one to four more
    steps, which shuffled at the table); a target moved ``restep_move`` or more searches the count again."""
    planner = GoalPlanner()
    scene = load_scene(SCENES / "grasp_table_front.json")
    assert isinstance(scene.goal, HandGoal)
    first = planner.plan(scene)
    n = len(first.footsteps)
    point = np.asarray(scene.goal.point)
    near = scene.with_goal(HandGoal(tuple(point + [0.01, -0.01, 0.0]), scene.goal.side))
    for k in (3, n - 2):
        planner.wholebody.warm_start = None
        planner.plan(scene)  # the warm start is the first plan again
        plan = planner.plan(near, list(first.footsteps[:k]))
        assert plan.stats.warm and plan.committed == k
        assert len(plan.footsteps) == n, (k, [(s.x, s.y) for s in plan.footsteps])
        assert np.linalg.norm(np.asarray(plan.wholebody.hand) - near.goal.point) < 0.01  # type: ignore[union-attr,operator]
    far = scene.with_goal(HandGoal(tuple(point + [0.0, planner.wholebody.config.restep_move + 0.02, 0.0]), "right"))
    planner.wholebody.warm_start = None
    planner.plan(scene)
    plan = planner.plan(far, list(first.footsteps[:3]))
    assert not plan.stats.warm and plan.committed == 3
    assert planner.wholebody.last_warm_failure is None  # cold at once: no warm attempt failed first
    with pytest.raises(ConfigError, match="restep_move"):
        from_dict(WholeBodyConfig, {"restep_move": -0.01}, "wholebody")


def test_reach_brings_the_model_gripper_to_the_planned_grasp(planner: GoalPlanner, robot: Robot) -> None:
    """Kinematic run (no physics) of the walk and the reach: way-point, target, planned CoM, feet undisturbed."""
    scene = ground_scene()
    plan = planner.plan(scene)
    pg = PatternGenerator(Stance.of(scene.left, scene.right), plan.footsteps)
    ctrl = WalkingController(robot)
    ctrl.settle(pg.sample())
    params = GraspParams(duration=2.0)
    target = np.array(scene.goal.point)
    phase = GraspPhase(robot, "right", target, params)
    planned = PlannedPosture.from_plan(robot, plan, "right")
    closest = np.inf  # of the model gripper to the way-point
    feet = 0.0
    t_end = pg.schedule.last_touch_down + params.duration + 0.5
    while pg.t < t_end:
        sample = phase.apply(pg.step(), pg.schedule, plan, ctrl)
        q = ctrl.step(sample)
        feet = max(feet, *(ctrl.tracking_errors(sample)[k] for k in ("left_sole", "right_sole")))
        m = phase.motion
        if m is not None and m.started:
            waypoint = m.hand(m.t0 + params.waypoint_fraction * params.duration).pose.translation
            closest = min(closest, float(np.linalg.norm(_gripper(robot, q).translation - waypoint)))
    assert waypoint[2] == pytest.approx(target[2] + params.lift, abs=1e-9)
    assert np.linalg.norm(waypoint[:2] - target[:2]) == pytest.approx(params.approach, abs=1e-9)
    assert closest < 0.03  # the hand lags the spline while joints (elbow, chest) sit on their limits
    assert feet < 1e-3
    M = _gripper(robot, q)
    assert np.linalg.norm(M.translation - target) < 1e-3
    assert np.linalg.norm(pin.log3(M.rotation.T @ planned.gripper.rotation)) < 0.02
    com = pin.centerOfMass(robot.model, robot.model.createData(), q)
    assert np.linalg.norm(com - planned.com) < 5e-3


def test_a_reach_given_up_returns_continuously_to_the_walk(robot: Robot) -> None:
    """CoM blend and posture reference are continuous when the reach is given up, and back to the walk after."""
    q = robot.q0.copy()
    q[7:] += 0.2  # some other final posture
    plan = Plan.from_json(
        {
            "footsteps": [],
            "posture": dict(zip(robot.joint_names, q[7:].tolist())),
            "base": q[:7].tolist(),
            "hand": [0.0, 0.0, 0.0],
            "target": [0.0, 0.0, 0.0],
            "com": [0.0, 0.0, 0.0],
        }
    )
    planned = PlannedPosture.from_plan(robot, plan, "right")
    scene = ground_scene()
    pg = PatternGenerator(Stance.of(scene.left, scene.right), [])
    ctrl = WalkingController(robot)
    ctrl.settle(pg.sample())
    params = GraspParams(duration=2.0, release_time=0.5)
    motion = GraspMotion(planned, np.array([0.4, -0.2, 0.6]), 0.0, 0.0, robot.q0_joints, params)
    motion.start(ctrl.gripper_pose("right"), np.eye(3))
    sample = pg.step()
    for _ in range(199):  # to t = 1 s, mid-reach
        sample = pg.step()
    mid = motion.blend(sample)
    joints = motion.posture_reference(sample.t)
    release = GraspRelease(motion, sample.t, joints, np.eye(3), np.eye(3))
    back = release.blend(sample)
    assert np.allclose(back.com, mid.com) and np.allclose(back.com_vel, mid.com_vel)  # C1 at the switch
    assert np.allclose(back.zmp_ref, mid.zmp_ref)
    assert np.allclose(release.posture_reference(sample.t), joints)
    assert not release.done(sample.t)
    later = replace(sample, t=sample.t + 0.5)
    assert release.done(later.t)
    assert np.allclose(release.blend(later).com, later.com) and np.allclose(
        release.posture_reference(later.t), robot.q0_joints
    )


def test_grasp_params_and_plan_errors_name_the_problem(robot: Robot) -> None:
    with pytest.raises(ControlError, match="waypoint_fraction"):
        GraspParams(waypoint_fraction=1.0)
    with pytest.raises(ControlError, match="duration"):
        GraspParams(duration=0.0)
    with pytest.raises(ControlError, match="rise_fraction"):
        GraspParams(rise_fraction=0.7)
    with pytest.raises(ControlError, match="whole-body planner"):
        PlannedPosture.from_plan(robot, Plan.from_json({"footsteps": []}), "right")


def test_tall_boxes_get_a_walking_keep_out_for_the_footprints_only() -> None:
    table = Box(-1.8, 0.0, 0.375, 0.6, 1.0, 0.75)
    crate = Box(1.0, 1.0, 0.15, 0.4, 0.4, 0.3)  # top at 0.3 m: the hanging hands pass over it
    scene = load_scene(SCENES / "sim_grasp_behind.json").with_obstacles((table, crate))
    wide = with_walk_clearance(scene, WalkClearance(distance=0.3))
    assert wide.obstacles[:2] == (table, crate)  # the boxes stay (the posture keeps off them)
    (hole,) = wide.obstacles[2:]
    assert isinstance(hole, PolygonHole)
    xs, ys = zip(*hole.vertices)
    assert (min(xs), max(xs), min(ys), max(ys)) == pytest.approx((-2.4, -1.2, -0.8, 0.8))
    assert keep_out(table, 0.0).ground_shape().equals(table.ground_shape())


@pytest.mark.slow
def test_a_ball_far_in_on_a_table_is_planned_without_the_walking_clearance() -> None:
    """0.6 m in from the edge it is out of reach from 0.35 m off the table: the plan (and its replan) goes closer."""
    scene = parse_scene(
        {
            "version": 1,
            "start": START,
            "goal": {"hand": [2.15, -0.15, 0.8], "side": "right"},
            "obstacles": [{"type": "box", "x": 2.15, "y": 0.0, "z": 0.375, "sx": 1.2, "sy": 1.2, "sz": 0.75}],
        }
    )
    planner = GoalPlanner()
    plan = planner.plan(scene)
    assert planner.clearance_dropped == 1
    assert float(np.linalg.norm(np.asarray(plan.to_json()["hand"]) - scene.goal.point)) <= 0.005
    box = scene.obstacles[0].ground_shape()
    gaps = [box.distance(Polygon(scene.foot.corners(np.array([f.x, f.y, f.theta])))) for f in plan.footsteps[-2:]]
    assert min(gaps) < WalkClearance().distance
    replan = planner.plan(scene, list(plan.footsteps[:2]))  # same goal: the clearance is not tried again
    assert planner.clearance_dropped == 1 and replan.committed == 2


def test_a_hand_below_a_raised_way_point_rises_first(robot: Robot) -> None:
    """A ball on a table beside the hanging hand: the hand goes up before it goes sideways over the edge."""
    planned = PlannedPosture(robot.q0.copy(), pin.SE3.Identity(), np.eye(3), np.zeros(3))
    params = GraspParams()
    start = pin.SE3(np.eye(3), np.array([0.0, -0.35, 0.65]))
    table_ball = np.array([0.0, -0.6, 0.8])
    motion = GraspMotion(planned, table_ball, 0.0, 0.0, robot.q0_joints, params)
    motion.start(start, np.eye(3))
    p = motion.hand(params.rise_fraction * params.duration).pose.translation
    assert p[:2] == pytest.approx(start.translation[:2], abs=1e-9)
    assert p[2] == pytest.approx(table_ball[2] + params.lift, abs=1e-9)
    assert motion.hand(params.duration).pose.translation == pytest.approx(table_ball)
    ground = GraspMotion(planned, np.array([0.3, -0.3, 0.05]), 0.0, 0.0, robot.q0_joints, params)
    ground.start(start, np.eye(3))  # the way-point is below the hand: no rise
    assert ground.hand(params.rise_fraction * params.duration).pose.translation[2] < start.translation[2]


def test_a_ball_put_on_a_table_edge_falls_and_rests_on_the_floor_before_the_first_plan(robot: Robot) -> None:
    scene = parse_scene(
        {
            "version": 1,
            "start": START,
            "goal": {"hand": [-1.5, 0.1, 0.78], "side": "right"},
            "obstacles": [{"type": "box", "x": -1.8, "y": 0.0, "z": 0.375, "sx": 0.6, "sy": 1.0, "sz": 0.75}],
        }
    )
    with build_world(scene, robot) as world:
        ball = world.ball_position()
        assert world.ball_speed() < 0.01
        assert ball[2] == pytest.approx(world.params.ball_radius, abs=2e-3) and ball[0] > -1.45


def test_the_ball_rests_on_the_table_and_the_hand_passes_through_it(robot: Robot) -> None:
    scene = load_scene(SCENES / "sim_grasp_table.json")
    with build_world(scene, robot) as world:
        ball = world.ball_position()
        top = scene.obstacles[0].z + 0.5 * scene.obstacles[0].sz
        assert ball[2] == pytest.approx(top + world.params.ball_radius, abs=2e-3)
        assert world.ball_speed() < 0.01
        # The right hand and finger do not collide with it; the other links do.
        hand = world.link_index["r_hand"]
        arm = world.link_index["r_forearm"]
        world.place_ball(np.array([1.7, -0.5, 0.9]))
        for _ in range(800):
            world.step()
        moved = world.ball_position()
        assert moved[:2] == pytest.approx([1.7, -0.5], abs=5e-3) and moved[2] == pytest.approx(ball[2], abs=2e-3)
        pos = world.ball_position()
        world.set_configuration(robot.q0)

        def touches(link: int) -> bool:
            s = pb.getLinkState(world.body, link, physicsClientId=world.client)
            pb.resetBasePositionAndOrientation(world.ball_body, s[0], (0, 0, 0, 1), physicsClientId=world.client)
            pb.performCollisionDetection(physicsClientId=world.client)
            return bool(pb.getContactPoints(world.body, world.ball_body, link, -1, physicsClientId=world.client))

        left = world.link_index["l_hand"]
        assert not touches(hand) and touches(arm) and touches(left)
        world.set_grasping_hand("left")  # an event gave the ball to the left hand
        assert touches(hand) and not touches(left)
        world.place_ball(pos)


@pytest.mark.slow
def test_grasp_on_the_ground_meets_the_done_criteria_and_the_error_is_measured() -> None:
    """One closed-loop run in PyBullet: the ball on the floor, whole-body plan, walk, reach."""
    scene = load_scene(SCENES / "sim_grasp_ground.json")
    last: dict[str, np.ndarray] = {}

    def spy(sim: Simulation, m: Observation) -> None:  # read PyBullet directly, apart from the summary code
        w = sim.world
        link = w.link_index[sim.robot.config.right_gripper]
        last["hand"] = np.array(
            pb.getLinkState(w.body, link, computeForwardKinematics=True, physicsClientId=w.client)[4]
        )
        last["ball"] = np.array(pb.getBasePositionAndOrientation(w.ball_body, physicsClientId=w.client)[0])

    config = SimConfig()
    sim = Simulation(scene, InProcessPlanner(config.loop.planner), (), config, on_cycle=spy)
    s = sim.run().to_json()
    assert json.dumps(s)  # plain JSON
    assert s["fell"] is False, s["fall_reason"]
    assert s["steps_executed"] == s["steps_planned"] >= 2
    assert s["landing_error_max_m"] <= 0.03
    assert s["zmp_in_support_ratio"] >= 0.95
    assert s["grasp_error_m"] == pytest.approx(float(np.linalg.norm(last["hand"] - last["ball"])), abs=1e-9)
    assert s["grasp_error_m"] <= 0.02
    assert np.linalg.norm(last["ball"] - scene.goal.point) < 0.01  # the ball was not knocked away
    assert sim.loop.pg is not None
    assert s["sim_time_s"] > sim.loop.pg.schedule.last_touch_down + config.loop.grasp.duration


@pytest.mark.slow
@pytest.mark.service
def test_ball_moved_while_walking_through_the_planner_service(tmp_path: Path) -> None:
    """`stepopt simulate` (planner service over Zenoh on loopback): the ball moves at 2.5 s, the walk is replanned
    with the committed steps kept, and the hand ends on the ball where it was put."""
    out = tmp_path / "summary.json"
    scene, script = SCENES / "sim_grasp_moved.json", SCENES / "sim_grasp_moved.events.json"
    assert simulate_main([str(scene), "--script", str(script), "--json", str(out), "--perception", "truth"]) == 0
    s = json.loads(out.read_text())
    assert s["fell"] is False, s["fall_reason"]
    assert s["events_applied"] == 1 and s["plan_changes_applied"] >= 1
    assert s["steps_executed"] == s["steps_planned"]
    assert s["landing_error_max_m"] <= 0.03
    assert s["zmp_in_support_ratio"] >= 0.95
    assert s["grasp_error_m"] <= 0.02
    # The final stance followed the ball 35 cm to the left: it stands around y = 0.08 for the first place, about
    # 0.23 for the second (the whole-body SQP leans and reaches the rest of the way).
    y = [landing["measured"][1] for landing in s["landings"][-2:]]
    assert np.mean(y) > 0.18


@pytest.mark.slow
def test_ball_on_a_table_behind_the_robot_is_grasped_without_touching_the_table() -> None:
    """The robot turns round to a table behind it and grasps the ball on it, in process."""
    scene = load_scene(SCENES / "sim_grasp_behind.json")
    config = SimConfig()
    s = Simulation(scene, InProcessPlanner(config.loop.planner), (), config).run().to_json()
    assert s["fell"] is False, s["fall_reason"]
    assert s["steps_executed"] == s["steps_planned"]
    assert s["landing_error_max_m"] <= 0.03
    assert s["zmp_in_support_ratio"] >= 0.95
    assert s["grasp_error_m"] <= 0.02
    assert s["obstacle_contact_cycles"] == 0  # neither the walk nor the reach brushes the table


def test_a_late_plan_is_asked_again_only_while_a_step_of_the_hand_goal_can_change(robot: Robot) -> None:
    """A plan that changes a step which lifted off meanwhile is refused (``CommittedStepError``). The loop then asks
    again with the steps now committed, but for a hand goal only while some step lies beyond the commit horizon, or
    when the target moved more than ``restep_distance`` from the plan's: with every step committed a new plan could
    only add steps after the last stance (it did, for a 1-2 cm change: four shuffling steps at the table,
    ``sim_grasp_side_left``), and the reach follows the ball from the last stance instead."""
    planner = CountingPlanner()
    sim = Simulation(ground_scene(1.6, -0.25), planner, (), SimConfig(), robot=robot)
    sim.start()
    loop = sim.loop
    assert loop.pg is not None and loop.current_plan is not None
    sched = loop.pg.schedule
    assert sched.n >= 4

    def late() -> Plan:  # the current plan with its first step moved by 1 cm: planned before that step lifted off
        plan = loop.current_plan
        assert plan is not None
        steps = list(plan.footsteps)
        steps[0] = replace(steps[0], x=steps[0].x + 0.01)
        return replace(plan, footsteps=steps)

    try:
        while loop.pg.n_committed < 1:
            sim.cycle()
        assert len(loop.committed()) < sched.n  # steps are left to change
        before = planner.requests
        loop._apply_plan(late())
        assert planner.requests == before + 1
        while len(loop.committed()) < sched.n:
            sim.cycle()
        before, rejected = planner.requests, loop.recorder.plan_changes_rejected
        loop._apply_plan(late())
        assert loop.recorder.plan_changes_rejected == rejected + 1
        assert planner.requests == before  # nothing left to change: not asked again
        goal = loop.scene.goal
        assert isinstance(goal, HandGoal)
        far = (goal.point[0], goal.point[1] + 0.1, goal.point[2])  # beyond restep_distance: worth more steps
        loop.scene = loop.scene.with_goal(HandGoal(far, goal.side))
        loop._apply_plan(late())
        assert planner.requests == before + 1
    finally:
        sim.plant.close()
