"""The parametric footstep NLP, built once per problem structure.

Decision variables: ``q = (q_1, …, q_n)``, the relative parameters of the
virtual links (3 per step), and, lifted, the world poses ``p_i`` of the
footprints tied to them by the chain ``p_i = p_{i-1} ⊕ q_i`` (equality
constraints): the same problem as the pure chain, but every other constraint
touches one or two footprints, so derivatives stay sparse and cheap. Parameters ``P``: support-foot start pose, goal,
obstacle geometry, crossing-bar lines and sides, pinned targets — so a moving
goal or obstacle only changes ``P`` and the same solver is re-run warm.

    min_q   w_xy ‖m(q) - g_xy‖² + w_θ (θ_m(q) - g_θ)² + w_reg Σ_i ‖q_i - q̄_i‖² + w_fin ‖q_n - q̄_n‖²
    s.t.    q_min,i ≤ q_i ≤ q_max,i                           (reachability, eq. 7)
            sep(F_i, F_j) ≥ margin_feet                       (self-collision, eq. 8)
            sep(F_i, O_k) ≥ margin_obstacle                   (holes, boxes, free bars, eq. 9)
            σ_ik (n_k·(c_i - a_k)) - h_i(n_k) - ρ_k ≥ margin_bar   (side of a crossed bar)
            dx_i/dx_max + (σ_i dy_i - w_nom)/(w_max - w_nom) ≤ 1  (coupled reach, linear)
            dx_i/dx_max + |dθ_i|/dθ_out ≤ c_turn                 (turning shortens the stride)
            p_i(q) = T_k ⊕ r_i                                (Algorithm 1: steps pinned to a bar)

``sep`` are the conservative smooth separations of :mod:`stepopt.geometry.smooth`,
so every constraint implies the exact one.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import lru_cache

import casadi as ca
import numpy as np

from stepopt.footsteps.chain import chain_poses_sym
from stepopt.footsteps.step import Side, other_side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.smooth import (
    consecutive_feet_separation,
    half_plane_clearance,
    rect_polygon_separation,
    rect_rect_separation,
)
from stepopt.planner.config import PlannerConfig


@dataclass(frozen=True)
class NlpLayout:
    """What fixes the structure of the NLP (a new layout builds a new solver).

    Attributes:
        n: Number of steps.
        first: Foot that moves first.
        polygons: Vertex count of every obstacle kept at a distance (1 circle, 2 bar, m polygon).
        n_bars: Number of bars the plan crosses (side constraints on every step).
        pinned: Indices (0-based) of steps pinned to a bar (Algorithm 1), one bar index each.
        long_steps: Indices of the steps that stride over a bar (longer reach ``dx_max_crossing``).
    """

    n: int
    first: Side
    polygons: tuple[int, ...] = ()
    n_bars: int = 0
    pinned: tuple[tuple[int, int], ...] = ()
    long_steps: tuple[int, ...] = ()

    def sides(self) -> list[Side]:
        """Side of each step ``1 … n``."""
        out, s = [], self.first
        for _ in range(self.n):
            out.append(s)
            s = other_side(s)
        return out

    @property
    def n_params(self) -> int:
        return 6 + sum(2 * m + 1 for m in self.polygons) + self.n_bars * (5 + self.n) + 3 * len(self.pinned)


@dataclass
class FootstepNlp:
    """Symbolic NLP of one layout: ``x``, ``p``, ``f``, ``g`` and the constraint bounds."""

    layout: NlpLayout
    x: ca.SX
    p: ca.SX
    f: ca.SX
    g: ca.SX
    lbg: np.ndarray
    ubg: np.ndarray
    cost: ca.Function  # (x, P) -> f

    @property
    def n_steps(self) -> int:
        return self.layout.n

    def split(self, x: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Split a primal vector into ``q`` (n×3 relative) and world poses (n×3)."""
        x = np.asarray(x, dtype=float).reshape(-1)
        n = self.layout.n
        return x[: 3 * n].reshape(n, 3), x[3 * n:].reshape(n, 3)

    def as_dict(self) -> dict:
        return {"x": self.x, "p": self.p, "f": self.f, "g": self.g}


