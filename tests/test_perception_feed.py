"""What reaches the planner from perception: nothing from a lost, unseen or black frame, nothing from a piece
of bar that does not show the crossing; malformed wire messages are clear errors; the perception service
answers a frame on Zenoh; the commands' bad inputs."""

from __future__ import annotations

import json
import math
import threading
from collections.abc import Iterator
from pathlib import Path

import cv2
import numpy as np
import pytest
from loopkit import CountingPlanner

from stepopt.geometry.obstacles import Bar, Box
from stepopt.loop import InProcessPlanner
from stepopt.loop.perceived import support_height
from stepopt.perception.errors import PerceptionError
from stepopt.perception.estimates import BallEstimate, BarEstimate, ExtrinsicSigma, Status
from stepopt.perception.extrinsic import Extrinsic
from stepopt.perception.images import StereoImages
from stepopt.perception.pipeline import PerceptionResult
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene, parse_scene
from stepopt.sim.cameras import CameraParams, MountError
from stepopt.sim.perception_link import StereoConfig, WorldTruth, world_truth
from stepopt.sim.runner import SimConfig, Simulation
from stepopt.sim.world import SimulationError

pytestmark = pytest.mark.sim

START = {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}}


BAR = {"type": "bar", "x0": 1.2, "y0": -1.0, "x1": 1.2, "y1": 1.0, "radius": 0.025}


def scene_of(kind: str) -> Scene:
    """A bar to step over, or a ball on the floor to grasp (the whole-body planner takes no bars)."""
    if kind == "bar":
        return parse_scene(
            {"version": 1, "start": START, "goal": {"x": 2.0, "y": 0.0, "theta": 0.0}, "obstacles": [BAR]}
        )
    return parse_scene(
        {"version": 1, "start": START, "goal": {"hand": [1.6, -0.2, 0.05], "side": "right"}, "obstacles": []}
    )


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


def start(robot: Robot, kind: str) -> tuple[Simulation, CountingPlanner]:
    """A simulation with perception, started (first plan, robot standing), not walking."""
    ext = Extrinsic.nominal(robot, sigma=ExtrinsicSigma(0.001, math.radians(0.1)))
    planner = CountingPlanner()
    config = SimConfig(perception=StereoConfig(mount_error=MountError(), extrinsic=ext))
    sim = Simulation(scene_of(kind), planner, (), config, robot=robot)
    sim.start()
    return sim, planner


@pytest.fixture(params=["bar", "ball"])
def started(robot: Robot, request: pytest.FixtureRequest) -> Iterator[tuple[Simulation, CountingPlanner]]:
    sim, planner = start(robot, request.param)
    yield sim, planner
    sim.plant.close()


def target(res: PerceptionResult) -> BallEstimate | BarEstimate:
    est = res.bar if res.bar is not None else res.ball
    assert est is not None
    return est


def offer_and_check_nothing_sent(sim: Simulation, planner: CountingPlanner, result: PerceptionResult) -> None:
    scene, requests = sim.loop.scene, planner.requests
    assert sim.perceived is not None
    sent = sim.perceived.offer(result, sim.loop)
    assert sent.bar is None and sent.ball is None
    assert sim.loop.scene == scene and planner.requests == requests


def test_black_frames_send_nothing(started: tuple[Simulation, CountingPlanner]) -> None:
    sim, planner = started
    proc = sim.perception.processor  # type: ignore[union-attr]
    black = np.zeros((240, 320, 3), np.uint8)
    q = sim.truth.q  # type: ignore[union-attr]
    for k in range(3):
        res = proc.perception.process(StereoImages(black, black, 0.2 * k), proc.pose.camera_pose(q))
        assert target(res).status is not Status.SEEN
        offer_and_check_nothing_sent(sim, planner, res)


def test_targets_out_of_view_send_nothing(started: tuple[Simulation, CountingPlanner]) -> None:
    """The robot turned round (the bar or the ball behind it): not in view, and the plan stands."""
    sim, planner = started
    q = sim.truth.q.copy()  # type: ignore[union-attr]
    q[3:7] = [0.0, 0.0, 1.0, 0.0]  # yaw π
    sim.plant.world.set_configuration(q)
    proc = sim.perception.processor  # type: ignore[union-attr]
    for k in range(3):
        res = proc.process(0.2 * k, q)
        assert target(res).status is Status.NOT_IN_VIEW
        offer_and_check_nothing_sent(sim, planner, res)


