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

import casadi as ca

Sym = ca.SX | ca.MX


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
            gaps.append(
                nx * (x - vertices[i][0]) + ny * (y - vertices[i][1])
                - rect_support(nx, ny, c, s, a, b, eps)
            )
    for wx, wy, h in ((c, s, a), (-c, -s, a), (-s, c, b), (s, -c, b)):
        proj = [wx * (vx - x) + wy * (vy - y) for vx, vy in vertices]
        gaps.append(smooth_min_lower(proj, k) - h)
    return smooth_max_lower(gaps, k) - radius


def rect_corners(pose: Sym, half_extents: tuple[float, float]) -> list[tuple[Sym, Sym]]:
    """Corners of a rectangle at ``pose``, counter-clockwise, as symbolic ``(x, y)`` pairs."""
    x, y, th = pose[0], pose[1], pose[2]
    c, s = ca.cos(th), ca.sin(th)
    a, b = half_extents
    return [(x + c * px - s * py, y + s * px + c * py)
            for px, py in ((a, b), (-a, b), (-a, -b), (a, -b))]


def rect_rect_separation(
    pose_a: Sym, pose_b: Sym, half_extents: tuple[float, float], k: float, eps: float = 1e-4
) -> Sym:
    """Conservative separation [m] of two equal rectangles (two footprints).

    The second rectangle is treated as a 4-vertex polygon in
    :func:`rect_polygon_separation`, so the SAT axes are the edge normals of both.
    """
    return rect_polygon_separation(pose_a, half_extents, rect_corners(pose_b, half_extents), 0.0, k, eps)


def half_plane_clearance(
    pose: Sym, half_extents: tuple[float, float], point: tuple[Sym, Sym], normal: tuple[Sym, Sym],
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
    pose_prev: Sym, pose_next: Sym, half_extents: tuple[float, float], side: float, k: float,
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
        gaps.append(nx * dx + ny * dy - rect_support(nx, ny, c1, s1, a, b, eps)
                    - rect_support(nx, ny, c2, s2, a, b, eps))
    return smooth_max_lower(gaps, k)


PAD_DROP = 10.0
"""[m] A padded candidate of an obstacle slot is moved this far below the real ones, so that the
maximum ``m`` of :func:`weighted_smooth_max_lower` is always a real candidate's."""


def weighted_smooth_max_lower(values: Sym, weights: Sym, k: float) -> Sym:
    """Lower bound of ``max_i v_i`` over the candidates of positive weight:

        smax_w(v) = m + (1/k) log Σ_i w_i exp(k (v_i - m)) - (1/k) log Σ_i w_i,   m = max_i v_i

    ``w_i = 0`` removes candidate ``i`` (a padded slot); with every weight 1 it is
    :func:`smooth_max_lower`. Since ``v_i ≤ m``, the log-sum is at most ``log Σ w_i``:
    ``smax_w ≤ m``. (``m`` is taken over all candidates, so a zero-weight candidate must
    not exceed the weighted ones by more than a few ``1/k``; padded candidates are made
    small by construction.)
    """
    m = ca.mmax(values)
    return m + ca.log(ca.sum1(weights * ca.exp(k * (values - m)))) / k - ca.log(ca.sum1(weights)) / k


def weighted_smooth_min_lower(values: Sym, weights: Sym, k: float) -> Sym:
    """Lower bound of ``min_j v_j`` when every distinct value's copies weigh 1 in total:

        smin_w(v) = m - (1/k) log Σ_j w_j exp(-k (v_j - m)),   m = min_j v_j

    The minimiser's copies contribute at least ``Σ w_j exp(0) = 1``, so the log-sum is
    ``≥ 0`` and ``smin_w ≤ m``. A vertex repeated ``r`` times with weight ``1/r`` each
    gives exactly :func:`smooth_min_lower` of the distinct vertices.
    """
    m = ca.mmin(values)
    return m - ca.log(ca.sum1(weights * ca.exp(-k * (values - m)))) / k


def rect_slot_separation(
    pose: Sym, half_extents: tuple[Sym, Sym] | tuple[float, float], slot: Sym, n_vertices: int, k: float,
    eps: float = 1e-4, edge_eps: float = 1e-9,
) -> Sym:
    """Conservative separation [m] of a rectangle and an obstacle *slot*: a rounded convex
    polygon of at most ``M = n_vertices`` vertices, all of it parameters.

    ``slot = (v_1 … v_M (2M), r, e_1 … e_M, w_1 … w_M)`` (``4M + 1`` values): vertices
    counter-clockwise, rounding radius ``r`` [m], edge weights ``e_i`` (1 for a real edge
    ``v_i → v_{i+1}``, 0 for a padded one) and vertex weights ``w_j`` (a distinct vertex
    repeated ``r`` times weighs ``1/r`` per copy). A circle is its centre repeated, a bar
    capsule its two ends, a polygon of fewer vertices its last vertex repeated. The gaps
    are those of :func:`rect_polygon_separation` — edge normals ``n_e`` with
    ``s_e = n_e·(c - v_e) - h_rect(n_e)``, rectangle half-axes ``w`` with
    ``s_w = smin_j(w·(v_j - c)) - h_w`` — combined with the weighted bounds
    :func:`weighted_smooth_max_lower` and :func:`weighted_smooth_min_lower`, so a slot
    gives the same value as the polygon it holds (up to the regularised edge length
    ``sqrt(|e|² + edge_eps²)``, which only shortens the normals: still a lower bound).
    """
    M = n_vertices
    x, y, th = pose[0], pose[1], pose[2]
    c, s = ca.cos(th), ca.sin(th)
    a, b = half_extents
    vx = [slot[2 * i] for i in range(M)]
    vy = [slot[2 * i + 1] for i in range(M)]
    radius = slot[2 * M]
    e_w = slot[2 * M + 1: 3 * M + 1]
    v_w = slot[3 * M + 1: 4 * M + 1]
    gaps: list[Sym] = []
    for i in range(M):
        j = (i + 1) % M
        ex, ey = vx[j] - vx[i], vy[j] - vy[i]
        norm = ca.sqrt(ex * ex + ey * ey + edge_eps * edge_eps)
        nx, ny = ey / norm, -ex / norm  # outward normal of a CCW edge (0 for a padded one)
        gap = nx * (x - vx[i]) + ny * (y - vy[i]) - rect_support(nx, ny, c, s, a, b, eps)
        gaps.append(gap - PAD_DROP * (1.0 - e_w[i]))  # a padded edge drops far below the real gaps
    weights: list[Sym] = [e_w[i] for i in range(M)]
    for wx, wy, h in ((c, s, a), (-c, -s, a), (-s, c, b), (s, -c, b)):
        proj = ca.vertcat(*[wx * (vx[j] - x) + wy * (vy[j] - y) for j in range(M)])
        gaps.append(weighted_smooth_min_lower(proj, v_w, k) - h)
        weights.append(1.0)
    return weighted_smooth_max_lower(ca.vertcat(*gaps), ca.vertcat(*weights), k) - radius
