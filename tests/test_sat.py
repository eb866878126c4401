"""Exact vectorized geometry (stepopt.geometry.sat) against shapely.

The search and (next) the plan verification decide collisions with these functions
instead of shapely, so they must give shapely's numbers: the distance of a sole
rectangle to every kind of obstacle (circle hole = point + radius, bar = segment +
radius, polygon hole, box) and to another sole, over thousands of random pairs,
including pairs that overlap, touch nearly, or are far apart.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
import shapely
from shapely.geometry import LineString, Point, Polygon

from stepopt.errors import SceneError
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Bar, Box, CircleHole, PolygonHole
from stepopt.geometry.sat import (
    RoundedPolygons,
    point_polygon_distances,
    points_clear,
    rect_corners,
    rect_halfplane_clearance,
    rect_polygon_distances,
    rect_polygon_overlaps,
    rect_rect_distances,
)

FOOT = FootSize()
HALF = FOOT.half_extents
N_POSES = 1500
TOL = 1e-9


def rectangles(poses: np.ndarray) -> np.ndarray:
    """Shapely rectangles built here from the poses (not with stepopt's corner helper)."""
    a, b = HALF
    out = []
    for x, y, th in poses:
        c, s = math.cos(th), math.sin(th)
        out.append(Polygon([(x + c * u - s * v, y + s * u + c * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))]))
    return np.array(out, dtype=object)


def random_poses(rng: np.random.Generator, n: int, spread: float = 1.2) -> np.ndarray:
    return np.column_stack([rng.uniform(-spread, spread, (n, 2)), rng.uniform(-math.pi, math.pi, n)])


def random_convex(rng: np.random.Generator, m: int) -> np.ndarray:
    """A random convex polygon (counter-clockwise) of ``m`` vertices on an ellipse."""
    ang = np.sort(rng.uniform(0, 2 * math.pi, m))
    r = rng.uniform(0.05, 0.5, 2)
    rot = rng.uniform(-math.pi, math.pi)
    pts = np.column_stack([r[0] * np.cos(ang), r[1] * np.sin(ang)])
    c, s = math.cos(rot), math.sin(rot)
    return pts @ np.array([[c, s], [-s, c]]) + rng.uniform(-0.6, 0.6, 2)


def random_obstacles(rng: np.random.Generator) -> list:
    obs = []
    for _ in range(6):
        obs.append(CircleHole(*rng.uniform(-0.8, 0.8, 2), float(rng.uniform(0.02, 0.4))))
        a, b = rng.uniform(-0.9, 0.9, (2, 2))
        obs.append(Bar(*a, *b, float(rng.uniform(0.01, 0.08))))
        obs.append(PolygonHole(tuple(map(tuple, random_convex(rng, int(rng.integers(3, 9)))))))
        obs.append(Box(*rng.uniform(-0.7, 0.7, 2), 0.4, *rng.uniform(0.1, 0.8, 2), 0.7, float(rng.uniform(-3, 3))))
    return obs


def shapely_cores(obstacles: list) -> tuple[np.ndarray, np.ndarray]:
    """Each obstacle as shapely sees it, from its own fields: its core (point, segment or polygon, an object
    array) and its radius [m] (0 for polygons and boxes)."""
    cores, radii = [], []
    for o in obstacles:
        if isinstance(o, CircleHole):
            cores.append(Point(o.x, o.y))
            radii.append(o.radius)
        elif isinstance(o, Bar):
            cores.append(LineString([(o.x0, o.y0), (o.x1, o.y1)]))
            radii.append(o.radius)
        elif isinstance(o, PolygonHole):
            cores.append(Polygon(o.vertices))
            radii.append(0.0)
        else:
            cores.append(Polygon(o.corners()))
            radii.append(0.0)
    return np.array(cores, dtype=object), np.array(radii)


