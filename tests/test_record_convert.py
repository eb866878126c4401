"""Converters: stepopt types in, messages out that validate against their topic's schema and mean the same thing."""

from __future__ import annotations

import base64
import json
import math
from pathlib import Path

import cv2
import numpy as np
import pinocchio as pin
import pytest

from services.protocol.messages import ErrorCode, ProtocolError
from services.recording import error_reply_message, plan_reply_message, plan_request_message, protocol_schemas
from stepopt.errors import InfeasibleError, SceneError
from stepopt.geometry.obstacles import Bar, Box, CircleHole, PolygonHole
from stepopt.planner import FootstepPlanner
from stepopt.record import topics as T
from stepopt.record.convert.balance import com_zmp_scene, measured_balance_entity, planned_balance_entity
from stepopt.record.convert.camera import compressed_image, tracked_windows
from stepopt.record.convert.footsteps import executed_step_scene, footsteps_scene
from stepopt.record.convert.obstacles import bar_axis_quat, obstacles_scene
from stepopt.record.convert.perception import PerceivedObject, perceived_objects_message, perceived_scene
from stepopt.record.convert.plans import reply_footsteps, reply_footsteps_scene, reply_status, solve_stats_message
from stepopt.record.convert.robot import frame_transforms, link_frames, robot_links_scene
from stepopt.record.convert.state import Sole, executed_step_message, robot_state_message
from stepopt.record.schemas import fast_validator, recorded_schema
from stepopt.robot import load_robot
from stepopt.scene import load_scene, parse_obstacle

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_123_456_789


def assert_valid(topic: T.Topic, message: dict) -> None:
    v = fast_validator(json.loads(recorded_schema(topic.schema, protocol_schemas())))
    errors = [f"{list(e.instance_path)}: {e.message}" for e in v.iter_errors(message)]
    assert not errors, f"{topic.name}: {errors[:3]}"


@pytest.fixture(scope="module")
def plan_and_scene():
    scene = load_scene(ROOT / "models" / "scenes" / "suite_straight.json")
    return FootstepPlanner().plan(scene), scene


@pytest.fixture(scope="module")
def robot():
    return load_robot()


def test_plan_messages_are_the_wire_payloads_and_validate(plan_and_scene) -> None:
    plan, scene = plan_and_scene
    committed = list(plan.footsteps[:1])
    request = plan_request_message(scene, committed, "r1", client_id="c", timeout_ms=500.0)
    assert request == {
        "version": 1,
        "scene": scene.to_json(),
        "committed": [committed[0].to_json()],
        "request_id": "r1",
        "client_id": "c",
        "timeout_ms": 500.0,
    }
    assert_valid(T.PLAN_REQUEST, request)
    reply = plan_reply_message(plan, "r1", 12.5)
    assert reply["request_id"] == "r1" and reply["footsteps"] == [f.to_json() for f in plan.footsteps]
    assert reply_status(reply) == "ok"
    assert_valid(T.PLAN_REPLY, reply)
    stats = solve_stats_message(T0, "r1", reply, 12.5, built=2)
    assert (stats["status"], stats["solve_ms"], stats["built"], stats["steps"], stats["iterations"]) == (
        "ok",
        plan.stats.solve_ms,
        2,
        len(plan.footsteps),
        plan.stats.iterations,
    )
    assert solve_stats_message(T0, "r1", reply, 12.5)["built"] == plan.stats.built  # read from the reply
    assert_valid(T.SOLVE_STATS, stats)
    steps, foot, committed = reply_footsteps(reply)
    assert (steps, foot, committed) == (plan.footsteps, plan.foot, plan.committed)
    assert reply_footsteps_scene(T0, reply) == footsteps_scene(T0, plan.footsteps, plan.foot, plan.committed, "r1")
    for error, code, field in [
        (InfeasibleError("blocked"), "infeasible", ""),
        (SceneError("obstacles[0].radius", "must be > 0"), "invalid_request", "scene.obstacles[0].radius"),
        (SceneError("committed[1]", "bad side"), "invalid_request", "committed[1]"),
        (ProtocolError(ErrorCode.TIMEOUT, "slow", "timeout_ms"), "timeout", "timeout_ms"),
    ]:
        err = error_reply_message(error, "r2")
        assert (reply_status(err), err["error"]["field"], err["request_id"]) == (code, field, "r2")
        assert_valid(T.PLAN_REPLY, err)
        s = solve_stats_message(T0, "r2", err, 3.0)
        assert (s["status"], s["iterations"], s["total_ms"]) == (code, 0, 3.0)
        assert_valid(T.SOLVE_STATS, s)
        with pytest.raises(SceneError, match="error reply"):
            reply_footsteps(err)
    with pytest.raises(ValueError, match="built"):
        solve_stats_message(T0, "r", reply, 1.0, built=-1)


