"""Bad input never becomes a wrong position: a status, or a clear error naming what is wrong."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pytest

from stepopt.bench.perception import View, approach_scene, make_view
from stepopt.geometry.obstacles import Bar
from stepopt.perception.change_filter import BallChangeFilter, BarChangeFilter, ChangeFilterParams
from stepopt.perception.chessboard import ChessboardSpec, detect_board
from stepopt.perception.errors import CalibrationError, PerceptionError
from stepopt.perception.estimates import BallEstimate, BarEstimate, Status
from stepopt.perception.images import StereoImages
from stepopt.perception.pipeline import BallTarget, BarTarget, Perception
from stepopt.perception.tracking import ColourModel
from stepopt.robot import Robot, load_robot
from stepopt.sim.calibration import CalibrationRunParams, calibrate_in_simulation
from stepopt.sim.cameras import CameraParams, MountError
from stepopt.sim.world import BALL_RGBA, BAR_RGBA


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture()
def view(robot: Robot) -> Iterator[View]:
    v = make_view(robot, approach_scene(), CameraParams())
    yield v
    v.close()


def perception(view: View) -> Perception:
    return Perception(
        view.camera.rig,
        ball=BallTarget(ColourModel.from_rgb(BALL_RGBA), 0.05),
        bar=BarTarget(ColourModel.from_rgb(BAR_RGBA), 0.03),
    )


def test_black_images_give_lost_targets(view: View) -> None:
    black = np.zeros((240, 320, 3), np.uint8)
    res = perception(view).process(StereoImages(black, black), view.camera_pose())
    assert res.ball is not None and res.bar is not None
    assert res.ball.status is Status.LOST and res.ball.centre is None
    assert res.bar.status is Status.LOST and res.bar.point is None
    assert res.windows == {}


@pytest.mark.parametrize(
    "bad",
    [
        np.zeros((240, 320), np.uint8),
        np.zeros((240, 320, 3), np.float32),
        np.zeros((0, 0, 3), np.uint8),
        "not an image",
    ],
)
def test_malformed_images_are_errors(bad: object) -> None:
    good = np.zeros((240, 320, 3), np.uint8)
    with pytest.raises(PerceptionError, match="stereo left image"):
        StereoImages(bad, good)  # type: ignore[arg-type]


def test_images_of_another_size_are_an_error(view: View) -> None:
    small = np.zeros((120, 160, 3), np.uint8)
    with pytest.raises(PerceptionError, match="160x120 px, the rig's camera 320x240"):
        perception(view).process(StereoImages(small, small), view.camera_pose())


def test_target_out_of_view_is_not_in_view(view: View) -> None:
    """Looking away from where the bar and ball are known to be: ``not_in_view``; never seen before and no
    prior: ``lost``."""
    per = perception(view)
    q = view.q.copy()
    q[7 + view.world.robot.joint_names.index("neck_pitch")] = -0.5  # the sky
    q[7 + view.world.robot.joint_names.index("neck_yaw")] = 0.7
    view.world.set_configuration(q)
    view.q = q
    images = view.camera.render().images
    res = per.process(images, view.camera_pose())
    assert res.bar is not None and res.bar.status is Status.LOST
    bar = view.world.scene.obstacles[0]
    assert isinstance(bar, Bar)
    per.set_prior(ball=view.world.ball_position(), bar=bar)
    res = per.process(images, view.camera_pose())
    assert res.bar is not None and res.bar.status is Status.NOT_IN_VIEW and res.bar.point is None
    assert res.ball is not None and res.ball.status is Status.NOT_IN_VIEW and res.ball.centre is None


def test_ball_cut_by_the_image_border_is_not_measured(view: View) -> None:
    """A ball half out of the image would bias its centre: ``not_in_view``, no position."""
    ball = view.world.ball_position()
    assert ball is not None
    per = Perception(view.camera.rig, ball=BallTarget(ColourModel.from_rgb(BALL_RGBA), 0.05))
    q = view.q.copy()
    q[0] = 2.0
    view.q = q
    view.aim(ball)
    q = view.q.copy()
    for dyaw in np.linspace(0.0, 0.8, 41):  # turn the head until the ball touches the image's border
        q[7 + view.world.robot.joint_names.index("neck_yaw")] = (
            view.q[7 + view.world.robot.joint_names.index("neck_yaw")] + dyaw
        )
        view.world.set_configuration(q)
        res = per.process(view.camera.render().images, view.pose_model.camera_pose(q))
        assert res.ball is not None
        if res.ball.status is not Status.SEEN:
            assert res.ball.status is Status.NOT_IN_VIEW and res.ball.centre is None
            assert "ball" in res.windows  # it was tracked, and refused
            break
    else:
        pytest.fail("the ball never reached the image border")


def test_board_not_detected_is_none(view: View) -> None:
    board = ChessboardSpec()
    cam = view.camera.camera
    assert detect_board(np.zeros((240, 320, 3), np.uint8), board, cam) is None
    assert detect_board(view.camera.render_left(), board, cam) is None  # no board in this scene
    with pytest.raises(PerceptionError, match="camera 320x240"):
        detect_board(np.zeros((480, 640, 3), np.uint8), board, cam)


def test_calibration_without_a_visible_board_raises(robot: Robot) -> None:
    """The arm held down out of view: the board is never seen, the calibration says so."""
    p = CalibrationRunParams(
        poses=6,
        attempts_per_pose=1,
        camera=CameraParams(),
        arm_seed=(0.3, -0.2, 0.0, -0.2, 0.0, 0.0),
        rotation_range=0.0,
        position_jitter=0.0,
    )
    with pytest.raises(CalibrationError, match="detected in 0 poses"):
        calibrate_in_simulation(MountError(), p, robot)


def test_bad_joint_configuration_is_an_error(view: View) -> None:
    q = view.q.copy()
    q[10] = math.nan
    with pytest.raises(PerceptionError, match="finite"):
        view.pose_model.camera_pose(q)


def test_change_filter_sends_only_seen_and_significant_estimates() -> None:
    f = BarChangeFilter(ChangeFilterParams(k_sigma=3.0, min_change=0.01, min_interval=0.5))

    def bar(t: float, y: float, sigma: float = 0.005) -> BarEstimate:
        return BarEstimate(Status.SEEN, t, np.array([2.0, y]), 0.0, 0.03, (-1.0, 1.0), sigma, math.radians(0.5))

    assert not f.offer(BarEstimate(Status.LOST, 0.0)).send
    assert f.offer(bar(0.0, 0.0)).send  # the first one
    assert f.offer(bar(0.1, 0.001)).reason == "within_noise"  # 1 mm of noise
    assert f.offer(bar(0.2, 0.05)).reason == "rate_limited"  # a real change, too soon
    d = f.offer(bar(0.6, 0.05))
    assert d.send and d.reason == "changed" and d.change > 1.0
    assert f.offer(bar(2.0, 0.07, sigma=0.02)).reason == "within_noise"  # 2 cm inside a 6 cm threshold
    assert f.offer(BarEstimate(Status.NOT_IN_VIEW, 3.0)).reason == "not_seen"
    b = BallChangeFilter()
    seen = BallEstimate(Status.SEEN, 0.0, np.array([1.0, 0.0, 0.8]), np.eye(3) * 1e-6, 100, 1.0)
    assert b.offer(seen).send and not b.offer(BallEstimate(Status.LOST, 1.0)).send
