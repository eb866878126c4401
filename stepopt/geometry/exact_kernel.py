"""Exact distances of sole rectangles to obstacle slots and to each other, as CasADi expressions.

Not the NLP's smooth bounds: these are the true Euclidean distances, with ``fmin``/``fmax``
and branches, compiled with the NLP's functions so that the verification of a plan costs
microseconds. For two convex shapes ``A`` (the sole rectangle) and ``B`` (a rounded convex
polygon ``(V, r)``):

- overlap: the separating-axis gap ``s = max_a s_a`` over the edge normals of both shapes is
  ``≤ 0`` exactly when they touch or overlap; the distance is then ``min(s, 0) - r ≤ -r``;
- apart (``s > 0``): the distance between the cores is the smallest distance from a vertex
  of one to an edge segment of the other, and the rounded one is ``d - r``.

Padded slot vertices (a circle's centre repeated, a polygon's last vertex) add only copies of
real vertices and zero-length segments, so the minimum is unchanged. A randomized test keeps
these in agreement with shapely (:mod:`stepopt.geometry.exact`).
"""

from __future__ import annotations

from typing import Any, TypeAlias

import casadi as ca

Sym: TypeAlias = Any
"""A CasADi SX expression."""


def _point_segment(px: Sym, py: Sym, ax: Sym, ay: Sym, bx: Sym, by: Sym) -> Sym:
    """Distance [m] from ``p`` to the segment ``[a, b]`` (a point when ``a = b``)."""
    ex, ey = bx - ax, by - ay
    L2 = ex * ex + ey * ey
    t = ca.fmin(1.0, ca.fmax(0.0, ((px - ax) * ex + (py - ay) * ey) / ca.fmax(L2, 1e-300)))
    dx, dy = px - (ax + t * ex), py - (ay + t * ey)
    return ca.sqrt(dx * dx + dy * dy)


def _rect_corners(pose: Sym, a: Sym | float, b: Sym | float) -> list[tuple[Sym, Sym]]:
    c, s = ca.cos(pose[2]), ca.sin(pose[2])
    return [(pose[0] + c * u - s * v, pose[1] + s * u + c * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))]


def _polygons_distance(
    P: list[tuple[Sym, Sym]], p_edges: list[Sym], Q: list[tuple[Sym, Sym]], q_edges: list[Sym]
) -> Sym:
    """Exact distance between convex polygons ``P`` and ``Q`` (vertices ccw; ``*_edges[i]`` 1 for a real
    edge ``v_i → v_{i+1}``, 0 for a padded one): ``min(s, 0)`` when they overlap (``s ≤ 0`` their largest
    separating-axis gap), else the smallest vertex–segment distance."""
    gaps: list[Sym] = []
    for A, ea, B in ((P, p_edges, Q), (Q, q_edges, P)):
        m = len(A)
        for i in range(m):
            ax, ay = A[i]
            bx, by = A[(i + 1) % m]
            ex, ey = bx - ax, by - ay
            L = ca.sqrt(ex * ex + ey * ey)
            nx, ny = ey / ca.fmax(L, 1e-300), -ex / ca.fmax(L, 1e-300)
            gap = ca.mmin(ca.vertcat(*[nx * (vx - ax) + ny * (vy - ay) for vx, vy in B]))
            gaps.append(ca.if_else(ea[i] > 0.5, gap, -1e9))
    s = ca.mmax(ca.vertcat(*gaps))
    dists: list[Sym] = []
    for A, B in ((P, Q), (Q, P)):
        mb = len(B)
        for vx, vy in A:
            for j in range(mb):
                ax, ay = B[j]
                bx, by = B[(j + 1) % mb]
                dists.append(_point_segment(vx, vy, ax, ay, bx, by))
    d = ca.mmin(ca.vertcat(*dists))
    return ca.if_else(s > 0.0, d, ca.fmin(s, 0.0))


def rect_slot_distance(pose: Sym, half_extents: tuple[Sym | float, Sym | float], slot: Sym, M: int) -> Sym:
    """Exact distance [m] of the sole rectangle at ``pose`` to an obstacle slot (``4M+1`` values,
    :func:`~stepopt.nlp.slots.slot_values`); negative inside a rounded obstacle."""
    R = _rect_corners(pose, *half_extents)
    Q = [(slot[2 * i], slot[2 * i + 1]) for i in range(M)]
    radius = slot[2 * M]
    q_edges = [slot[2 * M + 1 + i] for i in range(M)]
    if M == 1:
        q_edges = [ca.SX(0.0)]
    return _polygons_distance(R, [ca.SX(1.0)] * 4, Q, q_edges) - radius


def rect_rect_distance(pose_a: Sym, pose_b: Sym, half_extents: tuple[Sym | float, Sym | float]) -> Sym:
    """Exact distance [m] between two sole rectangles (0 when they touch or overlap, ``min(s, 0)`` inside)."""
    one = [ca.SX(1.0)] * 4
    return _polygons_distance(_rect_corners(pose_a, *half_extents), one, _rect_corners(pose_b, *half_extents), one)