def _yaw(q: dict) -> float:
    return 2.0 * math.atan2(q["z"], q["w"])


def test_footsteps_split_committed_and_planned_at_the_sole_poses(plan_and_scene) -> None:
    plan, _ = plan_and_scene
    k = 2
    msg = footsteps_scene(T0, plan.footsteps, plan.foot, committed=k, request_id="r1")
    assert_valid(T.FOOTSTEPS, msg)
    committed, planned = msg["entities"]
    assert (committed["id"], planned["id"]) == ("plan/committed", "plan/planned")
    cubes = committed["cubes"] + planned["cubes"]
    assert len(committed["cubes"]) == k and len(cubes) == len(plan.footsteps)
    for f, c in zip(plan.footsteps, cubes, strict=True):
        assert c["pose"]["position"]["x"] == pytest.approx(f.x) and c["pose"]["position"]["y"] == pytest.approx(f.y)
        assert math.remainder(_yaw(c["pose"]["orientation"]) - f.theta, 2 * math.pi) == pytest.approx(0.0, abs=1e-12)
        assert (c["size"]["x"], c["size"]["y"]) == (plan.foot.length, plan.foot.width)
        assert (c["color"]["b"] > c["color"]["r"]) == (f.side == "left")  # blue left, red right
    assert min(c["color"]["a"] for c in committed["cubes"]) > max(c["color"]["a"] for c in planned["cubes"])
    with pytest.raises(ValueError, match="committed"):
        footsteps_scene(T0, plan.footsteps, plan.foot, committed=len(plan.footsteps) + 1)
    executed = executed_step_scene(T0, 3, "left", (1.0, 0.2, 0.1), plan.foot)
    assert_valid(T.EXECUTED, executed)
    assert executed["entities"][0]["id"] == "executed/3"
    step = executed_step_message(T0, 4.2, 3, plan.footsteps[3], (1.0, 0.2, 0.1))
    assert_valid(T.EXECUTED_STEPS, step)
    assert step["planned"] == {"x": plan.footsteps[3].x, "y": plan.footsteps[3].y, "theta": plan.footsteps[3].theta}


@pytest.mark.parametrize("theta", [0.0, 0.4, math.pi / 2, -2.5])
def test_a_bar_cylinder_lies_along_the_bar(theta: float) -> None:
    q = bar_axis_quat(theta)
    R = pin.Quaternion(q["w"], q["x"], q["y"], q["z"]).toRotationMatrix()
    assert R[:, 2] == pytest.approx([math.cos(theta), math.sin(theta), 0.0], abs=1e-12)


def test_obstacles_draw_every_kind_and_carry_their_exact_json() -> None:
    obstacles = (
        CircleHole(1.0, 0.5, 0.2),
        PolygonHole(((2.0, 0.0), (3.0, 0.0), (3.0, 1.0), (2.0, 1.0))),
        Bar(4.6, -1.0, 4.6, 1.0, 0.025),
        Box(6.0, 0.0, 0.4, 0.8, 1.2, 0.8, 0.3),
    )
    msg = obstacles_scene(T0, obstacles)
    assert_valid(T.OBSTACLES, msg)
    assert msg["deletions"][0]["type"] == 1  # everything older is replaced
    for o, e in zip(obstacles, msg["entities"], strict=True):
        meta = {kv["key"]: kv["value"] for kv in e["metadata"]}
        assert parse_obstacle(json.loads(meta["obstacle"]), "o") == o
    circle, polygon, bar, box = msg["entities"]
    assert circle["cylinders"][0]["size"]["x"] == pytest.approx(0.4)
    assert len(polygon["triangles"][0]["points"]) == 6  # a convex quad: two triangles
    assert bar["cylinders"][0]["size"]["z"] == pytest.approx(2.0)
    assert box["cubes"][0]["size"] == {"x": 0.8, "y": 1.2, "z": 0.8}


