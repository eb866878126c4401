"""Smooth, conservative separations for the NLP (CasADi symbolic).

The exact separation between a footprint rectangle and a convex shape is the
separating-axis (SAT) gap ``max_a s_a`` over candidate axes ``a`` (the edge
normals of both shapes), a lower bound of their Euclidean distance and equal to
it whenever the closest features are an edge and a point facing it. The maximum
and the minima inside it are not smooth, so we use log-sum-exp bounds that are
never larger than the true value:

    smax_k(s) = m + (1/k) log Σ exp(k (s_i - m)) - (log N)/k  ≤  max_i s_i,   m = max_i s_i
    smin_k(s) = m - (1/k) log Σ exp(-k (s_i - m))             ≤  min_i s_i,   m = min_i s_i

and ``|x|_ε = sqrt(x² + ε²)`` (≥ |x|) inside support functions, ``|x|⁻_ε =
sqrt(x² + ε²) - ε`` (≤ |x|) where a lower bound is needed. A constraint
``sep(...) ≥ margin`` therefore implies the exact distance is ``≥ margin``;
the price is a conservatism of at most ``(log N + log M)/k`` [m].
"""

from __future__ import annotations

import math
from typing import Any, TypeAlias

import casadi as ca

Sym: TypeAlias = Any
"""A CasADi SX or MX expression (CasADi is untyped to mypy: its stubs reject SX/MX unions)."""


def smooth_max_lower(values: list[Sym], k: float) -> Sym:
    """Lower bound of ``max(values)``: ``m + (1/k) log Σ exp(k (v_i - m)) - log(N)/k``."""
    if len(values) == 1:
        return values[0]
    v = ca.vertcat(*values)
    m = ca.mmax(v)
    return m + ca.log(ca.sum1(ca.exp(k * (v - m)))) / k - math.log(len(values)) / k


def smooth_min_lower(values: list[Sym], k: float) -> Sym:
    """Lower bound of ``min(values)``: ``m - (1/k) log Σ exp(-k (v_i - m))``."""
    if len(values) == 1:
        return values[0]
    v = ca.vertcat(*values)
    m = ca.mmin(v)
    return m - ca.log(ca.sum1(ca.exp(-k * (v - m)))) / k


def abs_upper(x: Sym, eps: float) -> Sym:
    """Smooth upper bound of ``|x|``: ``sqrt(x² + ε²)``."""
    return ca.sqrt(x * x + eps * eps)


def rect_support(nx: Sym, ny: Sym, c: Sym, s: Sym, a: float, b: float, eps: float) -> Sym:
    """Upper bound of the support half-width of a rectangle along unit direction ``n``.

    ``h(n) = a |n·u| + b |n·v|`` with ``u = (cos θ, sin θ)``, ``v = (-sin θ, cos θ)``
    the rectangle axes (``c = cos θ``, ``s = sin θ``) and half extents ``a, b`` [m].
    """
    return a * abs_upper(nx * c + ny * s, eps) + b * abs_upper(-nx * s + ny * c, eps)


def rect_polygon_separation(
    pose: Sym,
    half_extents: tuple[float, float],
    vertices: list[tuple[Sym, Sym]],
    radius: Sym | float,
    k: float,
    eps: float = 1e-4,
) -> Sym:
    """Conservative separation [m] of a rectangle and a rounded convex polygon.

    The rectangle is centred at ``pose = (x, y, θ)`` with half extents ``(a, b)``;
    the polygon has ``vertices`` (counter-clockwise; 1 = point, 2 = segment) and is
    inflated by ``radius``. Candidate axes (SAT) and their gaps:

    - outward normal ``n_e`` of polygon edge ``e`` from vertex ``v_e``:
      ``s_e = n_e·(c - v_e) - h_rect(n_e)`` (h from :func:`rect_support`);
    - rectangle half-axes ``w ∈ {±u, ±v}`` with half extent ``h_w``:
      ``s_w = smin_j(w·(v_j - c)) - h_w``;

    and the result is ``smax_k(s) - radius ≤ exact distance``.
    """
    x, y, th = pose[0], pose[1], pose[2]
    c, s = ca.cos(th), ca.sin(th)
    a, b = half_extents
    gaps: list[Sym] = []
    m = len(vertices)
    if m >= 2:
        edges = [(0, 1), (1, 0)] if m == 2 else [(i, (i + 1) % m) for i in range(m)]
        for i, j in edges:
            ex, ey = vertices[j][0] - vertices[i][0], vertices[j][1] - vertices[i][1]
            norm = ca.sqrt(ex * ex + ey * ey)
            nx, ny = ey / norm, -ex / norm  # outward normal of a CCW edge
            gaps.append(nx * (x - vertices[i][0]) + ny * (y - vertices[i][1]) - rect_support(nx, ny, c, s, a, b, eps))
    for wx, wy, h in ((c, s, a), (-c, -s, a), (-s, c, b), (s, -c, b)):
        proj = [wx * (vx - x) + wy * (vy - y) for vx, vy in vertices]
        gaps.append(smooth_min_lower(proj, k) - h)
    return smooth_max_lower(gaps, k) - radius