def test_a_bar_piece_away_from_the_crossing_changes_nothing(robot: Robot) -> None:
    """A seen piece 0.6-0.9 m to the side of where the foot crosses (the neck cannot look lower), turned 3°:
    not used; the same estimate over the crossing point is."""
    sim, planner = start(robot, "bar")
    request = planner.requests
    assert sim.perceived is not None
    ahead = sim.loop.bar_ahead()
    assert ahead is not None and abs(ahead.point[0] - 1.2) < 1e-9
    yaw = math.pi / 2 + math.radians(3.0)
    side = BarEstimate(Status.SEEN, 0.2, np.array([1.2, 0.75]), yaw, 0.025, (-0.15, 0.15), 0.002, 0.002, 400, 1.6)
    offer_and_check_nothing_sent(sim, planner, PerceptionResult(0.2, None, side))
    assert sim.perceived.offer(PerceptionResult(0.2, None, side), sim.loop).bar_reason == "crossing_not_seen"
    over = BarEstimate(Status.SEEN, 0.4, np.array([1.25, 0.0]), yaw, 0.025, (-0.5, 0.5), 0.002, 0.002, 900, 1.6)
    sent = sim.perceived.offer(PerceptionResult(0.4, None, over), sim.loop)
    assert sent.bar is not None and planner.requests == request + 1
    assert abs(sim.loop.scene.obstacles[0].pose[0] - 1.25) < 1e-3  # type: ignore[union-attr]
    sim.plant.close()


def test_estimates_from_the_wire_are_checked() -> None:
    good = PerceptionResult(
        1.0,
        BallEstimate(Status.SEEN, 1.0, np.array([1.0, 2.0, 0.05]), 1e-6 * np.eye(3), 50, 1.5),
        BarEstimate(Status.LOST, 1.0),
    )
    back = PerceptionResult.from_json(json.loads(json.dumps(good.to_json())))
    assert back.ball is not None and np.allclose(back.ball.centre, [1.0, 2.0, 0.05]) and back.bar.status is Status.LOST
    bad = good.to_json()
    bad["ball"]["centre"] = [1.0, float("nan"), 0.0]
    with pytest.raises(PerceptionError, match=r"ball\.centre"):
        PerceptionResult.from_json(bad)
    bad = good.to_json()
    bad["bar"]["status"] = "maybe"
    with pytest.raises(PerceptionError, match=r"bar\.status"):
        PerceptionResult.from_json(bad)
    with pytest.raises(PerceptionError, match="stamp"):
        PerceptionResult.from_json({"ball": None})
    seen_bar_without_axis = {"stamp": 1.0, "bar": {"status": "seen", "stamp": 1.0, "point": None}}
    with pytest.raises(PerceptionError, match=r"bar\.point"):
        PerceptionResult.from_json(seen_bar_without_axis)


def test_world_truth_from_the_wire_is_checked(robot: Robot) -> None:
    nq = robot.model.nq
    truth = WorldTruth(
        0.5, robot.q0.copy(), np.array([1.0, 0.0, 0.05, 0.0, 0.0, 0.0, 1.0]), (Bar(1.0, -1.0, 1.0, 1.0, 0.025),)
    )
    back = WorldTruth.from_json(json.loads(json.dumps(truth.to_json())), nq)
    assert back.obstacles == truth.obstacles and np.allclose(back.q, truth.q)
    doc = truth.to_json()
    doc["q"] = doc["q"][:-1]
    with pytest.raises(SimulationError, match="q must be"):
        WorldTruth.from_json(doc, nq)
    doc = truth.to_json()
    doc["obstacles"][0]["radius"] = -1.0
    with pytest.raises(SimulationError, match="radius"):
        WorldTruth.from_json(doc, nq)