def test_frame_transforms_are_pinocchio_link_placements(robot) -> None:
    data = robot.model.createData()
    q = robot.q0.copy()
    q[7:] += 0.1
    pin.framesForwardKinematics(robot.model, data, q)
    frames = link_frames(robot.model)
    msg = frame_transforms(T0, robot.model, data, frames)
    assert_valid(T.TF, msg)
    names = [t["child_frame_id"] for t in msg["transforms"]]
    assert set(names) >= {robot.config.root_link, robot.config.left_sole, robot.config.right_camera}
    assert len(names) == len(set(names)) == len(frames)
    for f, tr in zip(frames, msg["transforms"], strict=True):
        M = data.oMf[f]
        r = tr["rotation"]
        R = pin.Quaternion(r["w"], r["x"], r["y"], r["z"]).toRotationMatrix()
        assert [tr["translation"][k] for k in "xyz"] == pytest.approx(M.translation, abs=1e-12)
        assert pytest.approx(M.rotation, abs=1e-9) == R
        assert tr["parent_frame_id"] == "world"


def test_robot_links_draw_every_visual_in_its_link_frame(robot) -> None:
    visual = pin.buildGeomFromUrdf(robot.model, str(robot.config.urdf_path), pin.GeometryType.VISUAL)
    msg = robot_links_scene(T0, robot.model, visual)
    assert_valid(T.ROBOT_LINKS, msg)
    prims = sum(len(e["cubes"]) + len(e["cylinders"]) + len(e["spheres"]) for e in msg["entities"])
    assert prims == visual.ngeoms
    assert all(e["frame_locked"] and e["id"] == f"link/{e['frame_id']}" for e in msg["entities"])
    base = next(e for e in msg["entities"] if e["frame_id"] == robot.config.root_link)
    # models/robot/hrp2like.urdf: base_link visual <box size="0.16 0.26 0.16"/> at xyz="-0.01 0 0.06"
    assert base["cubes"][0]["size"] == pytest.approx({"x": 0.16, "y": 0.26, "z": 0.16})
    assert [base["cubes"][0]["pose"]["position"][k] for k in "xyz"] == pytest.approx([-0.01, 0.0, 0.06])


def test_robot_state_message(robot) -> None:
    left, right = Sole(0.0, 0.1, 0.0, 0.0, True, 300.0), Sole(0.0, -0.1, 0.0, 0.0, False, 0.0)
    support = [(0.12, 0.17), (-0.12, 0.17), (-0.12, 0.03), (0.12, 0.03)]
    msg = robot_state_message(
        T0,
        1.5,
        robot.q0,
        robot.joint_names,
        [0.01, 0.05, 0.8],
        [0.0, 0.05, 0.81],
        [0.03, 0.14],
        [0.0, 0.1],
        left,
        right,
        support,
        True,
    )
    assert_valid(T.ROBOT_STATE, msg)
    assert msg["zmp_error"] == pytest.approx(0.05) and msg["zmp_valid"]
    assert msg["joint_names"] == list(robot.joint_names) and len(msg["joint_positions"]) == len(robot.joint_names)
    off = robot_state_message(
        T0, 1.5, robot.q0, robot.joint_names, [0, 0, 0.8], [0, 0, 0.8], None, [0, 0], left, right, [], False
    )
    assert_valid(T.ROBOT_STATE, off)
    assert (off["zmp_valid"], off["zmp_error"], off["support"]) == (False, 0.0, [])
    with pytest.raises(ValueError, match="q"):
        robot_state_message(
            T0, 0.0, robot.q0[:-1], robot.joint_names, [0, 0, 0], [0, 0, 0], None, [0, 0], left, right, [], False
        )
    with pytest.raises(ValueError, match="com"):
        robot_state_message(
            T0, 0.0, robot.q0, robot.joint_names, [0, np.nan, 0], [0, 0, 0], None, [0, 0], left, right, [], False
        )


def test_balance_scene() -> None:
    com = np.column_stack([np.linspace(0, 1, 50), np.zeros(50), np.full(50, 0.81)])
    msg = com_zmp_scene(
        planned_balance_entity(T0, com, com[:, :2]),
        measured_balance_entity(T0, com[10], com[10, :2], [(0, 0), (1, 0), (1, 1)]),
    )
    assert_valid(T.COM_ZMP, msg)
    planned, measured = msg["entities"]
    assert [len(line["points"]) for line in planned["lines"]] == [50, 50]
    assert measured["lines"][0]["type"] == 1 and len(measured["spheres"]) == 3  # loop; CoM, its shadow, ZMP
    assert len(measured_balance_entity(T0, com[0], None, [])["spheres"]) == 2
    with pytest.raises(ValueError, match="com"):
        planned_balance_entity(T0, com[:, :2], com[:, :2])