def shapely_distances(poses: np.ndarray, obstacles: list) -> np.ndarray:
    """``distance(rectangle, core) - r`` computed by shapely from the obstacles' own fields."""
    cores, radii = shapely_cores(obstacles)
    return shapely.distance(rectangles(poses)[:, None], cores[None, :]) - radii


@pytest.mark.parametrize("seed", [0, 1])
def test_rectangle_to_every_obstacle_kind_matches_shapely(seed: int) -> None:
    """N×K distances of soles to circles, bars, polygons and boxes equal shapely's to 1e-9."""
    rng = np.random.default_rng(seed)
    obstacles = random_obstacles(rng)
    poses = random_poses(rng, N_POSES)
    D = rect_polygon_distances(poses, HALF, RoundedPolygons.from_obstacles(obstacles))
    S = shapely_distances(poses, obstacles)
    assert D.shape == (N_POSES, len(obstacles))
    assert np.abs(D - S).max() < TOL
    # the sample covers overlap, near contact and separation for every kind
    for k in range(4):
        col = S[:, k::4]
        assert (col <= 0).any() and ((col > 0) & (col < 0.02)).any() and (col > 0.3).any()


def test_point_distances_match_shapely() -> None:
    """Points to every obstacle kind (paired), and the clear-of test built on them, as shapely says
    (inside a core: ``-r``, shapely's ``distance`` being 0 there)."""
    rng = np.random.default_rng(4)
    obstacles = random_obstacles(rng)
    polys = RoundedPolygons.from_obstacles(obstacles)
    pts = rng.uniform(-1.2, 1.2, (3000, 2))
    k = rng.integers(len(obstacles), size=len(pts))
    d = point_polygon_distances(pts, polys.subset(k))
    cores = shapely_distances_points(pts, obstacles)
    assert np.abs(d - cores[np.arange(len(pts)), k]).max() < TOL
    clear = points_clear(pts, polys, 0.05)
    assert (clear == (cores.min(axis=1) >= 0.05)).all() and clear.any() and not clear.all()


def shapely_distances_points(pts: np.ndarray, obstacles: list) -> np.ndarray:
    """``distance(point, core) - r`` by shapely."""
    cores, radii = shapely_cores(obstacles)
    points = np.array([Point(*p) for p in pts], dtype=object)
    return shapely.distance(points[:, None], cores[None, :]) - radii


def test_near_contact_pairs_match_shapely() -> None:
    """Soles placed a hair (±1e-6 m .. 1e-3 m) from a polygon, along random directions: overlap and gap both right."""
    rng = np.random.default_rng(7)
    V = random_convex(rng, 6)
    poly = PolygonHole(tuple(map(tuple, V)))
    rp = RoundedPolygons.from_obstacles([poly])
    poses = random_poses(rng, 4000, 0.0)
    # push each sole away from the polygon along a random direction until it just clears it, then back by gap
    direction = rng.uniform(-math.pi, math.pi, len(poses))
    u = np.column_stack([np.cos(direction), np.sin(direction)])
    base = poses.copy()
    base[:, :2] = V.mean(axis=0)
    lo, hi = np.zeros(len(poses)), np.full(len(poses), 2.0)
    for _ in range(60):  # bisection on the contact distance along u
        mid = 0.5 * (lo + hi)
        P = base.copy()
        P[:, :2] += mid[:, None] * u
        d = rect_polygon_distances(P, HALF, rp)[:, 0]
        lo, hi = np.where(d > 0, lo, mid), np.where(d > 0, mid, hi)
    gap = rng.uniform(-1e-3, 1e-3, len(poses))
    P = base.copy()
    P[:, :2] += (hi + gap)[:, None] * u
    D = rect_polygon_distances(P, HALF, rp)[:, 0]
    S = shapely_distances(P, [poly])[:, 0]
    assert np.abs(D - S).max() < TOL
    assert (S == 0).sum() > 1000 and (S > 0).sum() > 1000