def pack_parameters(
    layout: NlpLayout,
    p0: np.ndarray,
    goal: np.ndarray,
    polygons: list[tuple[np.ndarray, float]],
    bars: list[tuple[np.ndarray, np.ndarray, float, np.ndarray]],
    pin_targets: list[np.ndarray],
) -> np.ndarray:
    """Flatten the numeric parameters in the order :func:`build_nlp` reads them.

    Args:
        p0: Start pose of the support foot ``(x, y, θ)``.
        goal: Goal stance ``(x, y, θ)`` with θ unwrapped near the plan's heading.
        polygons: ``(vertices m×2, radius)`` per kept-away obstacle.
        bars: ``(point a (2), unit normal n (2), radius ρ, sides σ (n))`` per crossed bar.
        pin_targets: World target pose per pinned step.
    """
    parts: list[np.ndarray] = [np.asarray(p0, float), np.asarray(goal, float)]
    for (verts, radius), m in zip(polygons, layout.polygons, strict=True):
        assert verts.shape == (m, 2)
        parts += [verts.reshape(-1), np.array([radius])]
    for a, nrm, rho, sides in bars:
        parts += [np.asarray(a, float), np.asarray(nrm, float), np.array([rho]), np.asarray(sides, float)]
    parts += [np.asarray(t, float) for t in pin_targets]
    out = np.concatenate(parts)
    assert out.size == layout.n_params
    return out


@lru_cache(maxsize=64)
def _polygon_separation_fn(m: int, half_extents: tuple[float, float], k: float) -> ca.Function:
    """``sep(pose (3), [v_1 … v_m, r] (2m+1)) ->`` :func:`rect_polygon_separation` as one SX function.

    Built once per vertex count and calling it on every step's symbols inlines the
    same expression (in C++), instead of rebuilding it in Python for every step.
    """
    pose, par = ca.SX.sym("pose", 3), ca.SX.sym("poly", 2 * m + 1)
    verts = [(par[2 * v], par[2 * v + 1]) for v in range(m)]
    return ca.Function(f"sep_poly{m}", [pose, par], [rect_polygon_separation(pose, half_extents, verts, par[2 * m], k)])


@lru_cache(maxsize=16)
def _consecutive_separation_fn(half_extents: tuple[float, float], side: float, k: float) -> ca.Function:
    """``sep(prev (3), next (3)) ->`` :func:`consecutive_feet_separation` as one SX function."""
    a, b = ca.SX.sym("prev", 3), ca.SX.sym("next", 3)
    return ca.Function("sep_feet", [a, b], [consecutive_feet_separation(a, b, half_extents, side, k)])


@lru_cache(maxsize=16)
def _rect_separation_fn(half_extents: tuple[float, float], k: float) -> ca.Function:
    """``sep(a (3), b (3)) ->`` :func:`rect_rect_separation` as one SX function."""
    a, b = ca.SX.sym("a", 3), ca.SX.sym("b", 3)
    return ca.Function("sep_rects", [a, b], [rect_rect_separation(a, b, half_extents, k)])


@lru_cache(maxsize=16)
def _half_plane_fn(half_extents: tuple[float, float]) -> ca.Function:
    """``clear(pose (3), point (2), normal (2)) ->`` :func:`half_plane_clearance` as one SX function."""
    pose, pt, nrm = ca.SX.sym("pose", 3), ca.SX.sym("a", 2), ca.SX.sym("n", 2)
    return ca.Function("bar_side", [pose, pt, nrm],
                       [half_plane_clearance(pose, half_extents, (pt[0], pt[1]), (nrm[0], nrm[1]))])


