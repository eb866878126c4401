"""CAMShift tracking on rendered images: an approach to a bar and a ball on a table, 320x240."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pybullet as pb
import pytest

from stepopt.bench.perception import View, approach_scene, make_view
from stepopt.geometry.obstacles import Bar
from stepopt.perception.tracking import CamShiftTracker, ColourModel, TrackStatus, back_project, to_hsv
from stepopt.robot import Robot, load_robot
from stepopt.sim.cameras import CameraParams
from stepopt.sim.world import BALL_RGBA, BAR_RGBA

BAR_X, BALL = 3.2, (3.9, -0.1, 0.8)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture()
def view(robot: Robot) -> Iterator[View]:
    v = make_view(robot, approach_scene(BAR_X, BALL), CameraParams())
    yield v
    v.close()


def walk_to(view: View, x: float) -> None:
    """Teleport the robot ``x`` [m] forward, the gaze between the bar and the ball (both in view)."""
    q = view.q.copy()
    q[0] = x
    view.q = q
    ball = view.world.ball_position()
    assert ball is not None
    view.aim(0.5 * (np.array([BAR_X, 0.0, 0.0]) + ball))


def test_approach_keeps_bar_and_ball_with_nothing_on_the_table(view: View) -> None:
    """In every frame of a 1.6 m approach (10 cm steps) both targets are tracked: precision >= 0.95, recall
    >= 0.9 against the segmentation (the colour model's pixels of the object); 0 back-projected pixels on
    the table; the bar moved by 15 cm mid-walk is back within 2 frames."""
    colours = {"bar": ColourModel.from_rgb(BAR_RGBA), "ball": ColourModel.from_rgb(BALL_RGBA)}
    trackers = {k: CamShiftTracker(c) for k, c in colours.items()}
    body = {"bar": view.world.obstacle_bodies[0], "ball": view.world.ball_body}
    table = view.world.obstacle_bodies[1]
    moved_at, recovered = 8, None
    for k, x in enumerate(np.arange(0.0, 1.61, 0.1)):
        if k == moved_at:
            bar = view.world.scene.obstacles[0]
            assert isinstance(bar, Bar)
            view.world.move_obstacle(0, Bar(bar.x0 + 0.15, bar.y0, bar.x1 + 0.15, bar.y1, bar.radius))
        walk_to(view, float(x))
        r = view.camera.render(truth=True)
        assert r.segmentation_left is not None
        hsv = to_hsv(r.images.left)
        for name, tracker in trackers.items():
            bp = back_project(hsv, colours[name]) > 0
            seg = r.segmentation_left == body[name]
            assert not (bp & (r.segmentation_left == table)).any(), f"{name} colour on the table, frame {k}"
            tr = tracker.update(hsv)
            assert tr.found, f"{name} lost at frame {k}"
            hit = int((tr.mask & seg).sum())
            precision, recall = hit / max(tr.pixels, 1), hit / max(int((bp & seg).sum()), 1)
            if name == "bar" and k >= moved_at and recovered is None:
                if precision >= 0.95 and recall >= 0.9:
                    recovered = k
                continue
            assert precision >= 0.95 and recall >= 0.9, f"{name} frame {k}: {precision:.2f} / {recall:.2f}"
    assert recovered is not None and recovered - moved_at <= 2


def test_saturation_separates_a_table_of_the_bar_hue(view: View) -> None:
    """A brown table (hue 15) beside the orange bar (hue 14): a hue-only model lights the table, the
    hue-saturation model does not (why the colour model has a saturation interval)."""
    table = view.world.obstacle_bodies[1]
    pb.changeVisualShape(table, -1, rgbaColor=(0.55, 0.4, 0.25, 1.0), physicsClientId=view.world.client)
    walk_to(view, 1.0)
    r = view.camera.render(truth=True)
    assert r.segmentation_left is not None
    hsv = to_hsv(r.images.left)
    on_table = r.segmentation_left == table
    hs = ColourModel.from_rgb(BAR_RGBA)
    hue_only = ColourModel(hue=hs.hue, hue_tolerance=hs.hue_tolerance, saturation_min=0, saturation_max=255)
    assert (back_project(hsv, hue_only)[on_table] > 0).sum() > 1000
    assert (back_project(hsv, hs)[on_table] > 0).sum() == 0


def test_red_hue_wraps_round_zero() -> None:
    """The ball's red sits at hue 0: its model covers hues just below 180 too."""
    model = ColourModel.from_rgb(BALL_RGBA)
    hist = model.histogram()
    assert hist[0].max() > 0 and hist[-1].max() > 0 and hist[90].max() == 0


def test_lost_target_is_reported_and_reacquired(view: View) -> None:
    """Looking away loses the bar (status lost, empty mask); looking back re-acquires it."""
    tracker = CamShiftTracker(ColourModel.from_rgb(BAR_RGBA))
    walk_to(view, 0.5)
    assert tracker.update(to_hsv(view.camera.render().images.left)).status is TrackStatus.ACQUIRED
    q = view.q.copy()
    q[7 + view.world.robot.joint_names.index("neck_pitch")] = -0.5  # look up at the sky
    view.world.set_configuration(q)
    lost = tracker.update(to_hsv(view.camera.render().images.left))
    assert lost.status is TrackStatus.LOST and lost.pixels == 0 and tracker.window is None
    view.world.set_configuration(view.q)
    assert tracker.update(to_hsv(view.camera.render().images.left)).found
    assert math.isfinite(float(view.q[0]))