def rect_corners(pose: Sym, half_extents: tuple[float, float]) -> list[tuple[Sym, Sym]]:
    """Corners of a rectangle at ``pose``, counter-clockwise, as symbolic ``(x, y)`` pairs."""
    x, y, th = pose[0], pose[1], pose[2]
    c, s = ca.cos(th), ca.sin(th)
    a, b = half_extents
    return [(x + c * px - s * py, y + s * px + c * py) for px, py in ((a, b), (-a, b), (-a, -b), (a, -b))]


def rect_rect_separation(
    pose_a: Sym, pose_b: Sym, half_extents: tuple[float, float], k: float, eps: float = 1e-4
) -> Sym:
    """Conservative separation [m] of two equal rectangles (two footprints).

    The second rectangle is treated as a 4-vertex polygon in
    :func:`rect_polygon_separation`, so the SAT axes are the edge normals of both.
    """
    return rect_polygon_separation(pose_a, half_extents, rect_corners(pose_b, half_extents), 0.0, k, eps)


def half_plane_clearance(
    pose: Sym,
    half_extents: tuple[float, float],
    point: tuple[Sym, Sym],
    normal: tuple[Sym, Sym],
    eps: float = 1e-4,
) -> Sym:
    """Conservative clearance [m] of a rectangle on the positive side of a line.

    ``n·(c - p) - h_rect(n)`` with ``n`` the unit normal of the line through ``p``:
    positive when the whole rectangle lies on the side ``n`` points to.
    """
    x, y, th = pose[0], pose[1], pose[2]
    c, s = ca.cos(th), ca.sin(th)
    a, b = half_extents
    nx, ny = normal
    return nx * (x - point[0]) + ny * (y - point[1]) - rect_support(nx, ny, c, s, a, b, eps)


def consecutive_feet_separation(
    pose_prev: Sym,
    pose_next: Sym,
    half_extents: tuple[float, float],
    side: float,
    k: float,
    eps: float = 1e-4,
) -> Sym:
    """Conservative separation [m] of two consecutive footprints, lateral SAT axes only.

    The next foot lands on side ``side`` (+1 left, -1 right) of the previous one
    (the step bounds keep it there), so the separating axes that matter are the
    lateral axes of the two soles, ``n_1 = side·v_prev`` and ``n_2 = side·v_next``:

        s_j = n_j·(c_next - c_prev) - h_prev(n_j) - h_next(n_j),   sep = smax_k(s_1, s_2)

    A subset of the SAT axes still proves separation, so this is a lower bound of
    the exact distance, about ten times cheaper than :func:`rect_rect_separation`.
    """
    a, b = half_extents
    c1, s1 = ca.cos(pose_prev[2]), ca.sin(pose_prev[2])
    c2, s2 = ca.cos(pose_next[2]), ca.sin(pose_next[2])
    dx, dy = pose_next[0] - pose_prev[0], pose_next[1] - pose_prev[1]
    gaps = []
    for nx, ny in ((-side * s1, side * c1), (-side * s2, side * c2)):
        gaps.append(
            nx * dx + ny * dy - rect_support(nx, ny, c1, s1, a, b, eps) - rect_support(nx, ny, c2, s2, a, b, eps)
        )
    return smooth_max_lower(gaps, k)


