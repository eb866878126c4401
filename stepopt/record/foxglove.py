"""Building blocks of Foxglove messages as plain dicts (complete: every field the schemas require).

The vendored schemas (``schemas/foxglove/``) list every field as required, so each
builder fills them all. Units: [m], [rad], colours in 0..1, times in nanoseconds
since the session clock's epoch (``{"sec", "nsec"}`` on the wire).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Sequence
from typing import TYPE_CHECKING, Any

if TYPE_CHECKING:
    import numpy as np

Color = tuple[float, float, float, float]
"""``(r, g, b, a)`` in 0..1."""

LEFT: Color = (0.12, 0.47, 0.71, 1.0)
RIGHT: Color = (0.84, 0.15, 0.16, 1.0)
OBSTACLE: Color = (0.35, 0.35, 0.35, 0.9)
BAR: Color = (1.0, 0.5, 0.05, 1.0)
BOX: Color = (0.55, 0.34, 0.29, 0.9)

LINE_STRIP, LINE_LOOP, LINE_LIST = 0, 1, 2
"""``foxglove.LineType``."""
POINTS_LINE_LOOP = 2
"""``foxglove.PointsAnnotationType.LINE_LOOP`` (image annotations)."""


def side_color(side: str, alpha: float = 1.0) -> Color:
    """Blue for the left foot, red for the right, with opacity ``alpha``."""
    r, g, b, _ = LEFT if side == "left" else RIGHT
    return (r, g, b, alpha)


def stamp(t_ns: int) -> dict[str, int]:
    """``{"sec", "nsec"}`` of a time ``t_ns`` >= 0 [ns]."""
    if t_ns < 0:
        raise ValueError(f"time {t_ns} ns is before the epoch; Foxglove times are >= 0")
    sec, nsec = divmod(int(t_ns), 1_000_000_000)
    return {"sec": sec, "nsec": nsec}


def color(c: Color) -> dict[str, float]:
    return {"r": float(c[0]), "g": float(c[1]), "b": float(c[2]), "a": float(c[3])}


def vec3(x: float, y: float, z: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z)}


def quat(x: float, y: float, z: float, w: float) -> dict[str, float]:
    return {"x": float(x), "y": float(y), "z": float(z), "w": float(w)}


def yaw_quat(theta: float) -> dict[str, float]:
    """Rotation by ``theta`` [rad] about z: ``q = (0, 0, sin θ/2, cos θ/2)``."""
    return quat(0.0, 0.0, math.sin(0.5 * theta), math.cos(0.5 * theta))


def pose(x: float = 0.0, y: float = 0.0, z: float = 0.0, theta: float = 0.0) -> dict[str, Any]:
    """A ``foxglove.Pose`` at ``(x, y, z)`` [m], turned by ``theta`` [rad] about z."""
    return {"position": vec3(x, y, z), "orientation": yaw_quat(theta)}


def pose_xyzquat(p: Sequence[float] | np.ndarray) -> dict[str, Any]:
    """A ``foxglove.Pose`` from ``(x, y, z, qx, qy, qz, qw)`` (Pinocchio's XYZQUAT)."""
    return {"position": vec3(p[0], p[1], p[2]), "orientation": quat(p[3], p[4], p[5], p[6])}


def cube(p: dict[str, Any], size: tuple[float, float, float], c: Color) -> dict[str, Any]:
    return {"pose": p, "size": vec3(*size), "color": color(c)}


def sphere(p: dict[str, Any], diameter: float, c: Color) -> dict[str, Any]:
    return {"pose": p, "size": vec3(diameter, diameter, diameter), "color": color(c)}


def cylinder(p: dict[str, Any], diameter: float, height: float, c: Color) -> dict[str, Any]:
    """A cylinder along the pose's z axis."""
    return {
        "pose": p,
        "size": vec3(diameter, diameter, height),
        "bottom_scale": 1.0,
        "top_scale": 1.0,
        "color": color(c),
    }


def line(
    points: Iterable[Sequence[float]],
    c: Color,
    thickness: float = 0.01,
    kind: int = LINE_STRIP,
    scale_invariant: bool = False,
) -> dict[str, Any]:
    """A line through ``points`` ((x, y) or (x, y, z) [m]) in the entity frame; ``kind`` is a LineType."""
    pts = [vec3(p[0], p[1], p[2] if len(p) > 2 else 0.0) for p in points]
    return {
        "type": kind,
        "pose": pose(),
        "thickness": float(thickness),
        "scale_invariant": scale_invariant,
        "points": pts,
        "color": color(c),
        "colors": [],
        "indices": [],
    }


def triangle_list(points: Sequence[Sequence[float]], c: Color) -> dict[str, Any]:
    """A triangle list: every three ``points`` ((x, y) or (x, y, z) [m]) make one triangle."""
    pts = [vec3(p[0], p[1], p[2] if len(p) > 2 else 0.0) for p in points]
    return {"pose": pose(), "points": pts, "color": color(c), "colors": [], "indices": []}


def fan(polygon: Sequence[Sequence[float]], z: float = 0.0) -> list[tuple[float, float, float]]:
    """Triangles ``(p0, p_i, p_i+1)`` covering a convex ``polygon`` (k, 2) at height ``z`` [m]."""
    out: list[tuple[float, float, float]] = []
    for i in range(1, len(polygon) - 1):
        for p in (polygon[0], polygon[i], polygon[i + 1]):
            out.append((float(p[0]), float(p[1]), z))
    return out


def text(p: dict[str, Any], s: str, size: float = 0.05, c: Color = (0.0, 0.0, 0.0, 1.0)) -> dict[str, Any]:
    return {
        "pose": p,
        "billboard": True,
        "font_size": float(size),
        "scale_invariant": False,
        "color": color(c),
        "text": s,
    }


def entity(
    t_ns: int,
    entity_id: str,
    frame_id: str = "world",
    *,
    cubes: list | None = None,
    spheres: list | None = None,
    cylinders: list | None = None,
    lines: list | None = None,
    triangles: list | None = None,
    texts: list | None = None,
    metadata: dict[str, str] | None = None,
    frame_locked: bool = False,
) -> dict[str, Any]:
    """A ``foxglove.SceneEntity`` that stays until replaced (lifetime 0)."""
    return {
        "timestamp": stamp(t_ns),
        "frame_id": frame_id,
        "id": entity_id,
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": frame_locked,
        "metadata": [{"key": k, "value": v} for k, v in (metadata or {}).items()],
        "arrows": [],
        "cubes": cubes or [],
        "spheres": spheres or [],
        "cylinders": cylinders or [],
        "lines": lines or [],
        "triangles": triangles or [],
        "texts": texts or [],
        "models": [],
    }


def scene_update(entities: list[dict[str, Any]], deletions: list[dict[str, Any]] | None = None) -> dict[str, Any]:
    """A ``foxglove.SceneUpdate``."""
    return {"deletions": deletions or [], "entities": entities}


def delete_all(t_ns: int) -> dict[str, Any]:
    """A ``foxglove.SceneEntityDeletion`` of every entity of the topic older than ``t_ns``."""
    return {"timestamp": stamp(t_ns), "type": 1, "id": ""}
