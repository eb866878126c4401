"""Accuracy of the bar and ball estimates on rendered 640x480 stereo pairs (SGBM), against the truth.

The camera model is exact here (no mount error), so the figures are the stereo pipeline's own. The bar
uses the pure stereo fit (the paper's point cloud; the default fused fit is better and is checked with a
calibrated extrinsic in test_perception_calibration.py). Full sweep: ``python -m stepopt.bench.perception``.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from stepopt.bench.perception import (
    BAR_PLACEMENTS,
    ball_perception,
    bench_ball,
    bench_bar,
    make_view,
    scene_with,
    table_json,
)
from stepopt.perception.estimates import Status
from stepopt.perception.pipeline import PerceptionParams
from stepopt.robot import Robot, load_robot
from stepopt.sim.cameras import CameraParams


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture(scope="module")
def bar_rows(robot: Robot) -> list[dict]:
    return bench_bar(
        robot, distances=(1.0, 1.5, 3.0), placements=BAR_PLACEMENTS[:2], params=PerceptionParams(bar_fit="stereo")
    )


def errors_at(rows: list[dict], D: float, key: str) -> list[float]:
    out = [r[key] for r in rows if r["distance_m"] == D]
    assert len(out) == 2 and all(r["status"] == "seen" for r in rows if r["distance_m"] == D)
    return out


def test_bar_at_1_5_m_within_20_mm_and_1_5_deg(bar_rows: list[dict]) -> None:
    assert max(errors_at(bar_rows, 1.5, "offset_error_mm")) <= 20.0
    assert max(errors_at(bar_rows, 1.5, "yaw_error_deg")) <= 1.5


def test_bar_at_3_m_within_60_mm(bar_rows: list[dict]) -> None:
    assert max(errors_at(bar_rows, 3.0, "offset_error_mm")) <= 60.0


def test_bar_estimate_improves_when_closer(bar_rows: list[dict]) -> None:
    """The RMS offset error at 1 m is at most half the one at 3 m (stereo: error ∝ range²)."""
    rms = {D: math.sqrt(np.mean(np.square(errors_at(bar_rows, D, "offset_error_mm")))) for D in (1.0, 3.0)}
    assert rms[1.0] <= 0.5 * rms[3.0]


def test_bar_height_self_check(bar_rows: list[dict]) -> None:
    """The free fit's axis height is the bar's radius within a few millimetres: the points are the bar's."""
    assert max(abs(r["height_error_mm"]) for r in bar_rows) <= 5.0


def test_ball_at_grasp_range_within_5_mm(robot: Robot) -> None:
    """The ball on a table at 0.7 and 1.0 m: the default estimator (sphere fit) within 5 mm."""
    rows = bench_ball(robot, ranges=(0.7, 1.0), laterals=(0.05,))
    assert [round(r["range_m"], 1) for r in rows] == [0.7, 1.0]
    assert max(r["sphere_fit_error_mm"] for r in rows) <= 5.0


def test_plain_ball_reads_too_far(robot: Robot) -> None:
    """Without its texture the ball is measured centimetres off (SGBM fills it from the background): the
    reason the simulation textures it."""
    cam = CameraParams.accuracy()
    probe = make_view(robot, scene_with([]), cam)
    c = probe.camera_pose().translation
    probe.close()
    ball = np.array([c[0] + 0.55, 0.0, 0.8])
    view = make_view(robot, scene_with([table_json(float(ball[0]) + 0.15, 0.0)], ball), cam, textured=False)
    try:
        true = view.world.ball_position()
        assert true is not None
        view.aim(true)
        est = ball_perception(view, 0.05).process(view.camera.render().images, view.camera_pose()).ball
        assert est is not None and est.status is Status.SEEN and est.centre is not None
        assert np.linalg.norm(est.centre - true) > 0.015
    finally:
        view.close()