def build_nlp(layout: NlpLayout, foot: FootSize, config: PlannerConfig) -> FootstepNlp:
    """Build the symbolic NLP of ``layout`` (pure; the caller caches it)."""
    n = layout.n
    he = foot.half_extents
    k = config.smooth_k
    w = config.weights
    q = ca.SX.sym("q", 3 * n)
    pw = ca.SX.sym("p", 3 * n)  # lifted world poses of the footprints
    x = ca.vertcat(q, pw)
    P = ca.SX.sym("P", layout.n_params)
    p0, goal = P[0:3], P[3:6]
    off = 6
    poses = [pw[3 * i: 3 * i + 3] for i in range(n)]
    sides = layout.sides()

    g_list: list[ca.SX] = []
    lb: list[float] = []
    ub: list[float] = []

    # The chain (virtual links): p_i = p_{i-1} ⊕ q_i, lifted as equality constraints so that
    # every other constraint depends on one or two footprints only (sparse derivatives).
    for i in range(n):
        prev = p0 if i == 0 else poses[i - 1]
        link = chain_poses_sym(prev, q[3 * i: 3 * i + 3], 1)[0]
        g_list.append(poses[i] - link)
        lb += [0.0, 0.0, 0.0]
        ub += [0.0, 0.0, 0.0]

    def ineq(expr: ca.SX, low: float) -> None:
        g_list.append(expr)
        lb.append(low)
        ub.append(np.inf)

    # Coupled reach: a step cannot be at full length and full width at once,
    #   dx / dx_max + (σ dy - w_nom) / (w_max - w_nom) ≤ 1   (σ = +1 left step, -1 right step).
    b = config.bounds
    if b.coupled:
        for i, sd in enumerate(sides):
            sgn = 1.0 if sd == "left" else -1.0
            reach = b.dx_max_crossing if i in layout.long_steps else b.dx_max
            g_list.append(q[3 * i] / reach + (sgn * q[3 * i + 1] - b.width_nominal) / (b.width_max - b.width_nominal))
            lb.append(-np.inf)
            ub.append(1.0)
            # dx / dx_max + |dθ| / dθ_out ≤ c_turn, as two linear rows.
            for s_th in (1.0, -1.0):
                g_list.append(q[3 * i] / reach + s_th * q[3 * i + 2] / b.dtheta_out)
                lb.append(-np.inf)
                ub.append(b.turn_coupling)

    # Self-collision (eq. 8): consecutive feet share the ground; "all" adds every pair.
    ground = [p0] + poses
    if config.self_collision == "all":
        sep_rects = _rect_separation_fn(he, k)
        for i in range(n + 1):
            for j in range(i + 1, n + 1):
                ineq(sep_rects(ground[i], ground[j]), config.margins.feet)
    else:
        for i in range(1, n + 1):
            sep_feet = _consecutive_separation_fn(he, 1.0 if sides[i - 1] == "left" else -1.0, k)
            ineq(sep_feet(ground[i - 1], ground[i]), config.margins.feet)

    # Obstacles kept at a distance (eq. 9).
    for m in layout.polygons:
        poly = P[off: off + 2 * m + 1]  # vertices then radius
        off += 2 * m + 1
        margin = config.margins.bar if m == 2 else config.margins.obstacle
        sep_poly = _polygon_separation_fn(m, he, k)
        for pi in poses:
            ineq(sep_poly(pi, poly), margin)

    # Crossed bars: every footprint wholly on its assigned side.
    bar_side = _half_plane_fn(he)
    for _ in range(layout.n_bars):
        a, nrm, rho = P[off: off + 2], P[off + 2: off + 4], P[off + 4]
        sig = P[off + 5: off + 5 + n]
        off += 5 + n
        for i, pi in enumerate(poses):
            ineq(bar_side(pi, a, sig[i] * nrm) - rho, config.margins.bar)

    # Algorithm 1: steps pinned to the bar they cross.
    for step, _bar in layout.pinned:
        target = P[off: off + 3]
        off += 3
        g_list.append(poses[step] - target)
        lb += [0.0, 0.0, 0.0]
        ub += [0.0, 0.0, 0.0]
    assert off == layout.n_params

    # Objective.
    last, prev = poses[-1], poses[-2] if n >= 2 else p0
    mid_xy = 0.5 * (last[0:2] + prev[0:2])
    mid_th = 0.5 * (last[2] + prev[2])
    f = w.goal_xy * ca.sumsqr(mid_xy - goal[0:2]) + w.goal_theta * (mid_th - goal[2]) ** 2
    nominal = ca.vertcat(*[ca.DM([0.0, config.bounds.width_nominal * (1 if s == "left" else -1), 0.0])
                           for s in sides])
    dq = q - nominal
    f += w.step * ca.sumsqr(dq) + w.final_stance * ca.sumsqr(dq[3 * n - 3:])

    g = ca.vertcat(*g_list) if g_list else ca.SX(0, 1)
    cost_fn = ca.Function("cost", [x, P], [f])
    return FootstepNlp(layout, x, P, f, g, np.array(lb), np.array(ub), cost_fn)
