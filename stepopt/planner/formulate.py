"""Formulate: a request (scene, committed steps, a seed) as the numbers of one solve.

The first stage of the planner pipeline (formulate → seed → solve and verify → plan).
:func:`request_of` checks the request and reads what does not depend on the seed
(first foot, support pose, crossed bars, obstacle pieces); :func:`formulation` adds
what does (obstacle slots near the seeded steps, bar sides, pins) for a capacity and an
active step count.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, replace

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Point

from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.crossing import CrossedBar, crossed_bars, crossing
from stepopt.footsteps.initial import choose_first
from stepopt.footsteps.step import Footstep, Side, other_side
from stepopt.geometry.obstacles import Bar, Obstacle
from stepopt.geometry.se2 import midpose, wrap_angle
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import BarCrossing, Formulation
from stepopt.nlp.slots import Piece, SlotAssignment, assign, pieces_of
from stepopt.planner.config import PlannerConfig
from stepopt.scene import Scene, StanceGoal


@dataclass(frozen=True)
class Request:
    """What a planning call asks, read once.

    Attributes:
        scene: The scene (a stance goal).
        committed: Steps already being executed, held fixed (the first ``k`` of the plan).
        first: The foot that moves first.
        support: Pose of the start support foot (the other one) [m, rad].
        stance: Stance left by the committed steps ``(x, y, θ)`` [m, rad] (the start stance without).
        goal: The goal stance ``(x, y, θ)``.
        crossed: Bars crossed on the way.
        kept: Indices of the obstacles kept away.
        pieces: The kept obstacles as slot pieces.
    """

    scene: Scene
    committed: tuple[Footstep, ...]
    first: Side
    support: NDArray[np.float64]
    stance: NDArray[np.float64]
    goal: NDArray[np.float64]
    crossed: tuple[CrossedBar, ...]
    kept: tuple[int, ...]
    pieces: tuple[Piece, ...]

    @property
    def k(self) -> int:
        return len(self.committed)

    @property
    def committed_poses(self) -> NDArray[np.float64]:
        return np.array([c.pose for c in self.committed], dtype=float).reshape(-1, 3)

    def next_side(self) -> Side:
        """The foot of the first step not committed."""
        return other_side(self.committed[-1].side) if self.committed else self.first


def depth_inside(obstacle: Obstacle, point: NDArray[np.float64]) -> float:
    """How deep [m] a point lies inside an obstacle's ground region (≤ 0 outside)."""
    core = obstacle.ground_shape()
    pt = Point(point)
    if core.geom_type == "Polygon":
        return float(core.exterior.distance(pt)) if core.contains(pt) else -float(core.distance(pt))
    return obstacle.ground_radius - float(core.distance(pt))


def request_of(
    scene: Scene,
    committed: Sequence[Footstep],
    config: PlannerConfig,
    previous_first: Side | None = None,
    previous: Request | None = None,
) -> Request:
    """Check and read a request.

    Args:
        scene: A scene with a stance goal.
        committed: Steps being executed (alternating feet).
        config: Planner parameters.
        previous_first: The first foot of the plan being replanned (kept when the scene does not say).
        previous: The previous call's request: its obstacle pieces are reused when the obstacles are
            the same (a goal that moves costs no geometry).

    Raises:
        SceneError: a hand goal, or committed steps that do not alternate / are too many.
        InfeasibleError: the goal is too far, or its stance centre lies deep inside an obstacle
            (the message names the obstacle).
    """
    if not isinstance(scene.goal, StanceGoal):
        raise SceneError("goal", "hand goals need the whole-body planner; give a stance goal {x, y, theta}")
    goal = scene.goal.pose
    mid = 0.5 * (scene.left[:2] + scene.right[:2])
    dist = float(np.linalg.norm(goal[:2] - mid))
    if dist > config.max_goal_distance:
        raise InfeasibleError(
            f"goal is {dist:.1f} m from the start stance; the planner plans at most "
            f"{config.max_goal_distance} m (PlannerConfig.max_goal_distance): give an intermediate goal"
        )
    b = config.bounds
    for k, o in enumerate(scene.obstacles):
        depth = depth_inside(o, goal[:2])
        if not isinstance(o, Bar) and depth > 0.5 * b.width_max:
            raise InfeasibleError(
                f"goal stance centre lies {depth:.2f} m inside obstacles[{k}] ({o.kind}); "
                f"no stance can straddle it: move the goal out of the obstacle"
            )
    committed = tuple(committed)
    if len(committed) >= config.max_steps:
        raise SceneError("committed", f"{len(committed)} committed steps; at most {config.max_steps - 1}")
    side = committed[0].side if committed else None
    for i, c in enumerate(committed):
        if c.side != side:
            raise SceneError(f"committed[{i}].side", f"expected {side}: committed steps alternate feet")
        side = other_side(c.side)
    if committed:
        first = committed[0].side
    elif scene.first:
        first = scene.first
    elif previous_first is not None:
        first = previous_first
    else:
        first = choose_first(scene.left, scene.right, goal)
    feet = {"left": scene.left, "right": scene.right}
    for c in committed:
        feet[c.side] = c.pose
    stance = midpose(feet["left"], feet["right"])
    crossed, kept = crossed_bars(scene.obstacles, mid, goal)
    if previous is not None and previous.kept == tuple(kept) and previous.scene.obstacles == scene.obstacles:
        pieces = list(previous.pieces)
    else:
        pieces = pieces_of(scene.obstacles, kept, config.capacity.vertices, config.margins.obstacle, config.margins.bar)
    return Request(
        scene,
        committed,
        first,
        scene.start_pose(other_side(first)),
        stance,
        goal,
        tuple(crossed),
        tuple(kept),
        tuple(pieces),
    )


