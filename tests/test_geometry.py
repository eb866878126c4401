"""Exact and smooth planar distances (stepopt.geometry).

The NLP keeps footprints off obstacles with the smooth separations of
``stepopt.geometry.smooth``; a plan is only safe if those are *conservative*
(never larger than the exact distance), and only good if they are *tight* where
the exact SAT gap is the Euclidean distance (a face facing a point or a face).
Exact distances here are computed with shapely on rectangles built in the test.
"""

from __future__ import annotations

import math

import casadi as ca
import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from stepopt.geometry.exact import (
    footprint_distance,
    footprint_obstacle_distance,
    footprint_overlap_area,
    footprint_polygons,
)
from stepopt.geometry.footprint import FootSize, footprints_overlap
from stepopt.geometry.obstacles import Bar, Box, CircleHole, PolygonHole
from stepopt.geometry.smooth import (
    consecutive_feet_separation,
    half_plane_clearance,
    rect_polygon_separation,
    rect_rect_separation,
)

FOOT = FootSize()
HALF = FOOT.half_extents
K = 500.0  # PlannerConfig.smooth_k
EPS_TERM = 1e-4  # |x|_ε = sqrt(x² + ε²) with ε = 1e-4 adds at most (a + b) ε < 1e-4 m
N_POSES = 400


def rectangle(pose: np.ndarray, half: tuple[float, float] = HALF) -> Polygon:
    """The sole rectangle at ``pose``, built here (not with stepopt's helpers)."""
    x, y, th = pose
    a, b = half
    c, s = math.cos(th), math.sin(th)
    return Polygon([(x + c * u - s * v, y + s * u + c * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))])


def exact_region_distance(obstacle, rect: Polygon) -> float:
    """Exact distance [m] of a rectangle to an obstacle's ground region, from the obstacle's own fields."""
    if isinstance(obstacle, CircleHole):
        return rect.distance(Point(obstacle.x, obstacle.y)) - obstacle.radius
    if isinstance(obstacle, Bar):
        return rect.distance(LineString([(obstacle.x0, obstacle.y0), (obstacle.x1, obstacle.y1)])) - obstacle.radius
    if isinstance(obstacle, PolygonHole):
        return rect.distance(Polygon(obstacle.vertices))
    a, b = obstacle.sx / 2, obstacle.sy / 2
    c, s = math.cos(obstacle.yaw), math.sin(obstacle.yaw)
    box = Polygon(
        [(obstacle.x + c * u - s * v, obstacle.y + s * u + c * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))]
    )
    return rect.distance(box)


def separation_function(obstacle, k: float = K) -> ca.Function:
    """The NLP's smooth footprint-obstacle separation, as a numeric function of the pose."""
    pose = ca.SX.sym("pose", 3)
    V, r = obstacle.rounded_polygon()
    expr = rect_polygon_separation(pose, HALF, [(float(vx), float(vy)) for vx, vy in V], float(r), k)
    return ca.Function("sep", [pose], [expr])


def random_poses(rng: np.random.Generator, centre: tuple[float, float], spread: float, n: int) -> np.ndarray:
    xy = np.asarray(centre) + rng.uniform(-spread, spread, size=(n, 2))
    return np.column_stack([xy, rng.uniform(-math.pi, math.pi, n)])


OBSTACLES = {
    "circle_hole": CircleHole(0.3, -0.2, 0.15),
    "bar": Bar(-0.5, -0.3, 0.4, 0.35, 0.03),
    "polygon_hole": PolygonHole(((0.0, -0.2), (0.35, -0.1), (0.3, 0.25), (-0.05, 0.3), (-0.2, 0.05))),
    "box": Box(0.1, 0.2, 0.35, 0.6, 0.4, 0.7, 0.4),
}


def _centre(o) -> tuple[float, float]:
    V, _ = o.rounded_polygon()
    return tuple(np.mean(V, axis=0))