def test_images_round_trip_through_opencv_in_the_right_channel_order() -> None:
    rgb = np.zeros((48, 64, 3), np.uint8)
    rgb[:, :, 0] = 255  # pure red in RGB
    rgb[10:20, 5:30, 1] = 128
    png = compressed_image(T0, rgb, "head_cam_left", fmt="png")
    assert_valid(T.CAMERA_LEFT, png)
    bgr = cv2.imdecode(np.frombuffer(base64.b64decode(png["data"]), np.uint8), cv2.IMREAD_COLOR)
    assert np.array_equal(bgr[:, :, ::-1], rgb)
    jpeg = compressed_image(T0, np.dstack([rgb, np.full((48, 64), 255, np.uint8)]), "head_cam_left")
    decoded = cv2.imdecode(np.frombuffer(base64.b64decode(jpeg["data"]), np.uint8), cv2.IMREAD_COLOR)
    assert decoded.shape == (48, 64, 3) and decoded[30, 40, 2] > 200  # still red (BGR index 2)
    grey = compressed_image(T0, np.full((8, 8), 7, np.uint8), "cam", fmt="png")
    assert cv2.imdecode(np.frombuffer(base64.b64decode(grey["data"]), np.uint8), cv2.IMREAD_UNCHANGED).max() == 7
    with pytest.raises(ValueError, match="uint8"):
        compressed_image(T0, np.zeros((4, 4, 3)), "cam")
    windows = tracked_windows(T0, [(10, 20, 30, 40)], ["bar"])
    assert_valid(T.CAMERA_LEFT_ANNOTATIONS, windows)
    assert [(p["x"], p["y"]) for p in windows["points"][0]["points"]] == [(10, 20), (40, 20), (40, 60), (10, 60)]
    with pytest.raises(ValueError, match="label"):
        tracked_windows(T0, [(0, 0, 1, 1)], ["a", "b"])


def test_perception_messages() -> None:
    objs = [
        PerceivedObject("bar-0", "bar", (4.6, 0.0, 0.025), 1.57, obstacle=0, confidence=0.8),
        PerceivedObject("ball", "ball", (1.0, 0.2, 0.8)),
    ]
    msg = perceived_objects_message(T0, 3.0, objs)
    assert_valid(T.PERCEIVED, msg)
    assert_valid(T.PERCEIVED_VIZ, perceived_scene(T0, objs))
    assert msg["objects"][1]["obstacle"] == -1
    with pytest.raises(ValueError, match="confidence"):
        perceived_objects_message(T0, 3.0, [PerceivedObject("x", "bar", (0, 0, 0), confidence=1.5)])


def test_foxglove_time_stamps() -> None:
    from stepopt.record.foxglove import stamp

    assert stamp(T0) == {"sec": 1_700_000_000, "nsec": 123_456_789}
    with pytest.raises(ValueError):
        stamp(-1)


def test_robot_state_from_a_real_pybullet_measurement(robot) -> None:
    from stepopt.record.convert.state import robot_state_from_measurement
    from stepopt.sim.sensors import Sensors
    from stepopt.sim.world import build_world
    from stepopt.walking import PatternGenerator

    scene = load_scene(ROOT / "models" / "scenes" / "sim_bar_moved.json")
    pg = PatternGenerator(scene.to_json()["start"])
    with build_world(scene, robot) as world:
        sensors = Sensors(world)
        for _ in range(5):
            world.step()
            sensors.accumulate()
        m = sensors.measure(0.005)
    msg = robot_state_from_measurement(T0, m, robot.joint_names, pg.sample())
    assert_valid(T.ROBOT_STATE, msg)
    assert msg["zmp_valid"] and msg["soles"]["left"]["in_contact"] and msg["soles"]["right"]["in_contact"]
    assert len(msg["support"]) >= 4 and msg["zmp_error"] < 0.05  # standing: the ZMP is where it was planned
    assert msg["joint_positions"] == pytest.approx(list(m.q[7:]))