def with_crossings(req: Request, bars: Sequence[int], config: PlannerConfig) -> Request:
    """``req`` crossing the bars ``bars`` (scene indices) instead of those on the straight line; every
    other obstacle is kept away (e.g. the crossings a global search chose).

    Raises:
        SceneError: an index is not a bar of the scene.
    """
    obstacles = req.scene.obstacles
    if tuple(sorted(bars)) == tuple(sorted(c.obstacle for c in req.crossed)):
        return req
    crossed = []
    for k in bars:
        o = obstacles[k] if 0 <= k < len(obstacles) else None
        if not isinstance(o, Bar):
            raise SceneError(f"obstacles[{k}]", "is not a bar: only bars are stepped over")
        crossed.append(crossing(o, k, req.goal))
    kept = tuple(k for k in range(len(obstacles)) if k not in set(bars))
    pieces = pieces_of(obstacles, kept, config.capacity.vertices, config.margins.obstacle, config.margins.bar)
    return replace(req, crossed=tuple(crossed), kept=kept, pieces=tuple(pieces))


def unwrap_goal(goal: NDArray[np.float64], heading: float) -> NDArray[np.float64]:
    """The goal with its heading taken the short way from ``heading`` [rad]."""
    return np.array([goal[0], goal[1], heading + wrap_angle(float(goal[2]) - heading)])


def sides_of(first: Side, n: int) -> tuple[Side, ...]:
    """Sides of ``n`` steps alternating from ``first``."""
    out, s = [], first
    for _ in range(n):
        out.append(s)
        s = other_side(s)
    return tuple(out)


def extended(P: NDArray[np.float64], n: int, support: NDArray[np.float64]) -> NDArray[np.float64]:
    """The poses ``P`` (m×3, [m, m, rad]) cut or extended to ``n``: extra steps step in place (they repeat the
    last stance, ``p_{m-2}, p_{m-1}, …``, as the parked steps do), so the final stance stays where it was;
    ``support`` (the start support foot's pose) stands for ``p_{m-2}`` when ``m < 2``."""
    m = len(P)
    if n <= m:
        return P[:n].copy()
    a = P[m - 2] if m >= 2 else np.asarray(support, dtype=float)
    extra = [a if k % 2 == 0 else P[m - 1] for k in range(n - m)]
    return np.vstack([P, np.array(extra)])


def formulation(
    req: Request,
    config: PlannerConfig,
    cap: Capacity,
    n: int,
    seed: NDArray[np.float64],
    goal: NDArray[np.float64],
    bar_sides: Sequence[NDArray[np.float64]] = (),
    strides: Sequence[int] = (),
    pins: Mapping[int, NDArray[np.float64]] | None = None,
    slot_poses: NDArray[np.float64] | None = None,
    previous: Formulation | None = None,
) -> Formulation:
    """The numbers of one solve of ``n`` active steps in capacity ``cap``.

    Args:
        req: The request.
        config: Planner parameters.
        cap: Capacity.
        n: Active steps (committed included).
        seed: Seed poses of the active steps (n×3), committed first.
        goal: Goal stance with its heading unwrapped (:func:`unwrap_goal`).
        bar_sides: Per crossed bar, the side of each active step (n,).
        strides: Per crossed bar, its stride step.
        pins: Steps pinned to a pose (Algorithm 1).
        slot_poses: Poses to fill the obstacle slots from (default: ``seed``).
        previous: The formulation of the solve being warm-started (its pieces keep their slots).
    """
    N = cap.steps
    sides = sides_of(req.first, N)
    b = config.bounds
    prev = None
    if previous is not None and previous.cap == cap:
        prev = SlotAssignment(
            previous.slots, previous.slot_active, previous.slot_margin, previous.slot_obstacle, previous.slot_piece
        )
    same = previous is not None and previous.scene.obstacles == req.scene.obstacles
    slots = assign(cap, seed if slot_poses is None else slot_poses, n, req.pieces, config.slot_radius, prev, same)
    long_steps = frozenset(strides)
    dx_max: dict[int, float] = {}
    for j in strides:
        for i in (j + 1,) if pins else (j - 1, j + 1):
            if 0 <= i < n:
                dx_max[i] = b.dx_max_beside_bar
    bars = []
    for c, sig, j in zip(req.crossed, bar_sides, strides, strict=True):
        full = np.full(N, c.goal_side)
        full[: len(sig)] = sig
        bars.append(BarCrossing(c.obstacle, c.point, c.normal, c.radius, c.goal_side, full, j))
    return Formulation(
        cap=cap,
        scene=req.scene,
        foot=req.scene.foot,
        n=n,
        sides=sides,
        support=req.support,
        committed=req.committed_poses,
        goal=goal,
        slots=slots.values,
        slot_active=slots.active,
        slot_margin=slots.margin,
        slot_obstacle=slots.obstacle,
        slot_piece=slots.piece,
        bars=tuple(bars),
        long_steps=long_steps,
        step_dx_max=dx_max,
        pins=_unwrapped_pins(pins or {}, seed),
        seed=np.asarray(seed, dtype=float).reshape(-1, 3)[:n].copy(),
    )


def _unwrapped_pins(
    pins: Mapping[int, NDArray[np.float64]], seed: NDArray[np.float64]
) -> dict[int, NDArray[np.float64]]:
    """Pin targets with their headings taken the short way from the seed's (the chain does not wrap)."""
    S = np.asarray(seed, dtype=float).reshape(-1, 3)
    out = {}
    for i, t in pins.items():
        t = np.asarray(t, dtype=float).copy()
        if 0 <= i < len(S):
            t[2] = S[i, 2] + wrap_angle(float(t[2] - S[i, 2]))
        out[i] = t
    return out
