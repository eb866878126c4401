"""Exact planar geometry of many sole rectangles at once (vectorized NumPy, no shapely).

Obstacles are *rounded* convex polygons ``(V, r)``: the points within ``r`` [m] of
the convex hull of the vertices ``V`` (counter-clockwise; one vertex is a point, two
a segment; see :mod:`stepopt.geometry.obstacles`). Every query works in the frame
of the rectangle, where it is the box ``[-a, a] × [-b, b]`` and a polygon has the
vertices ``q_i = R(-θ) (v_i - c)``. For the box and a convex polygon:

- **overlap** (separating-axis theorem): they intersect iff no candidate axis
  separates them; the axes are the box's ``x`` and ``y`` (the polygon's range misses
  ``[-a, a]`` or ``[-b, b]``) and the polygon's outward edge normals ``n_i``, which
  separate when the box's lowest projection ``-(a |n_x| + b |n_y|)`` lies beyond the
  edge, ``> n_i·q_i``. Touching counts as overlap (distance 0). A zero-length edge
  (a point, or a repeated vertex) has ``n = 0`` and never separates;
- **distance**: 0 on overlap; otherwise the closest points of two disjoint convex
  polygons lie on their boundaries and one of them is a vertex, so

      d = min( min_i |max(|q_i| - (a, b), 0)|,  min_{corner k, edge e} d(k, e) )

  (a polygon vertex to the box; a box corner to a polygon edge) with the
  point-to-segment distance ``d(p, [s0, s0 + e]) = |p - s0 - t e|``,
  ``t = clip((p - s0)·e / |e|², 0, 1)``.

The distance of a rectangle to a rounded polygon ``(V, r)`` is ``d(A, conv V) - r``,
exactly what :func:`stepopt.geometry.obstacles.exact_distance` computes with shapely
(so it is ``-r`` when the rectangle touches the core, never a signed depth).

All functions take arrays of poses ``(x, y, θ)`` [m, m, rad] and answer for all of
them in one call: :func:`rect_polygon_distances` gives the ``N × K`` distances of
``N`` soles to ``K`` obstacles, :func:`rect_rect_distances` the distances of pairs of
soles.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from stepopt.errors import SceneError
from stepopt.geometry.obstacles import Obstacle

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class RoundedPolygons:
    """``K`` rounded convex polygons ``(V_k, r_k)`` as padded arrays, for vectorized queries.

    Every polygon is counter-clockwise and padded to the largest vertex count ``M`` by repeating
    its last vertex (the repeated vertices add zero-length edges, which change no distance and
    separate nothing). Build it once per scene with :meth:`from_obstacles` (or
    :meth:`from_arrays`) and query it with :func:`rect_polygon_distances` /
    :func:`rect_polygon_overlaps`.

    Attributes:
        vertices: ``(K, M, 2)`` [m].
        edges: ``(K, M, 2)``: ``V_{i+1} - V_i`` (cyclic) [m].
        radii: ``(K,)`` [m].
        centres: Centre of each polygon's bounding circle ``(K, 2)`` [m].
        reach: Radius of each bounding circle, rounding included ``(K,)`` [m].
    """

    vertices: FloatArray
    edges: FloatArray
    radii: FloatArray
    centres: FloatArray
    reach: FloatArray

    @property
    def count(self) -> int:
        """Number of polygons ``K``."""
        return int(self.radii.size)

    @classmethod
    def from_arrays(cls, polygons: Sequence[tuple[ArrayLike, float]]) -> RoundedPolygons:
        """From ``(V, r)`` pairs: ``V`` (m×2, convex, m ≥ 1; clockwise ones are reversed) [m] and ``r ≥ 0`` [m].

        Raises:
            SceneError: a polygon has no vertex, a non-finite coordinate or a negative radius.
        """
        verts: list[FloatArray] = []
        radii: list[float] = []
        for k, (V, r) in enumerate(polygons):
            v = np.asarray(V, dtype=float).reshape(-1, 2)
            if v.shape[0] == 0 or not np.all(np.isfinite(v)):
                raise SceneError(f"obstacles[{k}]", "a rounded polygon needs at least one finite vertex")
            if not (np.isfinite(r) and r >= 0.0):
                raise SceneError(f"obstacles[{k}]", f"rounding radius must be finite and >= 0, got {r}")
            if v.shape[0] >= 3:
                area2 = float(np.sum(v[:, 0] * np.roll(v[:, 1], -1) - np.roll(v[:, 0], -1) * v[:, 1]))
                if area2 < 0.0:
                    v = v[::-1].copy()  # the SAT edge test needs outward normals: counter-clockwise
            verts.append(v)
            radii.append(float(r))
        M = max((v.shape[0] for v in verts), default=1)
        V = np.zeros((len(verts), M, 2))
        E = np.zeros((len(verts), M, 2))
        for k, v in enumerate(verts):
            m = v.shape[0]
            V[k, :m] = v
            V[k, m:] = v[-1]
            E[k, :m] = np.roll(v, -1, axis=0) - v  # the last real edge closes the polygon; padding edges are 0
        centres = np.array([0.5 * (v.min(axis=0) + v.max(axis=0)) for v in verts]).reshape(-1, 2)
        reach = np.array(
            [float(np.max(np.linalg.norm(v - c, axis=1))) + r for v, c, r in zip(verts, centres, radii, strict=True)]
        )
        return cls(V, E, np.array(radii), centres, reach)

    @classmethod
    def from_obstacles(cls, obstacles: Sequence[Obstacle]) -> RoundedPolygons:
        """From scene obstacles (their :meth:`rounded_polygon`), in the same order."""
        return cls.from_arrays([o.rounded_polygon() for o in obstacles])

    def subset(self, keep: Sequence[int] | NDArray[np.integer]) -> RoundedPolygons:
        """The polygons ``keep`` (indices into this set), renumbered ``0 … len(keep)-1`` in that order."""
        idx = np.asarray(keep, dtype=np.intp)
        return RoundedPolygons(self.vertices[idx], self.edges[idx], self.radii[idx], self.centres[idx], self.reach[idx])


def rect_corners(poses: ArrayLike, half_extents: tuple[float, float]) -> FloatArray:
    """Corners ``(N, 4, 2)`` [m], counter-clockwise, of rectangles of half extents ``(a, b)`` at ``poses`` (N×3).

    Corner ``j`` of the local ``(±a, ±b)`` is ``R(θ) (u_j, v_j) + (x, y)``.
    """
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    a, b = half_extents
    u = np.array([a, -a, -a, a])
    v = np.array([b, b, -b, -b])
    c, s = np.cos(P[:, 2])[:, None], np.sin(P[:, 2])[:, None]
    return np.stack([P[:, 0:1] + c * u - s * v, P[:, 1:2] + s * u + c * v], axis=-1)


def _box_polygon(a: float, b: float, qx: FloatArray, qy: FloatArray, ex: FloatArray, ey: FloatArray) -> FloatArray:
    """Squared distance (0 on overlap) of the box ``[-a, a] × [-b, b]`` and convex polygons in its frame.

    ``qx, qy`` ``(..., m)``: the polygons' vertices in the box frame, counter-clockwise; ``ex, ey``:
    their edges ``q_{i+1} - q_i``. SAT axes: the box axes (the polygon's x or y range misses
    ``[-a, a]`` or ``[-b, b]``) and the outward edge normals ``n_i = (e_y, -e_x)``, which separate
    when ``-n_i·q_i - (a |n_x| + b |n_y|) > 0`` (the box's lowest projection lies beyond the edge).
    Distance when apart: the least of the vertices' point-to-box distances
    ``|max(|q| - (a, b), 0)|`` and the box corners' distances to the edges.
    """
    sep = (
        (qx.min(axis=-1) > a)
        | (qx.max(axis=-1) < -a)
        | (qy.min(axis=-1) > b)
        | (qy.max(axis=-1) < -b)
        | ((ex * qy - ey * qx - a * np.abs(ey) - b * np.abs(ex)) > 0.0).any(axis=-1)
    )
    dx = np.maximum(np.abs(qx) - a, 0.0)
    dy = np.maximum(np.abs(qy) - b, 0.0)
    d2 = (dx * dx + dy * dy).min(axis=-1)
    ee = ex * ex + ey * ey
    inv = (1.0 / np.where(ee > 0.0, ee, 1.0))[..., None]
    cx = np.array([a, -a, -a, a])
    cy = np.array([b, b, -b, -b])
    wx, wy = cx - qx[..., None], cy - qy[..., None]  # (..., m, 4): corner minus edge start
    exx, eyy = ex[..., None], ey[..., None]
    t = np.clip((wx * exx + wy * eyy) * inv, 0.0, 1.0)
    rx, ry = wx - t * exx, wy - t * eyy
    d2 = np.minimum(d2, (rx * rx + ry * ry).min(axis=(-2, -1)))
    return np.where(sep, d2, 0.0)


def _in_frames(P: FloatArray, V: FloatArray, E: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Vertices ``V`` and edges ``E`` ``(..., m, 2)`` in the frames of poses ``P`` ``(..., 3)``.

    ``R(-θ) (v - c)`` and ``R(-θ) e``.
    """
    c, s = np.cos(P[..., 2])[..., None], np.sin(P[..., 2])[..., None]
    wx, wy = V[..., 0] - P[..., 0:1], V[..., 1] - P[..., 1:2]
    return c * wx + s * wy, -s * wx + c * wy, c * E[..., 0] + s * E[..., 1], -s * E[..., 0] + c * E[..., 1]


def rect_polygon_distances(
    poses: ArrayLike, half_extents: tuple[float, float], polygons: RoundedPolygons
) -> FloatArray:
    """Exact distances ``(N, K)`` [m] of ``N`` rectangles at ``poses`` to ``K`` rounded polygons.

    ``D[i, k] = d(rect_i, conv V_k) - r_k`` (module docstring): the value shapely gives for
    ``distance(polygon, core) - r``; ``≤ 0`` means touching or overlapping.
    """
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    if polygons.count == 0:
        return np.zeros((P.shape[0], 0))
    qx, qy, ex, ey = _in_frames(P[:, None, :], polygons.vertices[None], polygons.edges[None])
    return np.sqrt(_box_polygon(half_extents[0], half_extents[1], qx, qy, ex, ey)) - polygons.radii[None, :]


def point_polygon_distances(points: ArrayLike, polygons: RoundedPolygons) -> FloatArray:
    """Exact distances ``(N,)`` [m] of points ``(N, 2)`` to rounded polygons paired with them (``polygons.count == N``).

    ``d(p_i, conv V_i) - r_i`` (``-r_i`` inside the core): the box of :func:`rect_polygon_distances` with
    zero extents, pair by pair.
    """
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    if p.shape[0] == 0:
        return np.zeros(0)
    P = np.column_stack([p, np.zeros(p.shape[0])])
    qx, qy, ex, ey = _in_frames(P, polygons.vertices, polygons.edges)
    return np.sqrt(_box_polygon(0.0, 0.0, qx, qy, ex, ey)) - polygons.radii


def points_clear(points: ArrayLike, polygons: RoundedPolygons, distance: float) -> NDArray[np.bool_]:
    """``(N,)``: whether every rounded polygon is at least ``distance`` [m] from point ``i`` (exact; pairs whose
    bounding circles are further apart are answered without the exact test)."""
    p = np.asarray(points, dtype=float).reshape(-1, 2)
    out = np.ones(p.shape[0], dtype=bool)
    if p.shape[0] == 0 or polygons.count == 0:
        return out
    gap = (
        np.hypot(p[:, None, 0] - polygons.centres[None, :, 0], p[:, None, 1] - polygons.centres[None, :, 1])
        - polygons.reach[None]
    )
    ii, jj = np.nonzero(gap < distance)
    if ii.size:
        d = point_polygon_distances(p[ii], polygons.subset(jj))
        out[ii[d < distance]] = False
    return out


def rect_polygon_overlaps(
    poses: ArrayLike, half_extents: tuple[float, float], polygons: RoundedPolygons, margin: float = 0.0
) -> NDArray[np.bool_]:
    """``(N, K)``: whether rectangle ``i`` comes closer than ``margin`` [m] to rounded polygon ``k``.

    ``D[i, k] < margin`` with ``D`` from :func:`rect_polygon_distances` (``D <= 0``, touching, for
    ``margin = 0``). Pairs whose bounding circles are further apart than ``margin`` are answered
    without the exact test.
    """
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    a, b = half_extents
    out = np.zeros((P.shape[0], polygons.count), dtype=bool)
    if P.shape[0] == 0 or polygons.count == 0:
        return out
    gap = (
        np.hypot(P[:, None, 0] - polygons.centres[None, :, 0], P[:, None, 1] - polygons.centres[None, :, 1])
        - polygons.reach[None]
        - math.hypot(a, b)
    )
    ii, jj = np.nonzero(gap <= margin)
    if ii.size == 0:
        return out
    qx, qy, ex, ey = _in_frames(P[ii], polygons.vertices[jj], polygons.edges[jj])
    dist = np.sqrt(_box_polygon(a, b, qx, qy, ex, ey)) - polygons.radii[jj]
    out[ii, jj] = dist < margin if margin > 0.0 else dist <= 0.0
    return out


def rect_rect_distances(poses_a: ArrayLike, poses_b: ArrayLike, half_extents: tuple[float, float]) -> FloatArray:
    """Exact distances [m] of pairs of equal rectangles at ``poses_a`` and ``poses_b`` (both N×3, or one 1×3).

    0 when they touch or overlap (the value of shapely's ``distance``).
    """
    Pa = np.asarray(poses_a, dtype=float).reshape(-1, 3)
    Pb = np.asarray(poses_b, dtype=float).reshape(-1, 3)
    Pa, Pb = np.broadcast_arrays(Pa, Pb)
    # B's corners and edges directly in A's frame: pose of B relative to A, then its local corners
    c, s = np.cos(Pa[:, 2]), np.sin(Pa[:, 2])
    dx, dy = Pb[:, 0] - Pa[:, 0], Pb[:, 1] - Pa[:, 1]
    rx, ry, rt = c * dx + s * dy, -s * dx + c * dy, Pb[:, 2] - Pa[:, 2]
    a, b = half_extents
    u = np.array([a, -a, -a, a])
    v = np.array([b, b, -b, -b])
    cr, sr = np.cos(rt)[:, None], np.sin(rt)[:, None]
    qx, qy = rx[:, None] + cr * u - sr * v, ry[:, None] + sr * u + cr * v
    ex, ey = np.roll(qx, -1, axis=1) - qx, np.roll(qy, -1, axis=1) - qy
    return np.sqrt(_box_polygon(a, b, qx, qy, ex, ey))


def rect_halfplane_clearance(
    poses: ArrayLike, half_extents: tuple[float, float], point: ArrayLike, normal: ArrayLike
) -> FloatArray:
    """Clearance ``(N,)`` [m] of rectangles on the side of the line through ``point`` that ``normal`` points to.

    ``n·(c - p) - (a |n·u| + b |n·v|)`` with ``u, v`` the rectangle axes and ``n`` normalised:
    the signed distance of the rectangle's nearest corner to the line (positive when the whole
    rectangle lies on the ``n`` side).
    """
    P = np.asarray(poses, dtype=float).reshape(-1, 3)
    n = np.asarray(normal, dtype=float)
    n = n / np.linalg.norm(n)
    p = np.asarray(point, dtype=float)
    a, b = half_extents
    c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
    support = a * np.abs(n[0] * c + n[1] * s) + b * np.abs(-n[0] * s + n[1] * c)
    return (P[:, :2] - p) @ n - support