@pytest.mark.parametrize("kind", list(OBSTACLES))
def test_smooth_obstacle_separation_never_exceeds_exact_distance(kind: str) -> None:
    """Random footprints around each obstacle: smooth ≤ exact whenever the sole is outside the core,
    and smooth ≤ 0 whenever the sole touches the obstacle (so ``sep ≥ margin`` proves clearance)."""
    o = OBSTACLES[kind]
    f = separation_function(o)
    rng = np.random.default_rng(7)
    poses = random_poses(rng, _centre(o), 0.7, N_POSES)
    smooth = np.array([float(f(p)) for p in poses])
    exact = np.array([exact_region_distance(o, rectangle(p)) for p in poses])
    touching = exact <= 0.0
    assert touching.sum() >= 20 and (~touching).sum() >= 100, "the sample must cover both cases"
    assert np.all(smooth[~touching] <= exact[~touching] + 1e-9), np.max(smooth[~touching] - exact[~touching])
    assert np.all(smooth[touching] <= 1e-9), np.max(smooth[touching])


@pytest.mark.parametrize("kind", list(OBSTACLES))
def test_smooth_obstacle_separation_is_within_a_few_millimetres_of_exact_nearby(kind: str) -> None:
    """Conservative but useful: for soles 0-20 cm from the obstacle the smooth value is not far below."""
    o = OBSTACLES[kind]
    f = separation_function(o)
    rng = np.random.default_rng(11)
    poses = random_poses(rng, _centre(o), 0.7, N_POSES)
    exact = np.array([exact_region_distance(o, rectangle(p)) for p in poses])
    near = (exact > 0.0) & (exact < 0.2)
    smooth = np.array([float(f(p)) for p in poses[near]])
    # SAT gap ≤ Euclidean distance (vertex-vertex closest features), so the bound is loose on
    # random poses; what the NLP loses there stays well under the footprint margins' scale.
    assert np.median(exact[near] - smooth) < 0.02


def _face_separated_cases():
    """(name, obstacle, pose, exact gap d, N axes, M vertices): a sole face facing a point or a face."""
    d = 0.037
    a, b = HALF
    box = Box(1.0, 0.0, 0.35, 0.4, 0.6, 0.7, 0.0)
    square = PolygonHole(((0.5, -0.3), (0.9, -0.3), (0.9, 0.3), (0.5, 0.3)))
    circle = CircleHole(0.0, 0.0, 0.15)
    bar = Bar(0.6, -1.0, 0.6, 1.0, 0.03)
    rot = Box(0.0, 0.0, 0.35, 0.4, 0.6, 0.7, 0.7)  # yawed box, sole turned to face its +x face
    c, s = math.cos(0.7), math.sin(0.7)
    off = 0.2 + a + d
    return [
        ("box ahead", box, np.array([1.0 - 0.2 - a - d, 0.05, 0.0]), d, 8, 4),
        ("square behind", square, np.array([0.9 + a + d, -0.1, math.pi]), d, 8, 4),
        ("circle beside", circle, np.array([0.0, -(0.15 + b + d), 0.0]), d, 4, 1),
        ("bar ahead", bar, np.array([0.6 - 0.03 - a - d, 0.2, 0.0]), d, 6, 2),
        ("yawed box", rot, np.array([c * off, s * off, 0.7 + math.pi]), d, 8, 4),
    ]


@pytest.mark.parametrize("k", [100.0, 500.0, 2000.0])
@pytest.mark.parametrize("case", _face_separated_cases(), ids=lambda c: c[0] if isinstance(c, tuple) else None)
def test_smooth_separation_is_within_log_bound_of_sat_gap_when_face_separated(case, k: float) -> None:
    """Separated along a face, the SAT gap is the exact distance d and the smooth value lies in
    ``[d - (log N + log M)/k, d]``."""
    _, o, pose, d, n_axes, m_vertices = case
    assert exact_region_distance(o, rectangle(pose)) == pytest.approx(d, abs=1e-9)
    smooth = float(separation_function(o, k)(pose))
    bound = (math.log(n_axes) + math.log(m_vertices)) / k
    assert d - bound - EPS_TERM <= smooth <= d + 1e-9