def test_calibrate_reports_a_failed_calibration(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    from services.commands.calibrate import calibrate_main

    out = tmp_path / "x.json"
    assert calibrate_main(["--poses", "2", "--json", str(out)]) == 2
    assert "--poses" in json.loads(capsys.readouterr().err)["error"]["field"]
    # 3 poses: fewer than the 6 the solver's checks need; the message says what to change, no file is written.
    assert calibrate_main(["--poses", "3", "--quiet", "--json", str(out)]) == 1
    err = json.loads(capsys.readouterr().err)["error"]
    assert err["code"] == "calibration_failed" and "need" in err["message"] and not out.exists()


def test_simulate_with_a_missing_calibration_file_fails_before_walking(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    from services.commands.simulate import simulate_main

    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(scene_of("bar").to_json()))
    assert simulate_main([str(scene), "--inprocess", "--calibration", str(tmp_path / "none.json")]) == 2
    err = json.loads(capsys.readouterr().err.strip().splitlines()[-1])["error"]
    assert "not found" in err["message"] and err["field"] == "--calibration"


@pytest.mark.service
def test_the_perception_service_answers_a_frame_on_zenoh(robot: Robot, tmp_path: Path) -> None:
    """`stepopt serve perception` as a child: a robot state and the world of one frame in; the estimates with
    the frame's stamp out (the ball seen where it is), the left image on the camera feed; a malformed world
    message is dropped and the next frame is answered."""
    from services.controller import STATE_VERSION
    from services.launch import ChildService
    from services.perception import PerceptionKeys
    from services.protocol import Keys, encode
    from services.zenoh_session import ZenohConfig, open_session

    scene = parse_scene(
        {"version": 1, "start": START, "goal": {"hand": [2.0, -0.2, 0.05], "side": "right"}, "obstacles": [BAR]}
    )  # never planned here: both targets in view
    path = tmp_path / "scene.json"
    path.write_text(json.dumps(scene.to_json()))
    q = robot.standing_at(scene.left, scene.right)
    q[7 + robot.joint_names.index("neck_pitch")] = 0.6
    ball = np.array([2.0, -0.2, 0.05, 0.0, 0.0, 0.0, 1.0])
    keys = PerceptionKeys(Keys(None))
    got: dict[str, list] = {"objects": [], "feed": []}
    arrived = threading.Condition()

    def on(kind: str):  # type: ignore[no-untyped-def]
        def cb(sample) -> None:  # type: ignore[no-untyped-def]
            with arrived:
                got[kind].append(sample)
                arrived.notify_all()

        return cb

    with ChildService(
        "perception",
        "perception",
        [
            str(path),
            "--calibration",
            "nominal",
            "--mount-error",
            "0",
            "0",
            "--feed-every",
            "1",
            "--log-level",
            "WARNING",
        ],
    ) as child:
        session = open_session(ZenohConfig(connect=(child.endpoint,)))
        try:
            subs = [
                session.declare_subscriber(keys.objects, on("objects")),
                session.declare_subscriber(keys.camera_left, on("feed")),
            ]
            state = session.declare_publisher(keys.keys.robot_state)
            world = session.declare_publisher(keys.sim_world)
            for t in (0.5, 0.7):
                if t == 0.7:
                    world.put(b"{not json")
                    world.put(encode({"version": 1, "t": 0.6, "q": [0.0]}))  # malformed: no answer
                state.put(
                    encode(
                        {
                            "version": STATE_VERSION,
                            "t": t,
                            "base": {"position": q[:3].tolist(), "orientation": q[3:7].tolist()},
                            "joints": {"names": list(robot.joint_names), "positions": q[7:].tolist()},
                        }
                    )
                )
                truth = WorldTruth(t, q, ball, scene.obstacles)
                world.put(encode({"version": 1, **truth.to_json()}))
                wanted = 1 if t == 0.5 else 2
                with arrived:
                    assert arrived.wait_for(lambda n=wanted: len(got["objects"]) >= n, timeout=30.0)
            for s in subs:
                s.undeclare()
        finally:
            session.close()
    msgs = [json.loads(s.payload.to_bytes()) for s in got["objects"]]
    assert [m["stamp"] for m in msgs] == [0.5, 0.7]
    res = PerceptionResult.from_json(msgs[0]["result"])
    assert res.stamp == 0.5 and res.ball is not None and res.ball.status is Status.SEEN
    assert np.linalg.norm(res.ball.centre - ball[:3]) < 0.03
    assert res.bar is not None and res.bar.status is Status.SEEN
    feed = got["feed"][0]
    img = cv2.imdecode(np.frombuffer(feed.payload.to_bytes(), np.uint8), cv2.IMREAD_COLOR)
    att = json.loads(feed.attachment.to_bytes())
    assert img.shape == (240, 320, 3) and att["stamp"] == 0.5 and att["encoding"] == "jpeg"


def test_world_truth_of_the_plant_carries_the_ball_pose(robot: Robot) -> None:
    sim = Simulation(
        scene_of("ball"),
        InProcessPlanner(),
        (),
        SimConfig(perception=StereoConfig(camera=CameraParams(), mount_error=MountError())),
        robot=robot,
    )
    try:
        t = world_truth(sim.plant.world, robot.q0, 0.0)
        assert t.ball is not None and t.ball.shape == (7,) and abs(t.ball[2] - 0.05) < 2e-3
        assert t.objects(None).bar is None and t.obstacles == ()
    finally:
        sim.plant.close()


def test_a_window_at_the_left_border_is_no_crash() -> None:
    """SGBM on a crop narrower than its disparity range made OpenCV allocate 2^64 bytes (a target at the left
    edge of the image); the crop is widened, and the pixels without a full disparity range give no points."""
    from stepopt.perception.camera_model import PinholeCamera, StereoRig
    from stepopt.perception.stereo import SgbmParams, StereoMatcher

    matcher = StereoMatcher(StereoRig(PinholeCamera(320, 240, 207.8, 207.8, 160.0, 119.0), 0.14), SgbmParams())
    im = np.random.default_rng(0).integers(0, 255, (240, 320, 3), dtype=np.uint8)
    d = matcher.disparity(StereoImages(im, np.roll(im, -8, axis=1)), (0, 100, 10, 10))
    assert d.shape == (240, 320) and not np.isfinite(d).any()
    d = matcher.disparity(StereoImages(im, np.roll(im, -8, axis=1)), (150, 100, 10, 10))
    assert np.nanmedian(d[100:110, 150:160]) == pytest.approx(8.0, abs=0.5)


@pytest.mark.service
def test_simulate_by_default_sees_the_bar_through_the_perception_service(tmp_path: Path) -> None:
    """`stepopt simulate` (planner and perception children, Zenoh): frames asked at 5 Hz of simulation time
    come back stamped and counted, the bar is seen and sent, the summary says which extrinsic was used."""
    from services.commands.simulate import simulate_main

    scene = tmp_path / "scene.json"
    scene.write_text(json.dumps(scene_of("bar").to_json()))
    out = tmp_path / "summary.json"
    assert (
        simulate_main(
            [str(scene), "--max-time", "2.0", "--calibration", "nominal", "--mount-error", "0", "0", "--json", str(out)]
        )
        == 0
    )
    s = json.loads(out.read_text())
    p = s["perception"]
    assert p["frames_requested"] >= 10 and p["frames_processed"] >= 0.6 * p["frames_requested"]  # some in flight
    assert p["objects"]["bar"]["frames"]["seen"] >= 5 and p["objects"]["bar"]["sent"] >= 1
    assert p["service"]["malformed_messages"] == 0 and p["service"]["extrinsic"]["source"] == "nominal"
    assert s["calibration"]["source"] == "nominal" and s["obstacles_perceived"] >= 1
    worst = max(b["max_mm"] for b in p["objects"]["bar"]["error_by_range"])
    assert worst < 20.0  # exact mount: the stereo error only


def test_a_ball_at_rest_is_put_on_its_support(robot: Robot) -> None:
    """Stereo depth errs along the line of sight, which looks down on the ball: a centre estimated within a radius
    of resting on what is under it (here the floor) is put on it; one higher up keeps its height."""
    sim, _planner = start(robot, "ball")
    assert sim.perceived is not None and sim.perceived.ball_radius == pytest.approx(0.05)

    def sent(centre: list[float], stamp: float) -> np.ndarray | None:
        est = BallEstimate(Status.SEEN, stamp, np.array(centre), 1e-6 * np.eye(3), 50, 1.5)
        assert sim.perceived is not None
        return sim.perceived.offer(PerceptionResult(stamp, est, None), sim.loop).ball

    try:
        assert sent([1.63, -0.2, 0.032], 0.2) is None  # the first frame: not yet at rest
        low = sent([1.63, -0.2, 0.032], 0.4)
        assert low is not None and low == pytest.approx([1.63, -0.2, 0.05])  # 1.8 cm low: on the floor
        assert sent([1.58, -0.2, 0.12], 0.6) is None  # moved: not at rest
        high = sent([1.58, -0.2, 0.12], 0.8)
        assert high is not None and high == pytest.approx([1.58, -0.2, 0.12])  # 7 cm above resting: kept
    finally:
        sim.plant.close()


def test_the_support_under_a_point_is_the_highest_box_top_over_it() -> None:
    table = Box(0.0, 0.0, 0.375, 1.2, 0.6, 0.75, math.radians(90.0))  # turned: 0.6 m along x, 1.2 m along y
    shelf = Box(0.0, 0.5, 0.5, 0.4, 0.4, 1.0)
    assert support_height(np.array([0.0, -0.55]), (table, shelf)) == pytest.approx(0.75)
    assert support_height(np.array([0.4, 0.0]), (table, shelf)) == 0.0  # beside the turned table: the floor
    assert support_height(np.array([0.0, 0.5]), (table, shelf)) == pytest.approx(1.0)  # on both: the higher
