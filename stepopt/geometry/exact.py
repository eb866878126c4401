"""Exact planar distances between footprints and obstacles, for verification.

Two implementations of the same numbers:

- :func:`sole_obstacle_distances` and :func:`sole_pair_distances`, the planner's checks: the
  vectorized separating-axis geometry of :mod:`stepopt.geometry.sat` (NumPy, one call for all
  soles and obstacles) for the built-in kinds, whose rounded convex polygon ``(V, r)`` *is* their
  ground region; shapely for a registered kind, whose exact region only its ``ground_shape`` knows.
  ``tests/test_sat.py`` holds the SAT to shapely's values (within 1e-9 m) on thousands of random pairs.
- the shapely polygons (:func:`footprint_polygons`, :func:`footprint_distance`, ...), used by the
  independent check :func:`stepopt.planner.verify.verify_plan` and by pictures and tools.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence

import numpy as np
import shapely
from numpy.typing import ArrayLike, NDArray
from shapely.geometry import Polygon

from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Bar, Box, CircleHole, Obstacle, PolygonHole, exact_distance
from stepopt.geometry.sat import RoundedPolygons, rect_polygon_distances, rect_rect_distances
from stepopt.geometry.se2 import Pose

SAT_KINDS = (CircleHole, Bar, PolygonHole, Box)
"""The kinds whose rounded polygon is exactly their ground region (measured with the SAT)."""


def footprint_polygon(pose: Pose, foot: FootSize) -> Polygon:
    """The exact sole rectangle at ``pose`` as a shapely polygon."""
    return Polygon(foot.corners(pose))


def footprint_polygons(poses: np.ndarray, foot: FootSize) -> np.ndarray:
    """Exact sole rectangles at ``poses`` (N×3) as a numpy array of shapely polygons (vectorized)."""
    poses = np.asarray(poses, dtype=float).reshape(-1, 3)
    local = foot.corners_local()
    c, s = np.cos(poses[:, 2]), np.sin(poses[:, 2])
    xs = poses[:, None, 0] + c[:, None] * local[None, :, 0] - s[:, None] * local[None, :, 1]
    ys = poses[:, None, 1] + s[:, None] * local[None, :, 0] + c[:, None] * local[None, :, 1]
    return shapely.polygons(np.stack([xs, ys], axis=-1))


def footprint_distance(pose_a: Pose, pose_b: Pose, foot: FootSize) -> float:
    """Exact distance [m] between two sole rectangles (0 when they touch or overlap)."""
    a, b = footprint_polygons(np.array([pose_a, pose_b], dtype=float), foot)
    return float(shapely.distance(a, b))


def footprint_overlap_area(pose_a: Pose, pose_b: Pose, foot: FootSize) -> float:
    """Area [m²] of the intersection of two sole rectangles."""
    return float(footprint_polygon(pose_a, foot).intersection(footprint_polygon(pose_b, foot)).area)


def footprint_obstacle_distance(pose: Pose, foot: FootSize, obstacle: Obstacle) -> float:
    """Exact distance [m] between a sole rectangle and an obstacle's ground region.

    Negative or zero when they touch; for rounded shapes (circles, bars) the value
    inside is ``dist(core) - r`` which is negative.
    """
    return exact_distance(obstacle, footprint_polygon(pose, foot))


@functools.lru_cache(maxsize=512)
def _sat_split(obstacles: tuple[Obstacle, ...]) -> tuple[NDArray[np.intp], RoundedPolygons, NDArray[np.intp]]:
    """The indices of the SAT kinds, their rounded polygons, and the indices of the others (built once per
    obstacle set: a replan's scene keeps its obstacles)."""
    sat = np.array([k for k, o in enumerate(obstacles) if type(o) in SAT_KINDS], dtype=np.intp)
    rest = np.array([k for k, o in enumerate(obstacles) if type(o) not in SAT_KINDS], dtype=np.intp)
    return sat, RoundedPolygons.from_obstacles([obstacles[k] for k in sat]), rest


def sole_obstacle_distances(poses: ArrayLike, foot: FootSize, obstacles: Sequence[Obstacle]) -> NDArray[np.float64]:
    """Exact distances ``(N, K)`` [m] of the soles at ``poses`` (N×3) to the obstacles' ground regions.

    ``D[i, k] = dist(sole_i, core_k) - r_k`` (:func:`stepopt.geometry.obstacles.exact_distance`): ``≤ 0``
    when the sole touches or enters the region.
    """
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    obstacles = tuple(obstacles)
    out = np.zeros((P.shape[0], len(obstacles)))
    if not obstacles or not P.shape[0]:
        return out
    sat, polygons, rest = _sat_split(obstacles)
    if sat.size:
        out[:, sat] = rect_polygon_distances(P, foot.half_extents, polygons)
    if rest.size:
        soles = footprint_polygons(P, foot)
        cores = np.array([obstacles[k].ground_shape() for k in rest], dtype=object)
        radii = np.array([obstacles[k].ground_radius for k in rest])
        out[:, rest] = shapely.distance(soles[:, None], cores[None, :]) - radii[None, :]
    return out


def sole_pair_distances(poses_a: ArrayLike, poses_b: ArrayLike, foot: FootSize) -> NDArray[np.float64]:
    """Exact distances ``(N,)`` [m] of the soles at ``poses_a[i]`` and ``poses_b[i]`` (N×3 each); 0 on contact."""
    return rect_rect_distances(poses_a, poses_b, foot.half_extents)