def test_smooth_separation_converges_to_exact_as_k_grows() -> None:
    """The conservatism shrinks like 1/k: sharper smoothing, closer to the exact gap."""
    _, o, pose, d, _, _ = _face_separated_cases()[0]
    gaps = [d - float(separation_function(o, k)(pose)) for k in (50.0, 200.0, 800.0, 3200.0)]
    assert all(g2 < g1 for g1, g2 in zip(gaps, gaps[1:]))
    assert gaps[-1] < 1e-3


def test_smooth_feet_separation_never_exceeds_exact_distance() -> None:
    """Two footprints anywhere: the all-pairs smooth separation is ≤ the exact distance when apart
    and ≤ 0 when they overlap."""
    pa, pb = ca.SX.sym("a", 3), ca.SX.sym("b", 3)
    f = ca.Function("sep", [pa, pb], [rect_rect_separation(pa, pb, HALF, K)])
    rng = np.random.default_rng(3)
    A = random_poses(rng, (0.0, 0.0), 0.05, N_POSES)
    B = random_poses(rng, (0.0, 0.0), 0.45, N_POSES)
    smooth = np.array([float(f(a, b)) for a, b in zip(A, B)])
    exact = np.array([rectangle(a).distance(rectangle(b)) for a, b in zip(A, B)])
    apart = exact > 0
    assert apart.sum() >= 100 and (~apart).sum() >= 20
    assert np.all(smooth[apart] <= exact[apart] + 1e-9)
    assert np.all(smooth[~apart] <= 1e-9)


@pytest.mark.parametrize("side", [1.0, -1.0], ids=["left", "right"])
def test_consecutive_feet_separation_is_conservative_for_reachable_steps(side: float) -> None:
    """Steps inside generous bounds (next foot on its own side): smooth ≤ exact, and ≤ 0 on overlap."""
    pp, pn = ca.SX.sym("p", 3), ca.SX.sym("n", 3)
    f = ca.Function("sep", [pp, pn], [consecutive_feet_separation(pp, pn, HALF, side, K)])
    rng = np.random.default_rng(5)
    prev = random_poses(rng, (0.0, 0.0), 1.0, N_POSES)
    q = np.column_stack(
        [rng.uniform(-0.3, 0.45, N_POSES), side * rng.uniform(0.05, 0.35, N_POSES), rng.uniform(-0.45, 0.45, N_POSES)]
    )
    c, s = np.cos(prev[:, 2]), np.sin(prev[:, 2])
    nxt = np.column_stack(
        [prev[:, 0] + c * q[:, 0] - s * q[:, 1], prev[:, 1] + s * q[:, 0] + c * q[:, 1], prev[:, 2] + q[:, 2]]
    )
    smooth = np.array([float(f(a, b)) for a, b in zip(prev, nxt)])
    exact = np.array([rectangle(a).distance(rectangle(b)) for a, b in zip(prev, nxt)])
    apart = exact > 0
    assert apart.sum() >= 100 and (~apart).sum() >= 10
    assert np.all(smooth[apart] <= exact[apart] + 1e-9)
    assert np.all(smooth[~apart] <= 1e-9)


def test_consecutive_feet_separation_is_tight_for_a_parallel_stance() -> None:
    """Feet side by side 0.19 m apart: exact gap 0.05 m, smooth within log(2)/k of it."""
    pp, pn = ca.SX.sym("p", 3), ca.SX.sym("n", 3)
    f = ca.Function("sep", [pp, pn], [consecutive_feet_separation(pp, pn, HALF, 1.0, K)])
    right = np.array([0.3, -0.095, 0.2])
    left = np.array([0.3 - 0.19 * math.sin(0.2), -0.095 + 0.19 * math.cos(0.2), 0.2])
    exact = rectangle(right).distance(rectangle(left))
    assert exact == pytest.approx(0.05, abs=1e-9)
    assert exact - math.log(2) / K - EPS_TERM <= float(f(right, left)) <= exact + 1e-9


