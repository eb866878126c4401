"""Obstacles in slots: every obstacle as rounded convex polygons of at most ``M`` vertices, and the
obstacles nearest to each step put in that step's ``K`` slots.

A slot holds one rounded convex polygon as parameters (:func:`slot_values`, read by
:func:`~stepopt.geometry.smooth.rect_slot_separation`): an obstacle's rounded polygon
``(V, r)`` (:meth:`~stepopt.geometry.obstacles.CircleHole.rounded_polygon` and kin) with
``m ≤ M`` vertices fills one slot. A convex polygon of more vertices is cut into a fan of
convex pieces of at most ``M`` vertices each: a footprint off every piece is off the polygon.

:func:`assign` fills the slots of every step with the pieces nearest to that step's
seed pose, within ``radius`` [m]; an obstacle not given to a step is still checked exactly
after the solve (and the slots are filled again from the solution if it is violated).
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.geometry.obstacles import Bar, Obstacle
from stepopt.nlp.capacity import Capacity


@dataclass(frozen=True)
class Piece:
    """One slot's worth of an obstacle.

    Attributes:
        obstacle: Index of the obstacle in the scene.
        values: The slot values ``(4M + 1,)``.
        centre: Centre of its bounding circle [m].
        reach: Radius of its bounding circle, rounding included [m].
        margin: Clearance of this obstacle [m].
    """

    obstacle: int
    values: NDArray[np.float64]
    centre: NDArray[np.float64]
    reach: float
    margin: float


def slot_values(
    vertices: NDArray[np.float64], radius: float, M: int, small_axis_weight: float = 1e-3
) -> NDArray[np.float64]:
    """The slot (``8M + 1`` values) of the rounded convex polygon ``(vertices (m×2, ccw), radius)``, ``m ≤ M``.

    Layout ``[v (2M), β (M), n (2M), a (2M), α (M), r]``
    (:func:`~stepopt.geometry.smooth.rect_slot_separation`):

    - ``m = 1`` (circle): ``M`` copies of the centre (β = 1/M); ``M`` axes at uniform angles with a
      small weight (valid separating axes of a point: they only tighten the bound at the sole's
      corners, and with a small weight do not loosen it elsewhere);
    - ``m = 2`` (bar capsule): the segment's two normals and its two end directions (weight 1);
    - ``m ≥ 3``: the edge normals anchored at their first vertex; padding repeats the last vertex
      (weights ``1/copies``) and the last axis (weights split).

    Raises:
        ValueError: more than ``M`` vertices (split the polygon first, :func:`split_convex`).
    """
    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    m = len(V)
    if not 1 <= m <= M:
        raise ValueError(f"a slot holds 1 to {M} vertices, got {m}")
    if m == 1:
        ang = (np.arange(M) + 0.5) * 2.0 * math.pi / M
        normals = np.column_stack([np.cos(ang), np.sin(ang)])
        return np.concatenate(
            [
                np.repeat(V, M, axis=0).reshape(-1),
                np.full(M, 1.0 / M),
                normals.reshape(-1),
                np.repeat(V, M, axis=0).reshape(-1),
                np.full(M, small_axis_weight),
                [radius],
            ]
        )
    if m == 2:
        d = (V[1] - V[0]) / np.linalg.norm(V[1] - V[0])
        n = np.array([-d[1], d[0]])
        axes = [(n, V[0]), (-n, V[0]), (d, V[1]), (-d, V[0])]
    else:
        axes = []
        for i in range(m):
            e = V[(i + 1) % m] - V[i]
            e = e / np.linalg.norm(e)
            axes.append((np.array([e[1], -e[0]]), V[i]))
    if len(axes) > M:  # a capsule in a slot of fewer than 4 axes: its two normals are its exact SAT
        axes = axes[:M]
    pad_v = np.vstack([V, np.repeat(V[-1:], M - m, axis=0)])
    beta = np.ones(M)
    beta[m - 1 :] = 1.0 / (M - m + 1)
    na = len(axes)
    alpha = np.ones(M)
    alpha[na - 1 :] = 1.0 / (M - na + 1)
    axes = axes + [axes[-1]] * (M - na)
    normals = np.array([ax[0] for ax in axes])
    anchors = np.array([ax[1] for ax in axes])
    return np.concatenate([pad_v.reshape(-1), beta, normals.reshape(-1), anchors.reshape(-1), alpha, [radius]])


def split_convex(vertices: NDArray[np.float64], M: int) -> list[NDArray[np.float64]]:
    """A convex polygon (ccw) as a fan of convex pieces of at most ``M ≥ 3`` vertices whose union is it."""
    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    if len(V) <= M:
        return [V]
    pieces, i = [], 1
    while i < len(V) - 1:
        j = min(i + M - 2, len(V) - 1)
        pieces.append(np.vstack([V[0], V[i : j + 1]]))
        i = j
    return pieces


def pieces_of(
    obstacles: Sequence[Obstacle], indices: Sequence[int], M: int, margin: float, bar_margin: float
) -> list[Piece]:
    """The slot pieces of the obstacles ``indices`` of a scene (bars kept away, not crossed)."""
    out: list[Piece] = []
    for k in indices:
        o = obstacles[k]
        V, r = o.rounded_polygon()
        mg = bar_margin if isinstance(o, Bar) else margin
        for piece in split_convex(V, M) if len(V) >= 3 else [V]:
            c = piece.mean(axis=0)
            reach = float(np.max(np.linalg.norm(piece - c, axis=1))) + r
            out.append(Piece(k, slot_values(piece, r, M), c, reach, mg))
    return out


@dataclass(frozen=True)
class SlotAssignment:
    """Every step's slots: values (N, K, 4M+1), active (N, K), margin (N, K), obstacle index (N, K)
    and the piece in each slot (index into the pieces given to :func:`assign`, -1 empty)."""

    values: NDArray[np.float64]
    active: NDArray[np.bool_]
    margin: NDArray[np.float64]
    obstacle: NDArray[np.int_]
    piece: NDArray[np.int_]


EMPTY_SLOT_CENTRE = 1e3
"""[m] Where an empty slot's placeholder square lies (its rows are parked anyway)."""


