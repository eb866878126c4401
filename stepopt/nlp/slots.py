"""Obstacles in slots: every obstacle as rounded convex polygons of at most ``M`` vertices, and the
obstacles nearest to each step put in that step's ``K`` slots.

A slot holds ``(v_1 … v_M, r, e_1 … e_M, w_1 … w_M)`` (see
:func:`~stepopt.geometry.smooth.rect_slot_separation`). An obstacle's rounded polygon
``(V, r)`` (:meth:`~stepopt.geometry.obstacles.CircleHole.rounded_polygon` and kin) with
``m ≤ M`` vertices fills one slot: its vertices, the last one repeated; the ``m`` real
edges weigh 1 (a circle has none, a bar one each way), the padded ones 0; each distinct
vertex's copies weigh 1 in total. A convex polygon of more vertices is cut into a fan of
convex pieces of at most ``M`` vertices each: a footprint off every piece is off the polygon.

:func:`assign` fills the slots of every step with the pieces nearest to that step's
seed pose, within ``radius`` [m]; an obstacle not given to a step is still checked exactly
after the solve (and the slots are filled again from the solution if it is violated).
"""

from __future__ import annotations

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


def slot_values(vertices: NDArray[np.float64], radius: float, M: int) -> NDArray[np.float64]:
    """The slot of the rounded polygon ``(vertices (m×2, ccw), radius)``, ``1 ≤ m ≤ M``.

    The last vertex is repeated up to ``M``; edge ``i`` is ``v_i → v_{i+1 mod M}``: the ``m - 1``
    edges between distinct vertices and the closing edge ``v_M → v_1`` are real (a bar's two,
    ``v_1 → v_2`` and ``v_2 → v_1``, give its two normals; a circle has none); the copies of the
    last vertex weigh ``1/(M - m + 1)`` each.
    """
    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    m = len(V)
    if not 1 <= m <= M:
        raise ValueError(f"a slot holds 1 to {M} vertices, got {m}")
    pad = np.vstack([V, np.repeat(V[-1:], M - m, axis=0)])
    edges = np.zeros(M)
    if m >= 2:
        edges[: m - 1] = 1.0
        edges[M - 1] = 1.0
    weights = np.concatenate([np.ones(m - 1), np.full(M - m + 1, 1.0 / (M - m + 1))])
    return np.concatenate([pad.reshape(-1), [radius], edges, weights])


def split_convex(vertices: NDArray[np.float64], M: int) -> list[NDArray[np.float64]]:
    """A convex polygon (ccw) as a fan of convex pieces of at most ``M ≥ 3`` vertices whose union is it."""
    V = np.asarray(vertices, dtype=float).reshape(-1, 2)
    if len(V) <= M:
        return [V]
    pieces, i = [], 1
    while i < len(V) - 1:
        j = min(i + M - 2, len(V) - 1)
        pieces.append(np.vstack([V[0], V[i: j + 1]]))
        i = j
    return pieces


def pieces_of(obstacles: Sequence[Obstacle], indices: Sequence[int], M: int, margin: float,
              bar_margin: float) -> list[Piece]:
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


def empty_slot(M: int) -> NDArray[np.float64]:
    """A placeholder: a point far away (finite values), its rows parked."""
    return slot_values(np.array([[EMPTY_SLOT_CENTRE, EMPTY_SLOT_CENTRE]]), 0.0, M)


def assign(cap: Capacity, poses: NDArray[np.float64], n: int, pieces: Sequence[Piece], radius: float,
           previous: SlotAssignment | None = None) -> SlotAssignment:
    """Put in the slots of each active step the pieces nearest to its pose ``poses[i]`` (N×3).

    A piece is a candidate for step ``i`` when its bounding circle comes within ``radius`` [m]
    of the step's centre; the nearest ``K`` are kept. With a ``previous`` assignment (of the same
    pieces), a piece still kept stays in the slot it had, so that a warm start's multipliers
    still belong to the same rows; new pieces take the free slots.
    """
    N, K, Z = cap.steps, cap.obstacles, cap.slot_size
    values = np.tile(empty_slot(cap.vertices), (N, K, 1))
    active = np.zeros((N, K), dtype=bool)
    margin = np.zeros((N, K))
    obstacle = np.full((N, K), -1, dtype=int)
    piece_of = np.full((N, K), -1, dtype=int)
    if pieces and K:
        C = np.array([p.centre for p in pieces])
        R = np.array([p.reach for p in pieces])
        P = np.asarray(poses, dtype=float).reshape(-1, 3)[:n, :2]
        gap = np.linalg.norm(P[:, None, :] - C[None, :, :], axis=2) - R[None, :]
        for i in range(min(n, N)):
            near = np.nonzero(gap[i] < radius)[0]
            chosen = [int(p) for p in near[np.argsort(gap[i, near])][:K]]
            slots: list[int] = [-1] * K
            if previous is not None and i < len(previous.piece):
                for j, p in enumerate(previous.piece[i]):
                    if p in chosen:
                        slots[j] = int(p)
            free = [j for j in range(K) if slots[j] < 0]
            for p in chosen:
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
