"""Exact planar distances between footprints and obstacles (shapely), for verification."""

from __future__ import annotations

import numpy as np
import shapely
from shapely.geometry import Polygon

from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Obstacle, exact_distance
from stepopt.geometry.se2 import Pose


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