@functools.cache
def _empty_slot(M: int) -> NDArray[np.float64]:
    v = slot_values(np.array([[EMPTY_SLOT_CENTRE, EMPTY_SLOT_CENTRE]]), 0.0, M)
    v.setflags(write=False)
    return v


def empty_slot(M: int) -> NDArray[np.float64]:
    """A placeholder: a point far away (finite values), its rows parked."""
    return _empty_slot(M).copy()


def assign(
    cap: Capacity,
    poses: NDArray[np.float64],
    n: int,
    pieces: Sequence[Piece],
    radius: float,
    previous: SlotAssignment | None = None,
    same_pieces: bool = False,
) -> SlotAssignment:
    """Put in the slots of each active step the pieces nearest to its pose ``poses[i]`` (N×3).

    A piece is a candidate for step ``i`` when its bounding circle comes within ``radius`` [m]
    of the step's centre; the nearest ``K`` are kept. With a ``previous`` assignment (of the same
    pieces), a piece still kept stays in the slot it had, so that a warm start's multipliers
    still belong to the same rows; new pieces take the free slots. With ``same_pieces`` (the
    previous assignment was made from these very pieces) and every step keeping its pieces, the
    previous assignment itself is returned.
    """
    N, K, Z = cap.steps, cap.obstacles, cap.slot_size
    n = min(n, N)
    chosen = np.full((n, K), -1, dtype=int)  # the pieces of each step, nearest first, -1 padded
    if pieces and K:
        C = np.array([p.centre for p in pieces])
        R = np.array([p.reach for p in pieces])
        P = np.asarray(poses, dtype=float).reshape(-1, 3)[:n, :2]
        gap = np.linalg.norm(P[:, None, :] - C[None, :, :], axis=2) - R[None, :]
        order = np.argsort(gap, axis=1, kind="stable")[:, :K]
        near = np.take_along_axis(gap, order, axis=1) < radius
        chosen[:, : order.shape[1]] = np.where(near, order, -1)
    if (
        same_pieces
        and previous is not None
        and previous.piece.shape == (N, K)
        and np.array_equal(np.sort(previous.piece[:n], axis=1), np.sort(chosen, axis=1))
        and not np.any(previous.piece[n:] >= 0)
    ):
        return previous  # the same pieces in the same slots: nothing to rewrite
    values = np.tile(_empty_slot(cap.vertices), (N, K, 1))
    active = np.zeros((N, K), dtype=bool)
    margin = np.zeros((N, K))
    obstacle = np.full((N, K), -1, dtype=int)
    piece_of = np.full((N, K), -1, dtype=int)
    for i in range(n):
        slots: list[int] = [-1] * K
        picked = [int(p) for p in chosen[i] if p >= 0]
        if previous is not None and i < len(previous.piece):
            for j, p in enumerate(previous.piece[i]):
                if p in picked:
                    slots[j] = int(p)
        free = [j for j in range(K) if slots[j] < 0]
        for p in picked:
            if p not in slots:
                slots[free.pop(0)] = p
        for j, p in enumerate(slots):
            if p < 0:
                continue
            piece = pieces[p]
            values[i, j] = piece.values
            active[i, j] = True
            margin[i, j] = piece.margin
            obstacle[i, j] = piece.obstacle
            piece_of[i, j] = p
    assert values.shape == (N, K, Z)
    return SlotAssignment(values, active, margin, obstacle, piece_of)
