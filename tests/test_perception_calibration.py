"""Hand-eye calibration in simulation (chessboard on the hand, Tsai-Lenz), its checks and its file."""

from __future__ import annotations

import json
import math
from pathlib import Path

import cv2
import numpy as np
import pinocchio as pin
import pytest

from stepopt.bench.perception import bench_ball, bench_bar
from stepopt.perception.errors import CalibrationError, PerceptionError
from stepopt.perception.extrinsic import Extrinsic
from stepopt.perception.handeye import HandEyeSample, calibrate_hand_eye, pair_angles
from stepopt.robot import Robot, load_robot
from stepopt.sim.calibration import (
    CalibrationProgress,
    CalibrationRunParams,
    SimCalibration,
    calibrate_in_simulation,
    collect_in_simulation,
    pose_error,
)
from stepopt.sim.cameras import CameraParams, MountError

MOUNT = MountError.of_size(0.02, math.radians(2.0))


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture(scope="module")
def progress() -> list[CalibrationProgress]:
    return []


@pytest.fixture(scope="module")
def calibration(robot: Robot, progress: list[CalibrationProgress]) -> SimCalibration:
    return calibrate_in_simulation(MOUNT, CalibrationRunParams(poses=18, seed=0), robot, progress.append)


def test_tsai_recovers_a_2cm_2deg_mount_error(calibration: SimCalibration) -> None:
    """18 poses at 640x480: the true mount within 3 mm and 0.3° (the URDF's is 20 mm and 2° off)."""
    assert calibration.nominal_error_translation == pytest.approx(0.02)
    assert calibration.nominal_error_rotation == pytest.approx(math.radians(2.0))
    assert calibration.error_translation <= 0.003
    assert calibration.error_rotation <= math.radians(0.3)
    assert calibration.result.poses == 18
    angles = pair_angles(calibration.collected.samples)
    assert calibration.result.pairs == int(np.sum((angles >= math.radians(17.5)) & (angles <= math.radians(116))))


def test_residuals_and_progress_are_reported(calibration: SimCalibration, progress: list[CalibrationProgress]) -> None:
    r = calibration.result.residuals
    assert 0.0 < r.ax_xb_translation < 0.003 and 0.0 < r.ax_xb_rotation < math.radians(0.3)
    assert progress[-1].accepted == 18 and progress[-1].attempts == len(progress)
    assert sum(calibration.collected.outcomes.values()) == len(progress)
    info = calibration.extrinsic.calibration
    assert info["simulation"]["error_translation_mm"] == pytest.approx(1e3 * calibration.error_translation)
    assert info["ax_xb_translation_rms_mm"] == pytest.approx(1e3 * r.ax_xb_translation)


def test_extrinsic_file_round_trip(calibration: SimCalibration, tmp_path: Path) -> None:
    path = tmp_path / "extrinsic.json"
    calibration.extrinsic.save(path)
    loaded = Extrinsic.load(path)
    t, a = pose_error(loaded.T_head_cam, calibration.extrinsic.T_head_cam)
    assert t < 1e-12 and a < 1e-9
    assert loaded.source == "calibrated" and loaded.head_frame == "head"
    assert loaded.sigma.translation > 0.0
    doc = json.loads(path.read_text())
    doc["quaternion_xyzw"] = [0.0, 0.0]
    path.write_text(json.dumps(doc))
    with pytest.raises(PerceptionError, match="quaternion_xyzw"):
        Extrinsic.load(path)
    with pytest.raises(PerceptionError, match="not found"):
        Extrinsic.load(tmp_path / "missing.json")


def test_calibration_removes_the_mount_error_from_perception(robot: Robot, calibration: SimCalibration) -> None:
    """With the true mount 2 cm / 2° off: the bar at 2 m (320x240) and the ball at 0.8 m (640x480) are
    centimetres off with the URDF's extrinsic and within 5 mm with the calibrated one."""
    nominal = Extrinsic.nominal(robot)
    err = {}
    for name, ext in (("nominal", nominal), ("calibrated", calibration.extrinsic)):
        bar = bench_bar(
            robot, distances=(2.0,), camera=CameraParams(), placements=((0.0, 90.0),), mount_error=MOUNT, extrinsic=ext
        )[0]
        ball = bench_ball(robot, ranges=(0.8,), laterals=(0.0,), mount_error=MOUNT, extrinsic=ext)[0]
        err[name] = (bar["offset_error_mm"], ball["sphere_fit_error_mm"])
    assert min(err["nominal"]) > 20.0
    assert max(err["calibrated"]) <= 5.0


def test_five_degree_pose_set_raises(robot: Robot) -> None:
    """Poses within ±5° of each other: OpenCV's Tsai returns the identity silently; ours raises."""
    p = CalibrationRunParams(
        poses=15,
        seed=0,
        rotation_range=math.radians(5.0),
        position_jitter=0.02,
        neck_yaw=(-0.25, -0.25),
        neck_pitch=(0.5, 0.5),
        camera=CameraParams(),
    )
    samples = collect_in_simulation(MOUNT, p, robot)[0].samples
    assert len(samples) >= 10
    assert np.max(pair_angles(samples)) < math.radians(20.0)
    Ainv = [s.T_head_hand.inverse() for s in samples]
    R, t = cv2.calibrateHandEye(
        [a.rotation for a in Ainv],
        [a.translation for a in Ainv],
        [s.T_cam_board.rotation for s in samples],
        [s.T_cam_board.translation for s in samples],
        method=cv2.CALIB_HAND_EYE_TSAI,
    )
    assert np.allclose(R, np.eye(3)) and np.allclose(t, 0.0)  # the trap
    with pytest.raises(CalibrationError, match="pose pairs rotate"):
        calibrate_hand_eye(samples)


def test_too_few_poses_raise() -> None:
    s = HandEyeSample(pin.SE3.Identity(), pin.SE3.Identity())
    with pytest.raises(CalibrationError, match="at least"):
        calibrate_hand_eye([s, s])