def weighted_smooth_max_lower(values: Sym, weights: Sym, k: float) -> Sym:
    """Lower bound of ``max_i v_i`` over weighted candidates:

        smax_w(v) = m + (1/k) log Σ_i w_i exp(k (v_i - m)) - (1/k) log Σ_i w_i,   m = max_i v_i

    Since ``v_i ≤ m``, the log-sum is at most ``log Σ w_i``: ``smax_w ≤ m``. With every weight 1 it is
    :func:`smooth_max_lower`; copies of a candidate whose weights sum to 1 cost no conservatism.
    """
    m = ca.mmax(values)
    return m + ca.log(ca.sum1(weights * ca.exp(k * (values - m)))) / k - ca.log(ca.sum1(weights)) / k


def weighted_smooth_min_lower(values: Sym, weights: Sym, k: float) -> Sym:
    """Lower bound of ``min_j v_j`` when every distinct value's copies weigh 1 in total:

        smin_w(v) = m - (1/k) log Σ_j w_j exp(-k (v_j - m)),   m = min_j v_j

    The minimiser's copies contribute at least ``Σ w_j exp(0) = 1``, so the log-sum is ``≥ 0``
    and ``smin_w ≤ m``.
    """
    m = ca.mmin(values)
    return m - ca.log(ca.sum1(weights * ca.exp(-k * (values - m)))) / k


def slot_size(M: int) -> int:
    """Parameters of one obstacle slot of ``M`` vertices: ``8M + 1``."""
    return 8 * M + 1


def rect_slot_separation(
    pose: Sym, half_extents: tuple[Sym | float, Sym | float], slot: Sym, M: int, k: float, eps: float = 1e-4
) -> Sym:
    """Conservative separation [m] of the sole rectangle at ``pose`` from an *obstacle slot*: a
    rounded convex polygon of at most ``M`` vertices, all of it parameters
    (:func:`stepopt.nlp.slots.slot_values`).

    ``slot = [v (2M), β (M), n (2M), a (2M), α (M), r]``: vertices ``v_j`` with weights ``β_j``
    (a vertex repeated ``c`` times weighs ``1/c`` per copy), supporting axes ``(n_e, a_e)`` (unit
    outward normal, anchor point on the supporting line) with weights ``α_e``, the rounding radius
    ``r``. Gaps (the separating-axis theorem, as in :func:`rect_polygon_separation`):

        s_e = n_e·(c - a_e) - h_rect(n_e)                     (the obstacle's axes)
        s_w = smin_β(w·(v_j - c)) - h_w,  w ∈ {±u, ±v}         (the sole's axes)
        sep = smax_α(s) - r ≤ exact distance

    with the weighted bounds :func:`weighted_smooth_min_lower` and
    :func:`weighted_smooth_max_lower`: padding a circle, a capsule or a triangle to ``M`` vertices
    costs no conservatism.
    """
    x, y, th = pose[0], pose[1], pose[2]
    c, s = ca.cos(th), ca.sin(th)
    a, b = half_extents
    V = [(slot[2 * j], slot[2 * j + 1]) for j in range(M)]
    beta = slot[2 * M : 3 * M]
    o = 3 * M
    N = [(slot[o + 2 * e], slot[o + 2 * e + 1]) for e in range(M)]
    o += 2 * M
    A = [(slot[o + 2 * e], slot[o + 2 * e + 1]) for e in range(M)]
    o += 2 * M
    alpha = slot[o : o + M]
    r = slot[o + M]
    gaps: list[Sym] = [
        nx * (x - ax) + ny * (y - ay) - rect_support(nx, ny, c, s, a, b, eps)
        for (nx, ny), (ax, ay) in zip(N, A, strict=True)
    ]
    for wx, wy, h in ((c, s, a), (-c, -s, a), (-s, c, b), (s, -c, b)):
        proj = ca.vertcat(*[wx * (vx - x) + wy * (vy - y) for vx, vy in V])
        gaps.append(weighted_smooth_min_lower(proj, beta, k) - h)
    weights = ca.vertcat(alpha, ca.DM.ones(4))
    return weighted_smooth_max_lower(ca.vertcat(*gaps), weights, k) - r
