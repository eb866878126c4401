"""Estimators of the ball centre and the bar axis, the outlier filter, the camera model: exact synthetic points.

Points are ray-cast from a camera onto a true sphere / cylinder, so an estimator must recover the truth to
numerical precision whatever subset of pixels it is given.
"""

from __future__ import annotations

import math

import cv2
import numpy as np
import pinocchio as pin
import pytest

from stepopt.geometry.obstacles import Bar
from stepopt.perception.camera_model import PinholeCamera, StereoRig
from stepopt.perception.errors import PerceptionError
from stepopt.perception.estimates import (
    BarEstimate,
    Status,
    UncertaintyParams,
    ball_centre_centroid,
    ball_centre_sphere_fit,
    estimate_bar,
)
from stepopt.perception.outliers import OutlierParams, statistical_inliers

CAM = PinholeCamera(640, 480, 415.7, 415.7, 320.0, 239.0)
RIG = StereoRig(CAM, 0.14)


def pixel_rays(n: int = 400) -> np.ndarray:
    """Unit rays through a dense grid of pixels (camera frame)."""
    u, v = np.meshgrid(np.linspace(0, 639, n), np.linspace(0, 479, n))
    D = CAM.rays(np.column_stack([u.ravel(), v.ravel()]))
    return D / np.linalg.norm(D, axis=1, keepdims=True)


def cast_sphere(c: np.ndarray, r: float) -> np.ndarray:
    D = pixel_rays()
    b = D @ c
    disc = b * b - (c @ c - r * r)
    hit = disc > 0
    return D[hit] * (b[hit] - np.sqrt(disc[hit]))[:, None]


def cast_cylinder(o: np.ndarray, x0: np.ndarray, a: np.ndarray, r: float, half: float, rays: np.ndarray) -> np.ndarray:
    w = o - x0
    Dp = rays - np.outer(rays @ a, a)
    wp = w - (w @ a) * a
    A = np.einsum("ij,ij->i", Dp, Dp)
    b = Dp @ wp
    disc = b * b - A * (wp @ wp - r * r)
    hit = disc > 0
    t = (-b[hit] - np.sqrt(disc[hit])) / A[hit]
    P = o + rays[hit] * t[:, None]
    return P[np.abs((P - x0) @ a) < half]


BALL = (np.array([0.05, 0.12, 0.8]), 0.05)


def upper_half(P: np.ndarray, c: np.ndarray) -> np.ndarray:
    """The cap's points above the centre's image row (e.g. the lower part lost in shadow)."""
    return P[P[:, 1] / P[:, 2] < c[1] / c[2]]


def test_sphere_fit_is_exact_on_cast_points() -> None:
    """The default ball estimator recovers the centre from exact cap points, also from half the cap."""
    c, r = BALL
    P = cast_sphere(c, r)
    for Q in (P, upper_half(P, c)):
        assert np.linalg.norm(ball_centre_sphere_fit(Q, r) - c) < 1e-4


def test_cap_centroid_needs_the_whole_cap() -> None:
    """The centroid estimator is good to 1 mm on a whole cap, but its lateral position comes from the pixels'
    mean: from half the cap it is centimetres off (why the sphere fit is the default)."""
    c, r = BALL
    P = cast_sphere(c, r)
    assert np.linalg.norm(ball_centre_centroid(P, r) - c) < 1e-3
    assert np.linalg.norm(ball_centre_centroid(P, r, refine=0) - c) > np.linalg.norm(ball_centre_centroid(P, r) - c)
    assert np.linalg.norm(ball_centre_centroid(upper_half(P, c), r) - c) > 0.01


