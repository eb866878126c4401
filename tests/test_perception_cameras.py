"""The simulated head cameras (TinyRenderer, DIRECT): intrinsics convention, depth, mount error, rectification."""

from __future__ import annotations

import math
from collections.abc import Iterator

import numpy as np
import pinocchio as pin
import pybullet as pb
import pytest

from stepopt.bench.perception import View, make_view, scene_with
from stepopt.perception.camera_model import PinholeCamera
from stepopt.perception.chessboard import ChessboardSpec, find_corners
from stepopt.robot import Robot, load_robot
from stepopt.sim.appearance import create_chessboard, place_body
from stepopt.sim.cameras import CameraParams, MountError, intrinsics_from_projection, projection_matrix

BOARD = ChessboardSpec(squares_x=10, squares_y=7, square=0.04, margin=0.04)


@pytest.fixture(scope="module")
def robot() -> Robot:
    return load_robot()


@pytest.fixture()
def view(robot: Robot) -> Iterator[View]:
    v = make_view(robot, scene_with([]), CameraParams(), mount_error=MountError.of_size(0.02, math.radians(2.0)))
    yield v
    v.close()


def board_poses(T_cam: pin.SE3) -> list[pin.SE3]:
    """World poses of the board in front of the camera ``T_cam``: three depths, tilted."""
    out = []
    for z, rpy in ((0.55, (0.3, -0.2, 0.1)), (0.65, (-0.25, 0.35, -0.2)), (0.6, (0.1, 0.1, 0.6))):
        R = pin.rpy.rpyToMatrix(*rpy)
        T_cb = pin.SE3(R, np.array([0.0, 0.0, z]) - R @ BOARD.centre)
        out.append(T_cam * T_cb)
    return out


def test_intrinsics_follow_pybullet_projection() -> None:
    """f from the vertical FOV; principal point (W/2, H/2 - 1), not the image centre ((W-1)/2, (H-1)/2)."""
    for p in (CameraParams(), CameraParams.accuracy()):
        K = intrinsics_from_projection(projection_matrix(p), p.width, p.height)
        f = 0.5 * p.height / math.tan(math.radians(0.5 * p.fov_y))
        assert K.fx == pytest.approx(f, rel=1e-6) and K.fy == pytest.approx(f, rel=1e-6)
        assert (K.cx, K.cy) == pytest.approx((p.width / 2, p.height / 2 - 1))


def test_rendered_chessboard_corners_land_on_the_pinhole_projection(view: View) -> None:
    """Detected corners against the true corners projected with the camera model: mean <= 0.3 px; the naive
    principal point ((W-1)/2, (H-1)/2) is visibly worse (half a pixel on both axes)."""
    cam = view.camera.camera
    naive = PinholeCamera(cam.width, cam.height, cam.fx, cam.fy, (cam.width - 1) / 2, (cam.height - 1) / 2)
    T_cam = view.camera.true_left_pose()
    body = create_chessboard(view.world.client, BOARD)
    errs, errs_naive = [], []
    for T_board in board_poses(T_cam):
        place_body(view.world.client, body, T_board)
        corners = find_corners(view.camera.render_left(), BOARD)
        assert corners is not None
        T_cb = T_cam.inverse() * T_board
        P = BOARD.object_points() @ T_cb.rotation.T + T_cb.translation
        errs += list(np.linalg.norm(corners - cam.project(P), axis=1))
        errs_naive += list(np.linalg.norm(corners - naive.project(P), axis=1))
    assert np.mean(errs) <= 0.3
    assert np.mean(errs_naive) > np.mean(errs) + 0.2


def test_depth_buffer_back_projects_onto_the_floor(view: View) -> None:
    """Floor pixels back-projected with K and the linearised depth lie on z = 0 (to 0.1 mm)."""
    view.aim(np.array([2.0, 0.0, 0.0]))
    r = view.camera.render(truth=True)
    assert r.depth_left is not None and r.segmentation_left is not None
    v, u = np.nonzero(np.isin(r.segmentation_left, view.world.floor_bodies))
    assert len(u) > 1000
    Z = r.depth_left[v, u]
    P = view.camera.camera.rays(np.column_stack([u, v])) * Z[:, None]
    Pw = P @ r.T_world_left.rotation.T + r.T_world_left.translation
    assert np.max(np.abs(Pw[:, 2])) < 1e-4


def test_cameras_render_from_the_true_mount(view: View) -> None:
    """A board's PnP pose agrees with the true (mount error included) camera, not with the nominal one."""
    from stepopt.perception.chessboard import detect_board

    T_true, T_head = view.camera.true_left_pose(), view.camera.head_pose()
    T_nominal = T_head * view.camera.T_head_left_nominal
    T_board = board_poses(T_true)[0]
    place_body(view.world.client, create_chessboard(view.world.client, BOARD), T_board)
    det = detect_board(view.camera.render_left(), BOARD, view.camera.camera)
    assert det is not None
    seen = det.T_cam_board.translation
    assert np.linalg.norm(seen - (T_true.inverse() * T_board).translation) < 0.003
    assert np.linalg.norm(seen - (T_nominal.inverse() * T_board).translation) > 0.015


def test_stereo_pair_is_rectified(view: View) -> None:
    """The same corners on the same rows in both images; their disparity is f B / Z."""
    T_cam = view.camera.true_left_pose()
    body = create_chessboard(view.world.client, BOARD)
    T_board = board_poses(T_cam)[1]
    place_body(view.world.client, body, T_board)
    r = view.camera.render()
    cl, cr = find_corners(r.images.left, BOARD), find_corners(r.images.right, BOARD)
    assert cl is not None and cr is not None
    dv = cl[:, 1] - cr[:, 1]
    assert abs(np.mean(dv)) < 0.05 and np.mean(np.abs(dv)) < 0.2  # corner noise only, no vertical offset
    T_cb = T_cam.inverse() * T_board
    Z = (BOARD.object_points() @ T_cb.rotation.T + T_cb.translation)[:, 2]
    dd = cl[:, 0] - cr[:, 0] - view.camera.rig.disparity(Z)
    assert abs(np.mean(dd)) < 0.05 and np.mean(np.abs(dd)) < 0.3
    assert view.camera.baseline == pytest.approx(0.14)


def test_textured_bar_renders_whole_bands(robot: Robot) -> None:
    """The bar's bands are rings (the OBJ cylinder): a column across the bar is all one colour."""
    from stepopt.bench.perception import bar_json

    v = make_view(robot, scene_with([bar_json(1.5, 0.0, math.pi / 2)]), CameraParams.accuracy())
    try:
        v.aim(np.array([1.5, 0.0, 0.03]))
        r = v.camera.render(truth=True)
        bar = r.segmentation_left == v.world.obstacle_bodies[0]
        rgb = r.images.left.astype(int)
        orange = (rgb[:, :, 0] - rgb[:, :, 2]) > 80  # orange: red well above blue; white: balanced
        mixed = 0
        cols = np.flatnonzero(bar.sum(axis=0) >= 6)
        for col in cols:
            rows = np.flatnonzero(bar[:, col])[1:-1]  # away from the silhouette's anti-aliasing
            frac = orange[rows, col].mean()
            mixed += int(0.1 < frac < 0.9)
        assert len(cols) > 100 and mixed <= 0.05 * len(cols)
    finally:
        v.close()
    assert pb.isConnected(v.world.client) == 0