def test_sole_to_sole_distance_matches_shapely() -> None:
    """Pairs of soles (the feet check): elementwise distances equal shapely's, 0 when they overlap."""
    rng = np.random.default_rng(3)
    A = random_poses(rng, 3000, 0.4)
    B = A + np.column_stack([rng.uniform(-0.5, 0.5, (3000, 2)), rng.uniform(-math.pi, math.pi, 3000)])
    d = rect_rect_distances(A, B, HALF)
    s = shapely.distance(rectangles(A), rectangles(B))
    assert np.abs(d - s).max() < TOL
    assert (s == 0).sum() > 300 and (s > 0).sum() > 300
    # one pose against many broadcasts
    d1 = rect_rect_distances(A[:1], B, HALF)
    assert np.abs(d1 - shapely.distance(rectangles(A[:1])[0], rectangles(B))).max() < TOL


def test_overlap_test_is_the_distance_below_the_margin() -> None:
    """``rect_polygon_overlaps(margin)`` is exactly ``D < margin`` (``D <= 0`` at margin 0), near or far."""
    rng = np.random.default_rng(11)
    obstacles = random_obstacles(rng)
    rp = RoundedPolygons.from_obstacles(obstacles)
    poses = random_poses(rng, N_POSES, 2.0)
    D = shapely_distances(poses, obstacles)
    for margin in (0.0, 0.02, 0.1):
        hit = rect_polygon_overlaps(poses, HALF, rp, margin)
        want = margin > D if margin > 0 else D <= 0
        assert (hit == want).all()


def test_clockwise_polygons_are_reoriented() -> None:
    """A polygon given clockwise gets the same distances as counter-clockwise (the SAT needs outward normals)."""
    rng = np.random.default_rng(5)
    V = random_convex(rng, 5)
    poses = random_poses(rng, 500)
    ccw = rect_polygon_distances(poses, HALF, RoundedPolygons.from_arrays([(V, 0.0)]))
    cw = rect_polygon_distances(poses, HALF, RoundedPolygons.from_arrays([(V[::-1], 0.0)]))
    assert np.abs(ccw - cw).max() < TOL


def test_halfplane_clearance_is_the_nearest_corner() -> None:
    """Clearance of a sole on the side of a line = least signed distance of its corners (from shapely's coordinates)."""
    rng = np.random.default_rng(2)
    poses = random_poses(rng, 1000)
    point, normal = np.array([0.1, -0.2]), np.array([0.6, 0.8])
    got = rect_halfplane_clearance(poses, HALF, point, 2.0 * normal)
    corners = np.array([np.asarray(r.exterior.coords)[:4] for r in rectangles(poses)])
    want = ((corners - point) @ normal).min(axis=1)
    assert np.abs(got - want).max() < TOL
    assert np.allclose(rect_corners(poses, HALF), corners)


def test_bad_polygons_are_refused_with_the_obstacle_named() -> None:
    with pytest.raises(SceneError, match=r"obstacles\[1\]"):
        RoundedPolygons.from_arrays([(np.zeros((1, 2)), 0.1), (np.zeros((0, 2)), 0.1)])
    with pytest.raises(SceneError, match=r"obstacles\[0\].*radius"):
        RoundedPolygons.from_arrays([(np.zeros((1, 2)), -0.1)])
    with pytest.raises(SceneError, match=r"obstacles\[0\]"):
        RoundedPolygons.from_arrays([(np.array([[0.0, np.nan]]), 0.1)])


def test_subset_keeps_the_order_asked() -> None:
    rng = np.random.default_rng(4)
    obstacles = random_obstacles(rng)
    rp = RoundedPolygons.from_obstacles(obstacles)
    keep = [5, 0, 17, 2]
    poses = random_poses(rng, 200)
    assert (
        np.abs(
            rect_polygon_distances(poses, HALF, rp.subset(keep)) - rect_polygon_distances(poses, HALF, rp)[:, keep]
        ).max()
        < TOL
    )
