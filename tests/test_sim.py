"""The PyBullet simulation: world, measurements, events, the closed loop, ``stepopt simulate``."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pybullet as pb
import pytest

from services.commands.simulate import simulate_main
from stepopt.footsteps.step import Footstep
from stepopt.loop import InProcessPlanner
from stepopt.loop.arcs import assign_arcs
from stepopt.loop.events import EventScript, EventsError, apply_event, parse_events
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene, parse_scene
from stepopt.sim.runner import Simulation
from stepopt.sim.sensors import Sensors, signed_distance_inside, support_polygon
from stepopt.sim.world import World, build_world
from stepopt.walking import Stance

START = {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}}
pytestmark = pytest.mark.sim

SUMMARY_FIELDS = (
    "fell",
    "steps_executed",
    "landing_error_max_m",
    "zmp_in_support_ratio",
    "grasp_error_m",
    "sim_time_s",
    "wall_time_s",
    "real_time_factor",
)


def scene_of(obstacles: list[dict], goal: dict | None = None) -> Scene:
    return parse_scene(
        {"version": 1, "start": START, "goal": goal or {"x": 0.8, "y": 0.0, "theta": 0.0}, "obstacles": obstacles}
    )


def test_the_in_process_planner_reports_a_timeout_as_an_error_update() -> None:
    """A plan past its budget is an error update the loop records (it keeps the plan it walks), not an
    exception out of ``request`` that would stop the simulation."""
    from stepopt.planner import PlannerConfig

    planner = InProcessPlanner(PlannerConfig(cold_timeout_ms=0.01))
    planner.request(scene_of([]), [])
    (update,) = planner.poll()
    assert update.plan is None and update.error is not None and "budget" in update.error


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture()
def holes_world(robot: Robot) -> Iterator[World]:
    scene = scene_of(
        [
            {"type": "circle_hole", "x": 0.7, "y": 0.0, "radius": 0.15},
            {"type": "polygon_hole", "vertices": [[1.2, -0.4], [1.5, -0.3], [1.4, 0.0]]},
            {"type": "bar", "x0": 2.0, "y0": -0.5, "x1": 2.0, "y1": 0.5, "radius": 0.03},
        ],
        goal={"x": 2.5, "y": 0.0, "theta": 0.0},
    )
    with build_world(scene, robot) as world:
        yield world


def ground_height(world: World, x: float, y: float) -> float:
    """Height [m] of the first surface hit by a vertical ray at (x, y), ignoring the robot."""
    hits = pb.rayTestBatch([[x, y, 0.5]] * 1, [[x, y, -2.0]], physicsClientId=world.client)
    body, _, frac = hits[0][:3]
    assert body >= 0 and body != world.body
    return 0.5 - frac * 2.5


def stand(world: World, seconds: float, sensors: Sensors, push: tuple[float, float, float] | None = None):
    m = None
    for k in range(int(round(seconds / 0.005))):
        for _ in range(5):
            if push is not None:
                pb.applyExternalForce(world.body, -1, push, [0, 0, 0], pb.LINK_FRAME, physicsClientId=world.client)
            world.step()
            sensors.accumulate()
        m = sensors.measure(0.005 * (k + 1))
        if m.fell:
            break
    return m


def test_holes_are_pits_and_the_floor_is_flat_elsewhere(holes_world: World) -> None:
    depth = holes_world.params.pit_depth
    assert ground_height(holes_world, 0.7, 0.0) == pytest.approx(-depth, abs=1e-3)
    assert ground_height(holes_world, 0.7, 0.14) == pytest.approx(-depth, abs=1e-3)  # near the rim, inside
    assert ground_height(holes_world, 1.37, -0.22) == pytest.approx(-depth, abs=1e-3)  # inside the triangle
    for x, y in [(0.7, 0.17), (0.3, 0.0), (1.0, 0.3), (-1.5, 1.5), (1.3, 0.2)]:
        assert ground_height(holes_world, x, y) == pytest.approx(0.0, abs=1e-6), (x, y)
    # The bar lies on the floor: its top is at 2 r.
    assert ground_height(holes_world, 2.0, 0.2) == pytest.approx(0.06, abs=1e-4)


def test_an_object_over_a_hole_falls_in(holes_world: World) -> None:
    c = holes_world.client
    box = pb.createMultiBody(
        1.0,
        pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[0.05] * 3, physicsClientId=c),
        basePosition=[0.7, 0.0, 0.1],
        physicsClientId=c,
    )
    holes_world.step(1000)
    assert pb.getBasePositionAndOrientation(box, physicsClientId=c)[0][2] < -0.4


def test_standing_robot_measured_zmp_lies_between_the_feet(robot: Robot) -> None:
    with build_world(scene_of([]), robot) as world:
        sensors = Sensors(world)
        m = stand(world, 1.0, sensors)
        assert not m.fell
        assert m.left.in_contact and m.right.in_contact
        assert m.left.normal_force + m.right.normal_force == pytest.approx(9.81 * sensors.total_mass, rel=0.02)
        assert m.zmp_in_support
        assert abs(m.zmp[1]) < 0.03 and abs(m.zmp[0] - m.com[0]) < 0.02  # static: ZMP under the CoM
        assert m.q[2] == pytest.approx(robot.q0[2], abs=0.01)
        assert m.left.xy_yaw == pytest.approx([0.0, 0.095, 0.0], abs=2e-3)


def test_a_pushed_robot_is_detected_as_fallen(robot: Robot) -> None:
    with build_world(scene_of([]), robot) as world:
        m = stand(world, 3.0, Sensors(world), push=(0.0, 400.0, 0.0))
        assert m.fell, "a 400 N side push for seconds must topple the robot"
        assert "below" in m.fall_reason or "touches the floor" in m.fall_reason


def test_zmp_inside_polygon_geometry() -> None:
    square = support_polygon(np.array([[0, 0], [1, 0], [1, 1], [0, 1], [0.5, 0.5]], dtype=float))
    assert len(square) == 4
    assert signed_distance_inside(square, np.array([0.5, 0.5])) == pytest.approx(0.5)
    assert signed_distance_inside(square, np.array([1.5, 0.5])) == pytest.approx(-0.5)


def test_events_move_obstacles_in_the_scene_and_the_world(holes_world: World) -> None:
    events = parse_events(
        [{"t": 2.0, "move": {"obstacle": 2, "dx": 0.15}}, {"t": 1.0, "goal": {"x": 3.0, "y": 0.5, "theta": 0.0}}],
        holes_world.scene,
    )
    script = EventScript(events)
    assert script.due(0.5) == []
    (goal,) = script.due(1.0)
    scene = apply_event(holes_world.scene, goal)
    assert scene.goal.x == 3.0
    (move,) = script.due(5.0)
    scene = apply_event(scene, move)
    holes_world.set_scene(scene)
    assert scene.obstacles[2].x0 == pytest.approx(2.15)
    assert ground_height(holes_world, 2.15, 0.2) == pytest.approx(0.06, abs=1e-4)
    assert ground_height(holes_world, 2.0, 0.2) == pytest.approx(0.0, abs=1e-6)
    with pytest.raises(EventsError) as err:
        parse_events([{"t": 1.0, "move": {"obstacle": 9, "dx": 0.1}}], holes_world.scene)
    assert err.value.field == "events[0].move.obstacle"


def test_steps_over_a_bar_get_a_high_arc() -> None:
    scene = scene_of([{"type": "bar", "x0": 0.4, "y0": -1.0, "x1": 0.4, "y1": 1.0, "radius": 0.03}])
    steps = [
        Footstep("right", 0.2, -0.095),
        Footstep("left", 0.7, 0.095),
        Footstep("right", 0.7, -0.095),
        Footstep("left", 1.0, 0.095),
    ]
    arcs = assign_arcs(Stance.of(scene.left, scene.right), steps, scene)
    assert arcs[0] is None and arcs[3] is None
    assert arcs[1] is not None and arcs[2] is not None and arcs[1].clearance > 0.06


@pytest.fixture(scope="module")
def short_walk(robot: Robot):
    return Simulation(scene_of([]), InProcessPlanner(), robot=robot).run()


@pytest.mark.slow
def test_a_short_walk_lands_every_step_within_3_cm(short_walk) -> None:
    s = short_walk
    assert not s.fell, s.fall_reason
    assert s.steps_executed == s.steps_planned >= 3
    assert s.landing_error_max_m < 0.03
    assert s.goal_error_m < 0.03
    assert 0.0 < s.zmp_in_support_ratio <= 1.0
    assert s.grasp_error_m is None
    assert s.real_time_factor == pytest.approx(s.sim_time_s / s.wall_time_s)


@pytest.mark.slow
def test_summary_json_has_the_fields(short_walk) -> None:
    d = json.loads(json.dumps(short_walk.to_json()))
    for key in SUMMARY_FIELDS:
        assert key in d
    assert {"controller", "physics", "cycle"} <= set(d["timing"])


def test_simulate_inprocess_writes_the_summary(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(scene_of([]).to_json()))
    events = tmp_path / "events.json"
    events.write_text(json.dumps([{"t": 0.5, "goal": {"x": 0.6, "y": 0.0, "theta": 0.0}}]))
    out = tmp_path / "summary.json"
    code = simulate_main(
        [
            str(scene),
            "--inprocess",
            "--script",
            str(events),
            "--json",
            str(out),
            "--max-time",
            "1.5",
            "--format",
            "json",
        ]
    )
    assert code == 0
    d = json.loads(out.read_text())
    assert all(k in d for k in SUMMARY_FIELDS)
    assert d["sim_time_s"] == pytest.approx(1.5, abs=0.01) and d["events_applied"] == 1
    assert json.loads(capsys.readouterr().out) == d


def test_simulate_rejects_an_invalid_scene(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    scene = tmp_path / "bad.json"
    scene.write_text(json.dumps({"version": 1, "start": START}))
    assert simulate_main([str(scene), "--inprocess"]) == 2
    assert json.loads(capsys.readouterr().err)["error"]["field"] == "goal"


def test_stabilizer_moves_the_com_reference_against_a_forward_dcm_error() -> None:
    from stepopt.control.stabilizer import Stabilizer, StabilizerParams
    from stepopt.walking import PatternGenerator

    pg = PatternGenerator(
        Stance(Footstep("left", 0.0, 0.095), Footstep("right", 0.0, -0.095)),
        [Footstep("right", 0.2, -0.095), Footstep("left", 0.2, 0.095)],
    )
    stab = Stabilizer(StabilizerParams(), com_height=0.81, dt=0.005)
    support = support_polygon(np.array([[0.12, 0.165], [-0.12, 0.165], [-0.12, -0.165], [0.12, -0.165]]))
    sample = pg.sample()
    ahead = sample.com + np.array([0.02, 0.0, 0.0])  # measured CoM 2 cm ahead, ZMP where planned
    for _ in range(20):
        out = stab.correct(sample, ahead, np.zeros(3), np.array(sample.zmp_ref), support)
    assert stab.desired_zmp[0] > sample.zmp_ref[0] + 0.02  # push the ZMP forward...
    assert out.com[0] < sample.com[0] - 5e-4 and out.com_vel[0] < -0.005  # ...by moving the CoM reference back
    assert out.com[1] == pytest.approx(sample.com[1], abs=1e-6)
    assert signed_distance_inside(support, stab.desired_zmp) >= 0.0


@pytest.mark.slow
def test_walk_among_holes_with_the_stabilizer_does_not_fall(robot: Robot) -> None:
    """The planner's ~0.27 m steps among holes (models/scenes/sim_holes.json), the first 6 s."""
    from stepopt.scene import load_scene
    from stepopt.sim.runner import SimConfig

    root = Path(__file__).resolve().parents[1]
    s = Simulation(
        load_scene(root / "models/scenes/sim_holes.json"),
        InProcessPlanner(),
        robot=robot,
        config=SimConfig(max_time=7.0),
    ).run()
    assert not s.fell, s.fall_reason
    assert s.steps_executed >= 6
    assert s.landing_error_max_m < 0.03
    assert s.zmp_in_support_ratio >= 0.9