def bar_points(noise: float = 0.0, seed: int = 0) -> tuple[pin.SE3, np.ndarray, np.ndarray, float, float]:
    """A bar lying on the floor seen from 1.4 m, pitched down 0.6 rad; points moved along their rays by
    ``N(0, noise)`` [m] (a stereo depth error)."""
    T = pin.SE3(
        pin.rpy.rpyToMatrix(0.0, 0.6, 0.0) @ np.column_stack([[0, -1, 0], [0, 0, -1], [1, 0, 0]]),
        np.array([0.0, 0.0, 1.4]),
    )
    r, yaw = 0.03, math.radians(80.0)
    a = np.array([math.cos(yaw), math.sin(yaw), 0.0])
    x0 = np.array([1.8, 0.1, r])
    P = cast_cylinder(T.translation, x0, a, r, 1.0, pixel_rays(500) @ T.rotation.T)
    if noise > 0.0:
        D = (P - T.translation) / np.linalg.norm(P - T.translation, axis=1, keepdims=True)
        P = P + D * np.random.default_rng(seed).normal(0.0, noise, (len(P), 1))
    return T, P, x0, yaw, r


@pytest.mark.parametrize("fit", ["stereo", "floor", "fused"])
def test_bar_axis_exact_on_cast_points(fit: str) -> None:
    """Every fit recovers the axis line, yaw and height from exact points of the visible surface."""
    T, P, x0, yaw, r = bar_points()
    est = estimate_bar(P, T, r, RIG, UncertaintyParams(), 0.0, fit=fit)
    assert est.status is Status.SEEN
    assert abs(est.offset_of(x0[:2])) < 3e-4
    assert abs(math.remainder(est.yaw - yaw, math.pi)) < math.radians(0.02)
    assert abs(est.height - r) < 3e-4
    assert est.sigma_offset > 0.0 and est.sigma_yaw > 0.0


def test_floor_constraint_removes_the_depth_error() -> None:
    """With a 2 cm depth error per point, the stereo fit moves by millimetres; the floor fit (and the fused one
    with an exact camera pose) stays within 1 mm: the error is along the rays, the constraint removes it."""
    T, P, x0, _yaw, r = bar_points(noise=0.02)
    off = {
        fit: abs(estimate_bar(P, T, r, RIG, UncertaintyParams(), 0.0, fit=fit).offset_of(x0[:2]))
        for fit in ("stereo", "floor", "fused")
    }
    assert off["floor"] < 1e-3 and off["fused"] < 1e-3
    assert off["stereo"] > 2.0 * off["floor"]


def test_bar_estimate_moves_a_prior_bar_onto_its_line() -> None:
    """apply_to keeps the prior's length, radius and direction, and puts its axis on the perceived line."""
    prior = Bar(2.0, -1.0, 2.0, 1.0, 0.025)  # along +y
    est = BarEstimate(Status.SEEN, 0.0, np.array([2.15, 0.4]), -math.pi / 2 + 0.01, 0.025, (-0.5, 0.5))
    moved = est.apply_to(prior)
    assert moved.length == pytest.approx(prior.length)
    assert moved.radius == prior.radius
    assert moved.y1 > moved.y0  # direction kept although the estimate's yaw points the other way
    for p in ((moved.x0, moved.y0), (moved.x1, moved.y1)):
        assert abs(est.offset_of(np.array(p))) < 1e-9
    with pytest.raises(PerceptionError):
        BarEstimate(Status.LOST, 0.0).apply_to(prior)


def test_statistical_outlier_removal_drops_far_points() -> None:
    rng = np.random.default_rng(0)
    P = rng.normal(0.0, 0.01, (500, 3))
    far = rng.uniform(0.2, 0.3, (10, 3))
    keep = statistical_inliers(np.vstack([P, far]), OutlierParams(k=16, std_mul=2.0))
    assert not keep[500:].any()
    assert keep[:500].mean() > 0.95


def test_pinhole_and_reprojection_agree() -> None:
    """``cv2.perspectiveTransform`` with the rig's Q gives ``Z = f B / d`` and the pixel's ray."""
    rng = np.random.default_rng(1)
    P = np.column_stack([rng.uniform(-1, 1, 50), rng.uniform(-0.7, 0.7, 50), rng.uniform(1.0, 5.0, 50)])
    uv = CAM.project(P)
    d = RIG.disparity(P[:, 2])
    Q = cv2.perspectiveTransform(np.column_stack([uv, d]).reshape(-1, 1, 3), RIG.Q).reshape(-1, 3)
    np.testing.assert_allclose(Q, P, atol=1e-9)
    np.testing.assert_allclose(CAM.rays(uv) * P[:, 2:3], P, atol=1e-12)
