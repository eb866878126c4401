"""Stepping over bars: which bars a walk crosses, which steps land on which side, and Algorithm 1.

A bar lying across the straight way from the start stance to the goal is *crossed*: the
plan strides over it with one step, every footprint wholly on one side. :func:`crossed_bars`
finds them; :func:`assign_sides` decides, for a laid sequence, the first step on the goal
side (the stride) and pushes the laid footprints off the bar.

The paper's Algorithm 1: once a plan exists, the two steps on either side of the stride
are held fixed relative to the bar, ``x0`` in the bar frame ``T_{y0}`` at plan time; when
the bar moves to ``T_y``, their targets follow, ``x = T_y ⊕ T_{y0}⁻¹ ⊕ x0`` (for a pure
translation ``x0 + y - y0``), and the rest is re-solved (:func:`anchor`, :func:`pin_targets`).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import LineString

from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Bar, Obstacle
from stepopt.geometry.se2 import compose, relative


@dataclass(frozen=True)
class CrossedBar:
    """A bar the walk steps over.

    Attributes:
        obstacle: Its index in the scene's obstacles.
        point: Axis point ``a`` (its first end) [m].
        normal: Unit normal ``n`` of the axis [m].
        radius: Bar radius [m].
        goal_side: ``σ_g = sign(n·(goal - a))``; the start is on ``-σ_g``.
    """

    obstacle: int
    point: NDArray[np.float64]
    normal: NDArray[np.float64]
    radius: float
    goal_side: float


def crossed_bars(
    obstacles: Sequence[Obstacle], start: NDArray[np.float64], goal: NDArray[np.float64]
) -> tuple[list[CrossedBar], list[int]]:
    """Bars across the segment from the start stance ``start`` to the goal ``goal`` [m] are crossed;
    every other obstacle (index) is kept away. Returns ``(crossed, kept)``."""
    line = LineString([np.asarray(start, float)[:2], np.asarray(goal, float)[:2]])
    crossed: list[CrossedBar] = []
    kept: list[int] = []
    for k, o in enumerate(obstacles):
        if isinstance(o, Bar) and line.intersects(o.ground_shape()):
            crossed.append(crossing(o, k, goal))
        else:
            kept.append(k)
    return crossed, kept


def crossing(bar: Bar, obstacle: int, goal: NDArray[np.float64]) -> CrossedBar:
    """The crossing of ``bar`` (scene index ``obstacle``) by a walk to ``goal`` [m]: its axis and the goal's side."""
    a = np.array([bar.x0, bar.y0])
    d = np.array([bar.x1 - bar.x0, bar.y1 - bar.y0]) / bar.length
    n = np.array([-d[1], d[0]])
    sg = 1.0 if float(n @ (np.asarray(goal, float)[:2] - a)) > 0 else -1.0
    return CrossedBar(obstacle, a, n, bar.radius, sg)


def assign_sides(
    crossed: Sequence[CrossedBar], poses: NDArray[np.float64], k: int, half_length: float, clearance: float
) -> tuple[list[NDArray[np.float64]], list[int], NDArray[np.float64]]:
    """The side of every step for each crossed bar, the stride step of each, and the poses pushed off it.

    The stride ``j`` is the first laid step on the goal side (at least the first uncommitted one,
    and neither the first nor the last of the plan); steps before it are on the start side.
    A laid footprint of an uncommitted step closer to the bar's line than
    ``radius + clearance + half_length`` is pushed out along the normal, to its side.

    Args:
        crossed: The crossed bars.
        poses: Laid poses (n×3) [m, rad], committed steps first.
        k: Number of committed steps.
        half_length: Half the sole length [m].
        clearance: Extra room between the sole and the bar [m].

    Returns:
        ``(sides, strides, poses)``: per bar the side ``±1`` of each step (n,), the stride step,
        and the pushed poses.
    """
    n = len(poses)
    poses = np.array(poses, dtype=float)
    sides: list[NDArray[np.float64]] = []
    strides: list[int] = []
    for c in crossed:
        side = np.sign((poses[:, :2] - c.point) @ c.normal)
        after = np.nonzero(side == c.goal_side)[0]
        j = int(after[0]) if after.size else n - 2
        j = min(max(j, k, 1), n - 2) if n >= 3 else max(n - 1, k)
        sig = np.where(np.arange(n) < j, -c.goal_side, c.goal_side).astype(float)
        room = c.radius + clearance + half_length
        for i in range(k, n):
            s = float((poses[i, :2] - c.point) @ c.normal) * sig[i]
            if s < room:
                poses[i, :2] += (room - s) * sig[i] * c.normal
        sides.append(sig)
        strides.append(j)
    return sides, strides, poses


@dataclass(frozen=True)
class Anchor:
    """Algorithm 1's ``x0`` and ``y0`` for one bar: its pose at plan time and the crossing steps in its frame.

    Attributes:
        obstacle: The bar's index in the scene.
        bar_pose: ``T_{y0}``: the bar frame ``(x, y, θ)`` when the plan was made.
        steps: ``(step index, pose in the bar frame)`` of the steps beside the stride.
    """

    obstacle: int
    bar_pose: NDArray[np.float64]
    steps: tuple[tuple[int, NDArray[np.float64]], ...]


def anchor(bar: Bar, obstacle: int, stride: int, steps: Sequence[Footstep]) -> Anchor:
    """The anchor of the steps ``stride - 1`` and ``stride`` (those beside the bar) in ``bar``'s frame."""
    pose = bar.pose
    pair = [i for i in (stride - 1, stride) if 0 <= i < len(steps)]
    return Anchor(obstacle, pose, tuple((i, relative(pose, steps[i].pose)) for i in pair))


def pin_targets(a: Anchor, bar: Bar, k: int) -> dict[int, NDArray[np.float64]]:
    """World targets of the anchored steps that have not started (index ``≥ k``) for the bar now:
    ``x = T_y ⊕ x0`` (``x0`` already in the bar frame of plan time)."""
    return {i: compose(bar.pose, rel) for i, rel in a.steps if i >= k}
