"""Exact planar distances between footprints and obstacles (shapely), for verification."""

from __future__ import annotations

import shapely
from shapely.geometry import Polygon

from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Obstacle, exact_distance
from stepopt.geometry.se2 import Pose


def footprint_polygon(pose: Pose, foot: FootSize) -> Polygon:
    """The exact sole rectangle at ``pose`` as a shapely polygon."""
    return Polygon(foot.corners(pose))


def footprint_distance(pose_a: Pose, pose_b: Pose, foot: FootSize) -> float:
    """Exact distance [m] between two sole rectangles (0 when they touch or overlap)."""
    return float(shapely.distance(footprint_polygon(pose_a, foot), footprint_polygon(pose_b, foot)))


def footprint_overlap_area(pose_a: Pose, pose_b: Pose, foot: FootSize) -> float:
    """Area [m²] of the intersection of two sole rectangles."""
    return float(footprint_polygon(pose_a, foot).intersection(footprint_polygon(pose_b, foot)).area)


def footprint_obstacle_distance(pose: Pose, foot: FootSize, obstacle: Obstacle) -> float:
    """Exact distance [m] between a sole rectangle and an obstacle's ground region.

    Negative or zero when they touch; for rounded shapes (circles, bars) the value
    inside is ``dist(core) - r`` which is negative.
    """
    return exact_distance(obstacle, footprint_polygon(pose, foot))
