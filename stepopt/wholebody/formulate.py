"""Formulate and seed a whole-body solve: a hand request as the numbers of the footstep and body terms.

:func:`hand_request` checks a hand-goal scene and reads what does not depend on the step count
(first foot, start support, the obstacles as footstep slot pieces, the boxes nearest to the
target for the body's box slots). :func:`formulation` gives, for a capacity, an active step
count and seed poses, the footstep :class:`~stepopt.nlp.formulation.Formulation` (obstacle
slots filled near the seed) and the :class:`~stepopt.wholebody.term.BodyFormulation` (the
final stance's reference foot, the target, the boxes). :func:`stance_goal` is the cold seed's
stance, from which the target is roughly in reach; :func:`shifted` the warm seed.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.step import Side, other_side
from stepopt.geometry.obstacles import Bar, Box
from stepopt.geometry.se2 import wrap_angle
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.slots import Piece, SlotAssignment, assign, pieces_of
from stepopt.planner.formulate import sides_of
from stepopt.scene import HandGoal, Scene
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.term import BodyFormulation


@dataclass(frozen=True)
class HandRequest:
    """A hand-goal planning call, read once.

    Attributes:
        scene: The scene.
        target: Hand target [m].
        hand: The grasping hand.
        first: The foot that moves first.
        support: Pose of the start support foot (the other one) [m, rad].
        frozen: Joint angles the posture is held at [rad] (``None``: free).
        pieces: The obstacles as footstep slot pieces.
        boxes: Every box of the scene (checked exactly).
        slot_boxes: The boxes in the body's box slots (nearest to the target first).
    """

    scene: Scene
    target: NDArray[np.float64]
    hand: Side
    first: Side
    support: NDArray[np.float64]
    frozen: NDArray[np.float64] | None
    pieces: tuple[Piece, ...]
    boxes: tuple[Box, ...]
    slot_boxes: tuple[Box, ...]


def hand_goal_of(scene: Scene, config: WholeBodyConfig) -> HandGoal:
    """The scene's hand goal, checked.

    Raises:
        SceneError: not a hand goal, or a bar is in the scene.
        InfeasibleError: the target is below the reachable height.
    """
    goal = scene.goal
    if not isinstance(goal, HandGoal):
        raise SceneError("goal", 'the whole-body planner needs a hand goal {"hand": [x, y, z], "side"}')
    if any(isinstance(o, Bar) for o in scene.obstacles):
        raise SceneError(
            "obstacles",
            "bars are not supported by the whole-body planner yet; plan the crossing with the footstep planner first",
        )
    if goal.point[2] < config.reach_min_height:
        raise InfeasibleError(
            f"hand target at z = {goal.point[2]:.2f} m is below the reachable height {config.reach_min_height} m"
        )
    return goal


def hand_request(
    scene: Scene,
    config: WholeBodyConfig,
    first: Side,
    frozen: NDArray[np.float64] | None,
    previous: HandRequest | None = None,
) -> HandRequest:
    """Read a checked hand-goal scene (:func:`hand_goal_of`); the obstacle pieces of ``previous`` are reused
    when the obstacles are the same."""
    goal = hand_goal_of(scene, config)
    target = np.asarray(goal.point, dtype=float)
    fs = config.footsteps
    if previous is not None and previous.scene.obstacles == scene.obstacles:
        pieces = previous.pieces
    else:
        pieces = tuple(
            pieces_of(
                scene.obstacles, range(len(scene.obstacles)), fs.capacity.vertices, fs.margins.obstacle, fs.margins.bar
            )
        )
    boxes = tuple(o for o in scene.obstacles if isinstance(o, Box))
    near = sorted(boxes, key=lambda b: float(np.hypot(b.x - target[0], b.y - target[1])))
    return HandRequest(
        scene,
        target,
        goal.side,
        first,
        scene.start_pose(other_side(first)),
        frozen,
        pieces,
        boxes,
        tuple(near[: config.capacity.boxes]),
    )


def reference_foot(first: Side, n: int) -> Side:
    """Foot of footprint ``A = p_{n-2}`` of an ``n``-step plan starting with ``first`` (the start support
    when ``n = 1``)."""
    last = first if n % 2 == 1 else other_side(first)
    return other_side(last)


def formulation(
    req: HandRequest,
    config: WholeBodyConfig,
    cap: Capacity,
    n: int,
    seed: NDArray[np.float64],
    goal: NDArray[np.float64],
    previous: Formulation | None = None,
) -> tuple[Formulation, BodyFormulation]:
    """The numbers of one whole-body solve of ``n`` active steps in capacity ``cap``.

    Args:
        req: The request.
        config: Whole-body parameters.
        cap: Footstep capacity.
        n: Active steps.
        seed: Seed poses of the active steps (n×3).
        goal: The seed's stance goal ``(x, y, θ)`` (read by no built-in term; user terms may).
        previous: The formulation of the solve being warm-started (its obstacle pieces keep their slots).
    """
    fs = config.footsteps
    prev = None
    if previous is not None and previous.cap == cap:
        prev = SlotAssignment(
            previous.slots, previous.slot_active, previous.slot_margin, previous.slot_obstacle, previous.slot_piece
        )
    same = previous is not None and previous.scene.obstacles == req.scene.obstacles
    slots = assign(cap, seed, n, req.pieces, fs.slot_radius, prev, same)
    f = Formulation(
        cap=cap,
        scene=req.scene,
        foot=req.scene.foot,
        n=n,
        sides=sides_of(req.first, cap.steps),
        support=req.support,
        committed=np.zeros((0, 3)),
        goal=np.asarray(goal, dtype=float),
        slots=slots.values,
        slot_active=slots.active,
        slot_margin=slots.margin,
        slot_obstacle=slots.obstacle,
        slot_piece=slots.piece,
        seed=np.asarray(seed, dtype=float).reshape(-1, 3)[:n].copy(),
    )
    b = BodyFormulation(
        config.capacity, reference_foot(req.first, n), req.hand, req.target, req.slot_boxes, req.scene.foot, req.frozen
    )
    return f, b


def with_slots_from(
    f: Formulation, poses: NDArray[np.float64], req: HandRequest, config: WholeBodyConfig
) -> Formulation:
    """``f`` with its obstacle slots filled from ``poses`` (a solution)."""
    from dataclasses import replace

    prev = SlotAssignment(f.slots, f.slot_active, f.slot_margin, f.slot_obstacle, f.slot_piece)
    s = assign(f.cap, poses, f.n, req.pieces, config.footsteps.slot_radius, prev)
    return replace(
        f, slots=s.values, slot_active=s.active, slot_margin=s.margin, slot_obstacle=s.obstacle, slot_piece=s.piece
    )


def stance_goal(scene: Scene, target: NDArray[np.float64], side: Side, reach: float) -> NDArray[np.float64]:
    """A stance ``(x, y, θ)`` from which the target is roughly in reach (the cold seed only).

    Facing the target when it is more than 0.6 m away (else the start heading), the stance centre
    lies ``reach`` [m] behind the target and 0.2 m towards the grasping hand's side.
    """
    mid = 0.5 * (scene.left[:2] + scene.right[:2])
    th0 = scene.right[2] + 0.5 * wrap_angle(scene.left[2] - scene.right[2])
    d = target[:2] - mid
    th = math.atan2(d[1], d[0]) if np.linalg.norm(d) > 0.6 else th0
    lat = -0.2 if side == "right" else 0.2
    c, s = math.cos(th), math.sin(th)
    g = target[:2] - np.array([c * reach - s * lat, s * reach + c * lat])
    return np.array([g[0], g[1], th0 + wrap_angle(th - th0)])


def shifted(poses: NDArray[np.float64], delta: NDArray[np.float64]) -> NDArray[np.float64]:
    """Warm seed moved with the target: ``p_i ← p_i + min(1, i/(n-1)) Δ`` (``i = 1..n``).

    ``Δ`` is the horizontal displacement [m] of the target since the warm solution. The last two
    footprints (the final stance) move by the whole ``Δ``, so the posture, expressed in the frame of
    the last-but-one sole, puts the gripper on the new target; earlier steps take a linearly growing
    share (elastic band).
    """
    P = np.array(poses, dtype=float).reshape(-1, 3)
    n = len(P)
    if n < 2:
        return P
    share = np.minimum(1.0, np.arange(1, n + 1) / (n - 1))
    P[:, :2] += share[:, None] * np.asarray(delta, dtype=float)[None, :2]
    return P


def links_of(support: NDArray[np.float64], poses: NDArray[np.float64]) -> NDArray[np.float64]:
    """``q`` (3n) of the poses (n×3) chained from the start support."""
    return relative_parameters(support, poses)
