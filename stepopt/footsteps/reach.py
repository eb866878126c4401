"""Lower bounds on the number of steps to a goal stance (the search's admissible heuristic), and a guide.

Notation: a plan is footprints ``p_0`` (the support the search stands on) ``… p_n``,
the last two forming the goal stance ``(p_{n-1}, p_n)`` whose midpoint is within
``tol_xy`` of ``g`` and whose mean heading is within ``tol_θ`` of ``θ_g``. From a
footprint ``p`` of foot ``s`` (σ = ±1) with ``m`` steps to go, four bounds hold, each
from the step bounds alone (:class:`StepExtents`, :func:`progress_support`: maxima of
convex functions over the polygon of allowed ``(dx, dy)`` at each ``dθ``, so at its
vertices, with the ``dθ`` sampling error added):

1. **Distance** (virtual stance centre ``c(p) = p ⊕ (0, -σ w/2)``, ``w`` the nominal
   width). One step moves ``c`` by at most ``D_c`` and the final ``c(p_n)`` is within
   ``E`` of the stance midpoint, so ``|c(p) - g| ≤ m D_c + E + tol_xy``:
   ``m ≥ (|c(p) - g| - E - tol_xy) / D_c``.
2. **Distance along the heading** (:class:`ProgressTable`). A step moves ``c`` along a
   direction ``α`` of its support's frame by at most ``S(α)`` (0.26 m ahead, 0.16 m
   back, 0.03–0.12 m sideways), and the support's heading turns by at most a known
   amount per step: a goal behind or beside the robot costs the turn as well.
3. **Turn.** The stance heading is ``θ_{n-1} + dθ_n/2``; a left foot turns at most
   ``dθ_out`` to the left and ``dθ_in`` to the right per step (mirrored for the
   right foot), so with the feet alternating from the next one, the largest turn in
   ``m`` steps is ``T(m) = Σ_{j<m} τ_j + τ_m/2`` (``T(0) = dθ_out/2``: the last step's
   half), and ``m ≥ min{m : T(m) ≥ |Δθ| - tol_θ}`` (either way round).
4. **Obstacles** (relaxed reachability, :func:`reach_field`). Every sole centre lies in
   ``F = {x : d(x, holes) ≥ b + margin}`` (the sole contains the disc of radius ``b``,
   its half width, about its centre; bars may be stepped over and are not in it), and
   consecutive centres are at most ``D_1`` apart, so the segment between them lies in
   ``R = F ⊕ disc(D_1/2)``. On a grid of cell ``h`` whose free cells are those that
   *may* meet ``R`` (tested conservatively on a finer raster, :func:`free_raster`), the
   cells a segment of length ``ℓ`` passes form an 8-connected chain of octile cost
   ``≤ κ ℓ + √2 h`` (``κ = 1/cos(π/8)``; pair each minor-axis cell change with the
   major-axis change after it). So the octile distance ``G(p)`` from ``p``'s cell to the
   goal cells (within ``D_1/2 + tol_xy`` of ``g``) satisfies ``G ≤ m (κ D_1 + √2 h)``:
   ``m ≥ G / (κ D_1 + √2 h)``. ``G = ∞`` proves that no footstep sequence inside the
   grid reaches the goal; if moreover the goal's (or the start's) free component does
   not touch the grid's border, none reaches it at all (an enclosed goal).

With bars to cross, one step (the stride over the bar, longer) may exceed ``D_c`` and
``D_1``, but it comes after a step that stands beside the bar (short): bounds 1 and 4
use ``max(D, (D_cross + D_short)/2)`` per step, plus ``D_cross - D`` once for a
footprint whose next step may be the stride; bound 2 lets every step be a stride
(the pairing does not carry over direction by direction).

All four are lower bounds on the remaining step count; the heuristic is their
maximum, rounded up (step counts are integers). ``tests/test_search.py`` checks the
ingredients against random valid steps and walks, and the whole against exact
breadth-first costs on small lattices.

The **guide** (:func:`guide_field`) is not a bound: the cost-to-go of a coarse stance
model (forward, back, sideways, turning, on ``(x, y, heading)`` cells) around the holes
grown by a stance's half width. It orders the search in traps, where the bounds alone
leave wide plateaus.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray
from scipy.ndimage import label, maximum_filter1d, minimum_filter
from scipy.sparse import coo_matrix, csr_matrix
from scipy.sparse.csgraph import dijkstra

from stepopt.footsteps.bounds import StepBounds
from stepopt.geometry.obstacles import Obstacle
from stepopt.geometry.sat import RoundedPolygons, points_clear

FloatArray = NDArray[np.floating[Any]]
KAPPA = 1.0 / math.cos(math.pi / 8.0)  # octile length / Euclidean length, at most (22.5°)


def _clip(poly: list[tuple[float, float]], a: float, b: float, c: float) -> list[tuple[float, float]]:
    """Sutherland–Hodgman: the part of convex polygon ``poly`` where ``a x + b y ≤ c``."""
    out: list[tuple[float, float]] = []
    n = len(poly)
    for i in range(n):
        p, q = poly[i], poly[(i + 1) % n]
        fp, fq = a * p[0] + b * p[1] - c, a * q[0] + b * q[1] - c
        if fp <= 0.0:
            out.append(p)
        if fp * fq < 0.0:
            t = fp / (fp - fq)
            out.append((p[0] + t * (q[0] - p[0]), p[1] + t * (q[1] - p[1])))
    return out


def step_polygon(bounds: StepBounds, dtheta: float, crossing: bool = False, short: bool = False) -> FloatArray:
    """Vertices ``(dx, |dy|)`` (m×2) of the allowed steps of a foot at turn ``dθ`` (left-foot convention).

    The box ``[dx_min, dx_max] × [w_min, w_max]`` cut by the coupled reach and the stride–turn
    coupling (when coupled) and, for ``short``, by ``dx ≤ dx_max_beside_bar``. Empty when
    ``dθ`` itself is out of bounds.
    """
    if not -bounds.dtheta_in - 1e-12 <= dtheta <= bounds.dtheta_out + 1e-12:
        return np.zeros((0, 2))
    R = bounds.dx_max_crossing if crossing else bounds.dx_max
    poly = [
        (bounds.dx_min, bounds.width_min),
        (R, bounds.width_min),
        (R, bounds.width_max),
        (bounds.dx_min, bounds.width_max),
    ]
    if bounds.coupled:
        span = bounds.width_max - bounds.width_nominal
        poly = _clip(poly, 1.0 / R, 1.0 / span, 1.0 + bounds.width_nominal / span)
        poly = _clip(poly, 1.0, 0.0, R * (bounds.turn_coupling - abs(dtheta) / bounds.dtheta_out))
    if short:
        poly = _clip(poly, 1.0, 0.0, bounds.dx_max_beside_bar)
    return np.array(poly).reshape(-1, 2)


@dataclass(frozen=True)
class StepExtents:
    """How far one step can move things, from the step bounds (module docstring).

    Attributes:
        d_c, d_c_short, d_c_cross: Largest move of the virtual stance centre by an ordinary
            step, a step beside a bar, a stride over a bar [m].
        e: Largest distance of the final virtual centre from the final stance midpoint [m].
        d_1, d_1_short, d_1_cross: Largest distance between consecutive sole centres [m].
        turn_out, turn_in: Largest outward and inward turn of one step [rad].
    """

    d_c: float
    d_c_short: float
    d_c_cross: float
    e: float
    d_1: float
    d_1_short: float
    d_1_cross: float
    turn_out: float
    turn_in: float

    @classmethod
    def from_bounds(cls, bounds: StepBounds, samples: int = 401) -> StepExtents:
        """Maxima over ``dθ ∈ [-dθ_in, dθ_out]`` (``samples`` values) of convex functions at the polygon vertices.

        For fixed ``dθ`` each quantity is a norm of an affine function of ``(dx, dy)``, so its
        maximum is at a vertex of :func:`step_polygon`. Between ``dθ`` samples it changes by at
        most ``(w/2) |Δ(dθ)|``, which is added.
        """
        w2 = 0.5 * bounds.width_nominal
        ths = np.linspace(-bounds.dtheta_in, bounds.dtheta_out, samples)
        slack = w2 * (ths[1] - ths[0])
        best = {k: 0.0 for k in ("c", "cs", "cx", "e", "1", "1s", "1x")}
        for th in ths:
            s, c = math.sin(th), math.cos(th)
            for key, cr, sh in (("", False, False), ("s", False, True), ("x", True, False)):
                V = step_polygon(bounds, th, crossing=cr, short=sh)
                if V.size == 0:
                    continue
                dc = np.hypot(V[:, 0] + w2 * s, V[:, 1] - w2 * c - w2)
                best["c" + key] = max(best["c" + key], float(dc.max()))
                best["1" + key] = max(best["1" + key], float(np.hypot(V[:, 0], V[:, 1]).max()))
                if key == "":
                    best["e"] = max(best["e"], float(np.hypot(0.5 * V[:, 0] + w2 * s, 0.5 * V[:, 1] - w2 * c).max()))
        return cls(
            best["c"] + slack,
            best["cs"] + slack,
            best["cx"] + slack,
            best["e"] + slack,
            best["1"],
            best["1s"],
            best["1x"],
            bounds.dtheta_out,
            bounds.dtheta_in,
        )

    def per_step(self, bars: bool) -> tuple[float, float, float, float]:
        """``(D_c, bonus_c, D_1, bonus_1)``: per-step bounds and the one-off bonus of a stride next."""
        if not bars:
            return self.d_c, 0.0, self.d_1, 0.0
        dc = max(self.d_c, 0.5 * (self.d_c_cross + self.d_c_short))
        d1 = max(self.d_1, 0.5 * (self.d_1_cross + self.d_1_short))
        return dc, max(self.d_c_cross - dc, 0.0), d1, max(self.d_1_cross - d1, 0.0)


def progress_support(
    bounds: StepBounds, angles: FloatArray, crossing: bool = False, short: bool = False, side: int = 0
) -> FloatArray:
    """``S(α)``: the largest progress of the virtual centre along direction ``α`` [rad] of the support's frame
    in one step of foot ``side`` (0 left, 1 right): ``max (Δc_x cos α + Δc_y sin α)`` over allowed steps.

    For fixed ``dθ`` the progress is linear in ``(dx, dy)``, so its maximum is at a vertex of
    :func:`step_polygon`; ``dθ`` is sampled (401 values) and ``(w/2) Δ(dθ)`` is added. The right
    foot mirrors the left: ``S_right(α) = S_left(-α)``.
    """
    w2 = 0.5 * bounds.width_nominal
    ths = np.linspace(-bounds.dtheta_in, bounds.dtheta_out, 401)
    slack = w2 * (ths[1] - ths[0])
    a = np.asarray(angles, dtype=float) * (1.0 if side == 0 else -1.0)
    ca_, sa = np.cos(a), np.sin(a)
    pts = []
    for th in ths:
        V = step_polygon(bounds, float(th), crossing=crossing, short=short)
        if V.size:
            pts.append(np.column_stack([V[:, 0] + w2 * math.sin(th), V[:, 1] - w2 * math.cos(th) - w2]))
    if not pts:
        return np.full(a.shape, -np.inf)
    D = np.vstack(pts)  # every vertex of every sampled polygon: the maximum over all of them at once
    return (np.outer(ca_.ravel(), D[:, 0]) + np.outer(sa.ravel(), D[:, 1])).max(axis=1).reshape(a.shape) + slack


@dataclass(frozen=True)
class ProgressTable:
    """Fewest steps to move the virtual centre ``d`` [m] towards a direction ``α`` of the current sole's frame.

    With the goal direction at ``α_0`` from the heading of footprint ``p``, step ``j`` is made from a
    support whose heading has turned by ``β ∈ [-Θ_r(j-1), Θ_l(j-1)]`` (the largest turns right and
    left in ``j - 1`` steps, feet alternating from the next one), so it moves the centre along the
    goal direction by at most ``max_{α ∈ [α_0 - Θ_l, α_0 + Θ_r]} S_j(α)``, and in ``m`` steps by at most
    ``P(m)``, their sum. ``steps[s, a, k]`` is the least ``m`` with ``P(m) ≥ k·dd`` for the next foot
    ``s`` and ``α_0`` in bin ``a`` (the interval widened by half a bin), so looking up
    ``floor(d/dd)`` gives a lower bound.
    """

    steps: NDArray[np.int16]
    bins: int
    dd: float

    def lookup(self, s: NDArray[np.int64] | int, alpha: FloatArray, d: FloatArray) -> NDArray[np.int16]:
        a = np.rint(np.mod(np.asarray(alpha), 2.0 * math.pi) / (2.0 * math.pi / self.bins)).astype(np.int64) % self.bins
        k = np.clip(np.floor(np.asarray(d) / self.dd), 0, self.steps.shape[2] - 1).astype(np.int64)
        return self.steps[np.asarray(s), a, k]


def progress_table(
    bounds: StepBounds,
    ext: StepExtents,
    bars: bool,
    bins: int = 128,
    fine: int = 720,
    m_max: int = 400,
    d_max: float = 16.0,
    dd: float = 0.01,
) -> ProgressTable:
    """The :class:`ProgressTable` of ``bounds`` (``bars``: any step may be a stride over a bar)."""
    ang = np.arange(fine) * 2.0 * math.pi / fine
    S = []
    for side in (0, 1):
        Sn = progress_support(bounds, ang, side=side)
        if bars:  # any step may be a stride (the pairing of the scalar bounds does not carry over per direction)
            Sn = np.maximum(Sn, progress_support(bounds, ang, crossing=True, side=side))
        S.append(Sn)
    tau = {(0, 0): ext.turn_out, (0, 1): ext.turn_in, (1, 0): ext.turn_in, (1, 1): ext.turn_out}  # (foot, left?)
    step = 2.0 * math.pi / fine
    half_bin = math.pi / bins
    out = np.zeros((2, bins, int(d_max / dd) + 1), dtype=np.int16)
    centres = np.rint(np.arange(bins) * (fine / bins)).astype(np.int64)
    d_grid = np.arange(out.shape[2]) * dd
    for s in (0, 1):
        P = np.zeros((bins, m_max + 1))
        th_l = th_r = 0.0
        for j in range(1, m_max + 1):
            foot = (s + j - 1) % 2
            lo = int(math.floor((th_l + half_bin) / step)) + 1  # window [α0 - Θl - half, α0 + Θr + half]
            hi = int(math.floor((th_r + half_bin) / step)) + 1
            if lo + hi >= fine:
                best = np.full(bins, S[foot].max())
            else:  # max of S over [centre - lo, centre + hi] (circular), a running max in SciPy
                size = lo + hi + 1
                run = maximum_filter1d(S[foot], size, mode="wrap")  # window [i - size//2, i - size//2 + size - 1]
                best = run[(centres - lo + size // 2) % fine]
            P[:, j] = P[:, j - 1] + np.maximum(best, 0.0)
            th_l += tau[(foot, 0)]
            th_r += tau[(foot, 1)]
        for a in range(bins):
            out[s, a] = np.searchsorted(P[a], d_grid - 1e-12, side="left").clip(max=np.iinfo(np.int16).max)
    return ProgressTable(out, bins, dd)


def turn_table(ext: StepExtents, m_max: int) -> FloatArray:
    """``T[s, d, m]``: largest turn [rad] in ``m`` steps, next foot ``s`` (0 left, 1 right), direction ``d`` (0 left).

    ``T(0) = dθ_out/2`` and ``T(m) = Σ_{j=1}^{m-1} τ_j + τ_m/2`` with ``τ`` the largest turn of
    the ``j``-th foot in that direction (a left foot turns left by ``dθ_out``, right by ``dθ_in``).
    """
    T = np.zeros((2, 2, m_max + 1))
    for s in range(2):
        for d in range(2):
            tau = [ext.turn_out if (s + j) % 2 == d else ext.turn_in for j in range(m_max + 1)]
            T[s, d, 0] = 0.5 * ext.turn_out
            for m in range(1, m_max + 1):
                T[s, d, m] = sum(tau[: m - 1]) + 0.5 * tau[m - 1]
    return T


def turn_steps(T: FloatArray, s: NDArray[np.int64] | int, need_left: FloatArray, tol: float) -> NDArray[np.int64]:
    """Fewest steps (lower bound) that turn the stance by ``need_left`` [rad, wrapped to (-π, π]] within ``tol``.

    Either way round: ``min(m_left(Δ - tol), m_right(2π - Δ - tol))`` for ``Δ ≥ 0`` and the mirror
    for ``Δ < 0``; ``s`` is the next foot (0 left). ``min{m : T(m) ≥ x}`` is found on the
    running maximum of ``T`` (``T(0)`` may exceed ``T(1)``), which gives the same ``m``.
    """
    M = np.maximum.accumulate(T, axis=-1)
    need_left = np.asarray(need_left, dtype=float)
    s = np.broadcast_to(np.asarray(s), need_left.shape)
    out = np.empty(need_left.shape, dtype=np.int64)
    for si in (0, 1):
        sel = s == si
        if not sel.any():
            continue
        a = need_left[sel]
        left = np.where(a >= 0.0, a, 2.0 * math.pi + a) - tol
        right = np.where(a >= 0.0, 2.0 * math.pi - a, -a) - tol
        m_l = np.searchsorted(M[si, 0], left, side="left")
        m_r = np.searchsorted(M[si, 1], right, side="left")
        out[sel] = np.minimum(m_l, m_r)
    return out


@dataclass(frozen=True)
class Grid:
    """A rectangular grid of cells ``h`` [m]: cell ``(i, j)`` has centre ``origin + (i, j) h``; ``shape`` (nx, ny)."""

    origin: tuple[float, float]
    h: float
    shape: tuple[int, int]

    def cell(self, x: FloatArray, y: FloatArray) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """Indices of the cells containing points (clipped to the grid)."""
        i = np.clip(np.rint((np.asarray(x) - self.origin[0]) / self.h).astype(np.int64), 0, self.shape[0] - 1)
        j = np.clip(np.rint((np.asarray(y) - self.origin[1]) / self.h).astype(np.int64), 0, self.shape[1] - 1)
        return i, j

    def centres(self) -> tuple[FloatArray, FloatArray]:
        xs = self.origin[0] + self.h * np.arange(self.shape[0])
        ys = self.origin[1] + self.h * np.arange(self.shape[1])
        return np.meshgrid(xs, ys, indexing="ij")


@dataclass(frozen=True)
class ReachField:
    """Octile distance ``G`` [m] (nx×ny) to the goal cells over the relaxed free cells (module docstring, 3).

    Attributes:
        grid: The cells.
        distance: ``G``; ``inf`` where no relaxed path reaches the goal inside the grid.
        per_step: ``κ D + √2 h`` [m]: a step shortens ``G`` by at most this.
        enclosed: The goal's free component or the start's does not touch the grid border, so
            ``G = ∞`` at the start proves there is no footstep sequence at all.
        free: The cells that may meet ``R`` (module docstring, 4).
    """

    grid: Grid
    distance: FloatArray
    per_step: float
    enclosed: bool
    free: NDArray[np.bool_]

    def lookup(self, x: FloatArray, y: FloatArray) -> FloatArray:
        i, j = self.grid.cell(x, y)
        return self.distance[i, j]


@dataclass(frozen=True)
class FreeRaster:
    """Distance [m] from the centre of each fine pixel (cell ``h/sub``) to the nearest pixel that may contain a
    point of ``F`` (the sole centres allowed by the holes), and the coarse grid it refines (``sub × sub`` pixels
    per cell). See :func:`free_raster`."""

    grid: Grid
    sub: int
    to_f: NDArray[np.float32]

    @property
    def pixel(self) -> float:
        return self.grid.h / self.sub


def free_raster(
    grid: Grid, holes: Sequence[Obstacle], clearance: float, start_points: FloatArray, sub: int = 4
) -> FreeRaster:
    """Rasterize ``F = {x : d(x, holes) ≥ clearance}`` conservatively and take its distance transform.

    A pixel is marked outside ``F`` only if it lies wholly inside some hole grown by ``clearance``:
    each grown hole is convex; its polygon (shapely's buffer, vertices on the arcs, so inside the
    exact grown shape) is shrunk by a pixel diagonal before OpenCV fills it, which covers every
    pixel the shrunk polygon touches. So every point of ``F`` lies in an unmarked pixel, within a
    half diagonal of its centre. The distance to the nearest unmarked pixel centre is OpenCV's
    exact Euclidean distance transform (``DIST_L2``, ``DIST_MASK_PRECISE``). ``start_points`` are
    always unmarked (the start soles need not keep the margins).
    """
    px = grid.h / sub
    nx, ny = grid.shape[0] * sub, grid.shape[1] * sub
    ox, oy = grid.origin[0] - 0.5 * grid.h + 0.5 * px, grid.origin[1] - 0.5 * grid.h + 0.5 * px
    img = np.zeros((ny, nx), dtype=np.uint8)  # row = y, column = x
    shrink = px * math.sqrt(2.0)
    for o in holes:
        shape = o.ground_shape().buffer(o.ground_radius + clearance - shrink, quad_segs=8)
        if shape.is_empty:
            continue
        xy = np.asarray(shape.exterior.coords)[:-1]
        pts = np.column_stack([(xy[:, 0] - ox) / px, (xy[:, 1] - oy) / px])
        cv2.fillConvexPoly(img, np.rint(pts * 16).astype(np.int32), 1, lineType=cv2.LINE_8, shift=4)
    ci = np.clip(np.rint((start_points[:, 0] - ox) / px).astype(int), 0, nx - 1)
    cj = np.clip(np.rint((start_points[:, 1] - oy) / px).astype(int), 0, ny - 1)
    img[cj, ci] = 0
    d = cv2.distanceTransform(img, cv2.DIST_L2, cv2.DIST_MASK_PRECISE) if img.any() else np.zeros(img.shape, np.float32)
    return FreeRaster(grid, sub, (d * px).T)


def reach_field(
    raster: FreeRaster,
    reach: float,
    per_step_length: float,
    goal_xy: FloatArray,
    goal_radius: float,
    start_points: FloatArray,
) -> ReachField:
    """The relaxed reachability of module docstring (3) for a point that moves at most ``per_step_length``
    per step along segments lying within ``reach`` of ``F``.

    A coarse cell may meet ``R = F ⊕ disc(reach)`` only if one of its pixels has a centre within
    ``reach + 2·(pixel diagonal/2)`` of an unmarked pixel centre (every point of the cell is within
    half a pixel diagonal of one of its pixel centres, and every point of ``F`` of an unmarked one).

    Args:
        reach: Segments of the moving point lie within this of ``F`` [m].
        per_step_length: Largest move of the point per step [m].
        goal_xy: Goal stance midpoint [m].
        goal_radius: The point ends within this of ``goal_xy`` [m].
        start_points: Where the point may start (k×2) [m] (its cells are free).
    """
    grid, sub = raster.grid, raster.sub
    nx, ny = grid.shape
    block = raster.to_f[: nx * sub, : ny * sub].reshape(nx, sub, ny, sub).min(axis=(1, 3))
    free = block <= reach + raster.pixel * math.sqrt(2.0)
    si, sj = grid.cell(start_points[:, 0], start_points[:, 1])
    free[si, sj] = True
    X, Y = grid.centres()
    goal = free & (np.hypot(X - goal_xy[0], Y - goal_xy[1]) <= goal_radius + grid.h / math.sqrt(2.0))
    G = _octile_distance(free, goal, grid.h)
    lab, _ = label(free, structure=np.ones((3, 3), dtype=bool))
    border = np.unique(np.concatenate([lab[0], lab[-1], lab[:, 0], lab[:, -1]]))
    goal_labels = np.unique(lab[goal])
    start_labels = np.unique(lab[si, sj])
    enclosed = bool(
        goal_labels.size == 0 or not np.isin(goal_labels, border).any() or not np.isin(start_labels, border).any()
    )
    return ReachField(grid, G, KAPPA * per_step_length + math.sqrt(2.0) * grid.h, enclosed, free)


@dataclass(frozen=True)
class GuideParams:
    """A coarse stance model for the search's guide: cells, headings and step costs.

    Attributes:
        cell: Cell of the coarse ``(x, y)`` grid [m].
        headings: Heading bins.
        forward, backward, sideways: Stance displacement of one step of each kind [m].
        turn_rate: Turn of the stance per step, in place [rad] (``(dθ_out + dθ_in)/2``).
        clearance: The stance centre keeps this far beyond the sole-centre region ``F`` [m]
            (about half the nominal stance width).
        fill_rings: Cells the model cannot reach get the value of the nearest reached one within this many
            rings of cells, plus one step per ring (a real stance may stand where the model's does not).
        cross_cone: A move of the stance centre over a crossable bar's axis must be a forward one whose
            heading is within this of the bar's normal (either way) [rad]: a sole crosses a bar by a
            stride, its toes towards it (:mod:`stepopt.footsteps.search`).
        cross_cost: Steps added to a move over a bar (the short step beside it before the stride).
    """

    cell: float = 0.08
    headings: int = 16
    forward: float = 0.24
    backward: float = 0.14
    sideways: float = 0.10
    turn_rate: float = 0.275
    clearance: float = 0.095
    fill_rings: int = 2
    cross_cone: float = 0.55
    cross_cost: float = 1.0

    @property
    def turn_cost(self) -> float:
        """Steps to turn by one heading bin in place."""
        return (2.0 * math.pi / self.headings) / self.turn_rate


@dataclass(frozen=True)
class GuideField:
    """Estimated steps to the goal (an order for the search, not a bound) on a coarse ``(x, y, heading)`` grid.

    ``steps[i, j, a]`` is the least cost of the coarse stance model (:class:`GuideParams`) from cell
    ``(i, j)`` facing heading bin ``a`` to the goal, facing the goal heading; ``inf`` where the model's
    stance does not fit (a real one may, sideways: the search then falls back to its bound).
    """

    grid: Grid
    headings: int
    steps: FloatArray

    def lookup(self, x: FloatArray, y: FloatArray, th: FloatArray) -> FloatArray:
        i, j = self.grid.cell(x, y)
        a = np.rint(np.mod(th, 2.0 * math.pi) * (self.headings / (2.0 * math.pi))).astype(np.int64) % self.headings
        return self.steps[i, j, a]


@dataclass(frozen=True)
class GuideBars:
    """Bars for the guide.

    Attributes:
        a, b: Axis ends (k×2 each) [m].
        radius: Radii (k,) [m].
        crossable: Which may be crossed (k,).
        keep_out: How far beyond a bar's rounding a cell centre must be to be free [m] (small: a
            stance stands right beside a bar before its stride, and a forward move must get over).
        end_clearance: A move passing within this of an axis end, beyond the end, still passes over
            the bar [m] (closer round an end, a sole would meet it).
    """

    a: FloatArray
    b: FloatArray
    radius: FloatArray
    crossable: NDArray[np.bool_]
    keep_out: float
    end_clearance: float

    @classmethod
    def none(cls) -> GuideBars:
        z = np.zeros((0, 2))
        return cls(z, z, np.zeros(0), np.zeros(0, dtype=bool), 0.0, 0.0)

    @property
    def count(self) -> int:
        return int(self.radius.size)


@dataclass(frozen=True)
class BarFrames:
    """Every cell centre in every bar's frame, computed once per guide: signed distances ``s = n·(x - a)``
    and positions ``t = d·(x - a)`` along the axis (k × cells) [m], ``d`` the unit axis and ``n`` its
    normal (k×2), and the axis lengths (k,) [m]."""

    s: FloatArray
    t: FloatArray
    normal: FloatArray
    length: FloatArray
    bars: GuideBars

    @classmethod
    def of(cls, X: FloatArray, Y: FloatArray, bars: GuideBars) -> BarFrames:
        """The frames of cell centres ``X, Y`` (flat, one per cell) [m]."""
        d = bars.b - bars.a
        L = np.hypot(d[:, 0], d[:, 1])
        d = d / np.maximum(L, 1e-12)[:, None]
        n = np.column_stack([-d[:, 1], d[:, 0]])
        wx, wy = X[None, :] - bars.a[:, 0:1], Y[None, :] - bars.a[:, 1:2]
        return cls(n[:, 0:1] * wx + n[:, 1:2] * wy, d[:, 0:1] * wx + d[:, 1:2] * wy, n, L, bars)


def _bar_moves(
    frames: BarFrames, ucell: NDArray[np.int32], phi_u: FloatArray, forward: bool, cone: float
) -> tuple[NDArray[np.bool_], NDArray[np.bool_]]:
    """Which moves ``u → v`` (v every padded cell, u = ``ucell`` (cells, A)) pass over a bar's axis, and which
    of those are forbidden (not forward, not within ``cone`` of the bar's normal, or the bar not crossable).

    The segment between the cell centres crosses the axis line where the signed distances ``s`` change
    sign, at ``t* = t_u + (t_v - t_u) s_u / (s_u - s_v)`` along it (:class:`BarFrames`); it passes over
    the bar when ``t*`` lies on the axis, extended by ``end_clearance + r`` at both ends."""
    bars = frames.bars
    over = np.zeros(ucell.shape, dtype=bool)
    bad = np.zeros(ucell.shape, dtype=bool)
    cu = np.clip(ucell, 0, frames.s.shape[1] - 1)
    for k in range(bars.count):
        s, t = frames.s[k], frames.t[k]
        sv, tv = s[:, None], t[:, None]
        su, tu = s[cu], t[cu]
        flip = su * sv < 0.0
        tc = tu + (tv - tu) * su / np.where(flip, su - sv, 1.0)
        pad = bars.end_clearance + float(bars.radius[k])
        hit = flip & (tc >= -pad) & (tc <= frames.length[k] + pad)
        n = frames.normal[k]
        aligned = np.abs(np.cos(phi_u) * n[0] + np.sin(phi_u) * n[1]) >= math.cos(cone)
        over |= hit
        bad |= hit & ~(forward & aligned & bool(bars.crossable[k]))
    return over, bad


def guide_field(
    region: Grid,
    holes: RoundedPolygons,
    keep_out: float,
    sources: FloatArray,
    params: GuideParams = GuideParams(),
    bars: GuideBars | None = None,
) -> GuideField:
    """The :class:`GuideField`: Dijkstra on the reversed move graph from the goal's sources (SciPy).

    Moves from heading ``φ``: a step forward, backward or to either side (cost 1 each), a turn by one
    bin in place (``turn_cost``), and 0.7 of a step forward while turning by one bin (cost 1 +
    ``turn_cost``/2). A cell is free when its centre is at least ``keep_out + clearance`` from every
    hole (``keep_out``: where sole centres may be, ``F``; exact distances, :func:`stepopt.geometry.sat.
    points_clear`) and ``bars.keep_out`` from every bar, or holds a source. The cells cover ``region``.

    ``bars``: a move whose segment passes over a bar's axis is the crossing: only a forward move
    facing the bar (within ``cross_cone`` of its normal) over a crossable bar, costing ``cross_cost``
    more (:func:`_bar_moves`). Without this the guide leads the search straight at a bar in any
    heading, and the search then fills a plateau of states beside it (thousands of expansions).

    ``sources`` (k×4): virtual stance centres ``(x, y)`` [m], headings [rad] and the steps left
    from there: where a plan may close on the goal stance (the search's exact closings, one or two
    steps), so the guide's goal is where a plan can really end, not a disc about the goal.

    The reversed graph has a fixed out-degree (one entry per move kind, masked moves point back at
    the virtual source with an infinite weight), so it is laid out as CSR directly, without sorting.
    """
    h = params.cell
    A = params.headings
    lo = np.array(region.origin) - 0.5 * region.h
    span = np.array(region.shape) * region.h
    shape = (max(2, int(span[0] / h)), max(2, int(span[1] / h)))
    grid = Grid((lo[0] + 0.5 * h, lo[1] + 0.5 * h), h, shape)
    X, Y = grid.centres()
    pts = np.column_stack([X.ravel(), Y.ravel()])
    free = points_clear(pts, holes, keep_out + params.clearance).reshape(shape)
    bars = bars if bars is not None else GuideBars.none()
    if bars.count:
        bar_polys = RoundedPolygons.from_arrays(
            [(np.array([bars.a[k], bars.b[k]]), float(bars.radius[k])) for k in range(bars.count)]
        )
        free &= points_clear(pts, bar_polys, bars.keep_out).reshape(shape)
    src = np.asarray(sources, dtype=float).reshape(-1, 4)
    si, sj = grid.cell(src[:, 0], src[:, 1])
    sa = np.rint(np.mod(src[:, 2], 2.0 * math.pi) * (A / (2.0 * math.pi))).astype(np.int64) % A
    free[si, sj] = True
    phi = np.arange(A) * 2.0 * math.pi / A
    kinds = [
        (params.forward, 0.0, 0, 1.0),
        (-params.backward, 0.0, 0, 1.0),
        (0.0, params.sideways, 0, 1.0),
        (0.0, -params.sideways, 0, 1.0),
        (0.0, 0.0, 1, params.turn_cost),
        (0.0, 0.0, -1, params.turn_cost),
        (0.7 * params.forward, 0.0, 1, 1.0 + 0.5 * params.turn_cost),
        (0.7 * params.forward, 0.0, -1, 1.0 + 0.5 * params.turn_cost),
    ]
    offs = [
        (
            np.rint((np.cos(phi) * fx - np.sin(phi) * fy) / h).astype(np.int64),
            np.rint((np.sin(phi) * fx + np.cos(phi) * fy) / h).astype(np.int64),
        )
        for fx, fy, _, _ in kinds
    ]
    # padded by a border of cells that are not free, so that no move needs a bounds check
    R = int(max(max(np.abs(di).max(), np.abs(dj).max()) for di, dj in offs))
    nx, ny = shape[0] + 2 * R, shape[1] + 2 * R
    freep = np.zeros((nx, ny), dtype=bool)
    freep[R : -R or None, R : -R or None] = free
    fc = freep.ravel()
    n = nx * ny * A
    deg = len(kinds)
    si, sj = si + R, sj + R
    src_cols = ((si * ny + sj) * A + sa).astype(np.int32)
    nnz = deg * n + src_cols.size
    indices = np.empty(nnz, dtype=np.int32)
    data = np.empty(nnz)
    cols = indices[: deg * n].reshape(nx * ny, A, deg)
    w = data[: deg * n].reshape(nx * ny, A, deg)
    cell = np.arange(nx * ny, dtype=np.int32)[:, None]  # (cells, 1)
    av = np.arange(A)[None, :]
    if bars.count:  # the padded cell centres in every bar's frame
        Xp, Yp = np.meshgrid(
            grid.origin[0] + h * (np.arange(nx) - R), grid.origin[1] + h * (np.arange(ny) - R), indexing="ij"
        )
        frames = BarFrames.of(Xp.ravel(), Yp.ravel(), bars)
    for m, (fx, fy, da, cost) in enumerate(kinds):
        au = (av - da) % A  # the move from (u, a_u) ends at (v, a_v): the reversed edge goes v -> u
        di, dj = offs[m]
        ucell = cell - (di[au] * ny + dj[au]).astype(np.int32)  # (cells, A)
        ok = fc[:, None] & fc[np.clip(ucell, 0, nx * ny - 1)]
        wm = np.full(ok.shape, cost)
        if bars.count:
            over, bad = _bar_moves(frames, ucell, phi[au], fx > 0.0 and fy == 0.0, params.cross_cone)
            ok &= ~bad
            wm = np.where(over, cost + params.cross_cost, wm)
        cols[..., m] = np.where(ok, ucell * A + au.astype(np.int32), n)
        w[..., m] = np.where(ok, wm, 1e30)
    indices[deg * n :] = src_cols
    data[deg * n :] = src[:, 3] + 1e-6
    indptr = np.empty(n + 2, dtype=np.int32)
    indptr[: n + 1] = np.arange(0, deg * n + 1, deg, dtype=np.int32)
    indptr[n + 1] = nnz
    graph = csr_matrix((data, indices, indptr), shape=(n + 1, n + 1))
    dist = dijkstra(graph, directed=True, indices=n)
    out = np.asarray(dist)[:n].reshape(nx, ny, A)[R : nx - R, R : ny - R]
    out[out >= 1e29] = np.inf
    # A real stance fits where the model's does not (narrow stances, sideways past a wall): there, the
    # nearest finite cell, one step more per ring of cells.
    for _ in range(params.fill_rings):
        gap = ~np.isfinite(out)
        if not gap.any():
            break
        near = minimum_filter(np.where(gap, np.float32(1e30), out.astype(np.float32)), size=(3, 3, 1), mode="nearest")
        out = np.where(gap & (near < 1e29), near + 1.0, out)
    return GuideField(grid, A, out)


def _octile_distance(free: NDArray[np.bool_], sources: NDArray[np.bool_], h: float, predecessors: bool = False) -> Any:
    """Shortest 8-connected path lengths [m] (edges ``h`` and ``√2 h``) from any source cell over free cells
    (and, if asked, each cell's predecessor towards the sources, flat index, negative for none)."""
    nx, ny = free.shape
    out = np.full(free.shape, np.inf)
    if not sources.any():
        return (out, np.full(nx * ny, -1)) if predecessors else out
    idx = np.arange(nx * ny).reshape(nx, ny)
    rows, cols, w = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = idx[max(0, -dx) : nx - max(0, dx), max(0, -dy) : ny - max(0, dy)]
        b = idx[max(0, dx) : nx - max(0, -dx) or None, max(0, dy) : ny - max(0, -dy) or None]
        fa, fb = free.ravel()[a.ravel()], free.ravel()[b.ravel()]
        keep = fa & fb
        rows.append(a.ravel()[keep])
        cols.append(b.ravel()[keep])
        w.append(np.full(int(keep.sum()), h * math.hypot(dx, dy)))
    graph = coo_matrix(
        (np.concatenate(w), (np.concatenate(rows), np.concatenate(cols))), shape=(nx * ny, nx * ny)
    ).tocsr()
    src = idx[sources]
    if predecessors:
        dist, pred, _ = dijkstra(graph, directed=False, indices=src, min_only=True, return_predecessors=True)
        return np.asarray(dist).reshape(nx, ny), np.asarray(pred)
    dist = dijkstra(graph, directed=False, indices=src, min_only=True)
    return np.asarray(dist).reshape(nx, ny)
