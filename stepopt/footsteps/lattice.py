"""The robot's discrete step set on a world grid, derived from the NLP's step bounds.

States of the footstep search are footprints on a grid: position ``(i h, j h)``
[m] and heading ``k Δθ`` [rad] with ``Δθ = 2π/K`` (world frame, so the grid is the
same for every scene and every replan). A *move* from heading bin ``k`` is an
integer offset ``(di, dj, dk)``; its relative step is exactly

    q = (R(-θ_k) (di h, dj h),  dk Δθ)

so a move is accepted into the lattice only if that ``q`` satisfies, for the foot
that swings (:class:`StepRules`):

- the box bounds of :meth:`StepBounds.box` (crossing or not),
- the coupled reach ``dx/dx_max + (σ dy - w_nom)/(w_max - w_nom) ≤ 1`` and the
  stride–turn coupling ``dx/dx_max + |dθ|/dθ_out ≤ turn_coupling`` (when coupled),
- the exact distance between the support sole and the new sole ``≥ feet_margin``
  (:func:`stepopt.geometry.sat.rect_rect_distances`; the check is relative, so it
  holds wherever the move is made).

Every successor the search generates is therefore a step the NLP accepts. The set
is built from body-frame samples ``(dx, dy, dθ)`` (:class:`LatticeParams`): each
sample is rotated into heading bin ``k``, rounded to the grid, and if the rounded
step breaks a rule the nearest valid offset among its 3×3 grid neighbours is
taken instead (or the sample is dropped).
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.errors import SceneError
from stepopt.footsteps.bounds import StepBounds
from stepopt.footsteps.step import Side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.sat import rect_rect_distances

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BOUND_TOL = 1e-9  # [m, rad]: well inside the verification tolerance (1e-6)
SIDES: tuple[Side, Side] = ("left", "right")


@dataclass(frozen=True)
class LatticeParams:
    """Resolution of the footstep lattice.

    Attributes:
        xy_resolution: Grid cell of footprint positions [m].
        headings: Heading bins per turn ``K`` (``Δθ = 2π/K``).
        dx_samples: Forward samples evenly in ``[dx_min, dx_max]`` (0 and ``dx_max_beside_bar`` added).
        dy_samples: Width samples evenly in ``[width_min, width_max]`` (``width_nominal`` added).
        crossing_dx_samples: Extra forward samples in ``(dx_max, dx_max_crossing]`` for the
            stride over a bar.
        crossing_turn_bins: Largest turn of a stride over a bar, in heading bins.
    """

    xy_resolution: float = 0.04
    headings: int = 48
    dx_samples: int = 4
    dy_samples: int = 2
    crossing_dx_samples: int = 3
    crossing_turn_bins: int = 1

    def __post_init__(self) -> None:
        if not (self.xy_resolution > 0.0 and math.isfinite(self.xy_resolution)):
            raise SceneError("lattice.xy_resolution", f"must be a positive length, got {self.xy_resolution}")
        if self.headings < 8:
            raise SceneError("lattice.headings", f"need at least 8 heading bins, got {self.headings}")
        for name in ("dx_samples", "dy_samples"):
            if getattr(self, name) < 2:
                raise SceneError(f"lattice.{name}", "need at least 2 samples")
        if self.crossing_dx_samples < 0 or self.crossing_turn_bins < 0:
            raise SceneError("lattice.crossing_dx_samples", "must be >= 0")

    @property
    def dtheta(self) -> float:
        """Heading bin ``Δθ = 2π/K`` [rad]."""
        return 2.0 * math.pi / self.headings


@dataclass(frozen=True)
class StepRules:
    """Which relative steps ``q = (dx, dy, dθ)`` the NLP accepts (module docstring).

    Attributes:
        bounds: Step bounds of the NLP.
        foot: Sole size.
        feet_margin: Least exact distance between the support sole and the new sole [m].
    """

    bounds: StepBounds
    foot: FootSize
    feet_margin: float

    def valid(self, side: Side, Q: FloatArray, crossing: bool = False) -> NDArray[np.bool_]:
        """``(N,)``: whether each step ``Q[i]`` of foot ``side`` passes every rule (``crossing``: bar stride)."""
        Q = np.asarray(Q, dtype=float).reshape(-1, 3)
        b = self.bounds
        lo, hi = b.box(side, crossing=crossing)
        ok = np.all((lo - BOUND_TOL <= Q) & (hi + BOUND_TOL >= Q), axis=1)
        if b.coupled:
            reach = b.dx_max_crossing if crossing else b.dx_max
            sgn = 1.0 if side == "left" else -1.0
            ok &= Q[:, 0] / reach + (sgn * Q[:, 1] - b.width_nominal) / (b.width_max - b.width_nominal) <= 1 + BOUND_TOL
            ok &= Q[:, 0] / reach + np.abs(Q[:, 2]) / b.dtheta_out <= b.turn_coupling + BOUND_TOL
        # Soles apart: the support sole's lateral axis is a separating axis whose gap
        # σ dy - b - (a |sin dθ| + b |cos dθ|) bounds the distance from below; the exact
        # distance is only computed where that bound does not already prove the margin.
        a, bw = self.foot.half_extents
        sgn = 1.0 if side == "left" else -1.0
        gap = sgn * Q[:, 1] - bw - (a * np.abs(np.sin(Q[:, 2])) + bw * np.abs(np.cos(Q[:, 2])))
        idx = np.nonzero(ok & (gap < self.feet_margin))[0]
        if idx.size:
            d = rect_rect_distances(np.zeros((idx.size, 3)), Q[idx], self.foot.half_extents)
            ok[idx] = d >= self.feet_margin
        return ok

    def short(self, Q: FloatArray) -> NDArray[np.bool_]:
        """Whether steps may stand beside a bar stride (``dx ≤ dx_max_beside_bar``)."""
        return np.asarray(Q, dtype=float).reshape(-1, 3)[:, 0] <= self.bounds.dx_max_beside_bar + BOUND_TOL


@dataclass(frozen=True)
class Moves:
    """The moves of one foot from one heading bin: offsets ``(di, dj, dk)``, relative steps ``q`` (n×3),
    and whether each is valid as an ordinary step, as a bar stride, and short (beside a bar)."""

    di: IntArray
    dj: IntArray
    dk: IntArray
    q: FloatArray
    normal: NDArray[np.bool_]
    crossing: NDArray[np.bool_]
    short: NDArray[np.bool_]

    def __len__(self) -> int:
        return int(self.di.size)


@dataclass(frozen=True)
class Lattice:
    """Moves per heading bin and foot (``moves[k][0]`` left, ``moves[k][1]`` right) and the body-frame samples."""

    params: LatticeParams
    rules: StepRules
    moves: tuple[tuple[Moves, Moves], ...]
    samples: tuple[FloatArray, FloatArray]

    def branching(self) -> float:
        """Mean number of moves per (heading, foot)."""
        return float(np.mean([len(m) for pair in self.moves for m in pair]))


def body_samples(bounds: StepBounds, side: Side, params: LatticeParams) -> tuple[FloatArray, FloatArray]:
    """Body-frame step samples ``(dx, dy, dθ)`` of foot ``side``: ordinary ones (n×3) and bar strides (m×3).

    ``dθ`` takes every heading bin inside ``[-dθ_in, dθ_out]`` (mirrored for the right foot);
    strides over a bar turn by at most ``crossing_turn_bins``.
    """
    sgn = 1.0 if side == "left" else -1.0
    dth = params.dtheta
    dx = np.unique(
        np.concatenate(
            [
                np.linspace(bounds.dx_min, bounds.dx_max, params.dx_samples),
                [0.0, min(bounds.dx_max_beside_bar, bounds.dx_max)],
            ]
        )
    )
    dy = np.unique(
        np.concatenate([np.linspace(bounds.width_min, bounds.width_max, params.dy_samples), [bounds.width_nominal]])
    )
    k_out = int(math.floor(bounds.dtheta_out / dth + 1e-9))
    k_in = int(math.floor(bounds.dtheta_in / dth + 1e-9))
    turns = np.arange(-k_in, k_out + 1) * dth * sgn
    ordinary = np.array(np.meshgrid(dx, sgn * dy, turns, indexing="ij")).reshape(3, -1).T
    crossing = np.zeros((0, 3))
    if params.crossing_dx_samples and bounds.dx_max_crossing > bounds.dx_max:
        cdx = np.linspace(bounds.dx_max, bounds.dx_max_crossing, params.crossing_dx_samples + 1)[1:]
        kc = min(params.crossing_turn_bins, k_in, k_out)
        cturn = np.arange(-kc, kc + 1) * dth
        crossing = np.array(np.meshgrid(cdx, sgn * dy, cturn, indexing="ij")).reshape(3, -1).T
    return ordinary, crossing


def _snap(
    rules: StepRules, side: Side, S: FloatArray, crossing: bool, params: LatticeParams
) -> tuple[IntArray, IntArray, FloatArray]:
    """Grid offsets of samples ``S`` from every heading bin: ``(K, n, 2)`` offsets, ``(K, n)`` kept, ``(K, n, 3)`` q.

    Each sample is rotated into bin ``k`` and rounded; if the rounded step breaks a rule, the valid
    one among the 3×3 neighbours nearest to the sample is taken; with none, the sample is dropped.
    """
    h, K, dth = params.xy_resolution, params.headings, params.dtheta
    nb = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)])
    th = np.arange(K) * dth
    c, s = np.cos(th)[:, None], np.sin(th)[:, None]
    wx, wy = c * S[None, :, 0] - s * S[None, :, 1], s * S[None, :, 0] + c * S[None, :, 1]  # (K, n)
    base = np.stack([np.rint(wx / h), np.rint(wy / h)], axis=-1).astype(np.int64)
    cand = base[:, :, None, :] + nb[None, None]  # (K, n, 9, 2)
    ox, oy = cand[..., 0] * h, cand[..., 1] * h
    c4, s4 = c[:, :, None], s[:, :, None]
    dk = np.rint(S[:, 2] / dth)
    Q = np.stack([c4 * ox + s4 * oy, -s4 * ox + c4 * oy, np.broadcast_to(dk[None, :, None] * dth, ox.shape)], axis=-1)
    ok = rules.valid(side, Q.reshape(-1, 3), crossing=crossing).reshape(ox.shape)
    err = np.where(ok, np.hypot(ox - wx[..., None], oy - wy[..., None]), np.inf)
    best = np.argmin(err, axis=-1)
    kk, nn = np.meshgrid(np.arange(K), np.arange(S.shape[0]), indexing="ij")
    keep = np.isfinite(err[kk, nn, best])
    return cand[kk, nn, best], keep, Q[kk, nn, best]


def build_lattice(
    bounds: StepBounds, foot: FootSize, feet_margin: float, params: LatticeParams = LatticeParams()
) -> Lattice:
    """The moves of both feet from every heading bin (module docstring)."""
    rules = StepRules(bounds, foot, feet_margin)
    K, dth = params.headings, params.dtheta
    per_side: list[list[Moves]] = []
    samples = []
    for side in SIDES:
        ordinary, crossing = body_samples(bounds, side, params)
        samples.append(np.vstack([ordinary, crossing]))
        parts = [
            _snap(rules, side, S, cr, params) + (np.rint(S[:, 2] / dth).astype(np.int64),)
            for S, cr in ((ordinary, False), (crossing, True))
            if S.shape[0]
        ]
        chosen = []
        for k in range(K):
            off = np.vstack([p[0][k][p[1][k]] for p in parts])
            dk = np.concatenate([p[3][p[1][k]] for p in parts])
            q = np.vstack([p[2][k][p[1][k]] for p in parts])
            code = ((off[:, 0] + 512) * 1024 + (off[:, 1] + 512)) * 1024 + (dk + 512)
            _, first = np.unique(code, return_index=True)
            first = np.sort(first)
            chosen.append((off[first], dk[first], q[first]))
        allq = np.vstack([c[2] for c in chosen])
        normal, crossing_ok, short = rules.valid(side, allq), rules.valid(side, allq, crossing=True), rules.short(allq)
        splits = np.cumsum([len(c[1]) for c in chosen])[:-1]
        moves = [
            Moves(off[:, 0], off[:, 1], dk, q, n, c, sh)
            for (off, dk, q), n, c, sh in zip(
                chosen, np.split(normal, splits), np.split(crossing_ok, splits), np.split(short, splits), strict=True
            )
        ]
        per_side.append(moves)
    return Lattice(params, rules, tuple((per_side[0][k], per_side[1][k]) for k in range(K)), (samples[0], samples[1]))


@dataclass(frozen=True)
class MoveTable:
    """The moves of a :class:`Lattice` as padded arrays, for expanding many states in one vectorized call.

    Every array is ``(K, 2, 3, M)``: heading bin of the support, swinging foot (0 left), which moves
    the last step allows (0: ordinary steps; 1: after a short step, ordinary steps or bar strides;
    2: after a stride, short ordinary steps), and the move (padded to the longest list ``M``).

    Attributes:
        di, dj: Grid offsets of the new sole.
        k2: Heading bin of the new sole.
        normal, crossing, short: The move is valid as an ordinary step, as a bar stride, short.
        valid: The entry is a move (not padding) that the selection allows.
    """

    di: NDArray[np.int64]
    dj: NDArray[np.int64]
    k2: NDArray[np.int64]
    normal: NDArray[np.bool_]
    crossing: NDArray[np.bool_]
    short: NDArray[np.bool_]
    valid: NDArray[np.bool_]


def move_table(lattice: Lattice, bars: bool) -> MoveTable:
    """The :class:`MoveTable` of ``lattice``; without ``bars`` every selection holds the ordinary steps."""
    K = lattice.params.headings
    sel: list[list[list[NDArray[np.int64]]]] = []
    for k in range(K):
        row = []
        for sj in (0, 1):
            m = lattice.moves[k][sj]
            masks = (m.normal, m.normal | m.crossing, m.normal & m.short) if bars else (m.normal, m.normal, m.normal)
            row.append([np.nonzero(mask)[0] for mask in masks])
        sel.append(row)
    M = max(len(i) for row in sel for pair in row for i in pair)
    shape = (K, 2, 3, M)
    di, dj, k2 = (np.zeros(shape, dtype=np.int64) for _ in range(3))
    normal, crossing, short, valid = (np.zeros(shape, dtype=bool) for _ in range(4))
    for k in range(K):
        for sj in (0, 1):
            m = lattice.moves[k][sj]
            for f in range(3):
                idx = sel[k][sj][f]
                n = idx.size
                di[k, sj, f, :n], dj[k, sj, f, :n] = m.di[idx], m.dj[idx]
                k2[k, sj, f, :n] = (k + m.dk[idx]) % K
                normal[k, sj, f, :n], crossing[k, sj, f, :n], short[k, sj, f, :n] = (
                    m.normal[idx],
                    m.crossing[idx],
                    m.short[idx],
                )
                valid[k, sj, f, :n] = True
    return MoveTable(di, dj, k2, normal, crossing, short, valid)