def test_half_plane_clearance_is_a_lower_bound_of_the_lowest_corner() -> None:
    """A bar's side as a half plane: the clearance never exceeds, and is within 0.1 mm of,
    the signed distance of the sole's lowest corner to the line."""
    pose = ca.SX.sym("p", 3)
    p0, n = (0.8, 0.0), (-math.cos(0.3), -math.sin(0.3))
    f = ca.Function("c", [pose], [half_plane_clearance(pose, HALF, p0, n)])
    rng = np.random.default_rng(9)
    for p in random_poses(rng, (0.3, 0.0), 0.5, 200):
        corners = np.asarray(rectangle(p).exterior.coords)[:4]
        lowest = float(np.min((corners - p0) @ np.asarray(n)))
        assert lowest - EPS_TERM <= float(f(p)) <= lowest + 1e-12


def test_exact_distance_of_a_parallel_stance_is_width_minus_sole_width() -> None:
    left, right = np.array([0.0, 0.095, 0.0]), np.array([0.0, -0.095, 0.0])
    assert footprint_distance(left, right, FOOT) == pytest.approx(0.19 - FOOT.width, abs=1e-12)


def test_exact_distance_to_a_circle_hole_is_centre_distance_minus_radius() -> None:
    """A sole whose front edge is 0.1 m behind a hole of radius 0.15: exact distance 0.1 m,
    and -r … 0 when it overlaps the hole."""
    hole = CircleHole(1.0, 0.0, 0.15)
    pose = np.array([1.0 - 0.15 - 0.1 - FOOT.length / 2, 0.0, 0.0])
    assert footprint_obstacle_distance(pose, FOOT, hole) == pytest.approx(0.1, abs=1e-9)
    assert footprint_obstacle_distance(np.array([1.0, 0.0, 0.3]), FOOT, hole) == pytest.approx(-0.15)


def test_vectorized_footprints_match_single_rectangles() -> None:
    """The verifier's vectorized rectangles are the same soles as rectangles built one by one."""
    poses = random_poses(np.random.default_rng(2), (0.0, 0.0), 2.0, 50)
    polys = footprint_polygons(poses, FOOT)
    for p, poly in zip(poses, polys):
        assert shapely.equals_exact(shapely.normalize(poly), shapely.normalize(rectangle(p)), tolerance=1e-12)


def test_box_ground_footprint_turns_with_yaw() -> None:
    """A 0.8 × 0.4 box turned by 90°: its ground footprint is 0.4 along x and 0.8 along y."""
    box = Box(1.0, 2.0, 0.35, 0.8, 0.4, 0.7, math.pi / 2)
    xs, ys = box.corners()[:, 0], box.corners()[:, 1]
    assert np.ptp(xs) == pytest.approx(0.4) and np.ptp(ys) == pytest.approx(0.8)
    assert Polygon(box.corners()).exterior.is_ccw


def test_separating_axis_overlap_test_agrees_with_shapely() -> None:
    """footprints_overlap (plain-Python SAT) says 'touch or overlap' exactly when shapely's distance is 0."""
    rng = np.random.default_rng(21)
    both = 0
    for _ in range(3000):
        a = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
        b = np.array([*rng.uniform(-0.35, 0.35, 2), rng.uniform(-math.pi, math.pi)])
        apart = footprint_distance(a, b, FOOT) > 1e-9
        overlapping = footprint_overlap_area(a, b, FOOT) > 1e-12
        if not apart and not overlapping:
            continue  # touching within rounding: either answer is right
        assert footprints_overlap(a, b, FOOT) == overlapping, (a, b)
        both += overlapping
    assert 300 < both < 2700  # both outcomes were exercised
