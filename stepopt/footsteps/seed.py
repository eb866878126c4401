"""An initial sequence for the footstep NLP from a search plan: what the planner's *seed* stage needs.

The search's plan is a feasible point of the NLP (every step inside the bounds and
couplings, every sole off the obstacles by the margins plus ``SearchParams.clearance``,
every footprint wholly on its side of each bar it strides over) that reaches the goal,
so seeding the NLP with it fixes the homotopy (which way round each obstacle) and the
step count. :func:`seed_from_search` turns it into the NLP's variables and layout:

- ``poses`` (n×3) and ``q`` (3n): the lifted footprint poses and the relative
  parameters ``q_i = p_{i-1}⁻¹ ⊕ p_i`` from the support sole, headings unwrapped along
  the chain (a turn of more than π stays one);
- for each bar strided over, its stride step ``j`` and the side ``σ_i`` of every
  footprint, in the planner's convention (normal ``n = (-d_y, d_x)`` of the bar direction
  ``d`` from ``(x0, y0)`` to ``(x1, y1)``; ``σ_i n·(c_i - a) > 0``): the NLP's
  ``long_steps`` are the strides, the steps beside them ``j ± 1`` are limited to
  ``dx_max_beside_bar``, and bars not strided over are obstacles to keep off;
- ``goal_heading``: the goal heading unwrapped where the plan reaches it (the NLP's
  goal term compares unwrapped angles).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.errors import InfeasibleError
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.search import SearchResult
from stepopt.footsteps.step import Side, other_side
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.se2 import wrap_angle
from stepopt.scene import Scene, StanceGoal


@dataclass(frozen=True)
class BarStride:
    """A bar the plan strides over: obstacle index, stride step ``j`` (0-based), and the side ``σ_i = ±1`` of
    every footprint ``i`` with respect to the bar's normal (``-1``/``+1`` before ``j``, the other from ``j`` on)."""

    obstacle: int
    step: int
    sides: NDArray[np.float64]


@dataclass(frozen=True)
class FootstepSeed:
    """The NLP's initial point and layout from a search plan (module docstring).

    Attributes:
        first: The foot of step 0.
        support: The start sole step 0 is made from ``(x, y, θ)``.
        poses: Footprint poses (n×3) [m, m, rad], headings unwrapped along the chain.
        q: Relative parameters (3n) ``q_i = p_{i-1}⁻¹ ⊕ p_i``.
        strides: Bars strided over.
        goal_heading: Goal heading unwrapped near the plan's final heading [rad].
    """

    first: Side
    support: NDArray[np.float64]
    poses: NDArray[np.float64]
    q: NDArray[np.float64]
    strides: tuple[BarStride, ...]
    goal_heading: float

    @property
    def n(self) -> int:
        """Number of steps."""
        return int(self.poses.shape[0])

    @property
    def long_steps(self) -> tuple[int, ...]:
        """Steps allowed the crossing reach ``dx_max_crossing`` (the NLP layout's ``long_steps``)."""
        return tuple(sorted(s.step for s in self.strides))

    @property
    def beside_steps(self) -> tuple[int, ...]:
        """Steps held to ``dx_max_beside_bar`` (the one before and the one after each stride)."""
        return tuple(sorted({i for s in self.strides for i in (s.step - 1, s.step + 1) if 0 <= i < self.n}))

    @property
    def x0(self) -> NDArray[np.float64]:
        """The NLP's primal start ``[q; poses]`` (6n)."""
        return np.concatenate([self.q, self.poses.reshape(-1)])


def seed_from_search(result: SearchResult, scene: Scene) -> FootstepSeed:
    """The :class:`FootstepSeed` of a ``found`` search result for ``scene``.

    Raises:
        InfeasibleError: the result is not ``found`` (its reason is passed on), or it has no step.
    """
    if result.status != "found":
        raise InfeasibleError(result.reason)
    if not result.footsteps:
        raise InfeasibleError("the start stance is already at the goal: nothing to seed")
    first = result.footsteps[0].side
    support = scene.start_pose(other_side(first)).astype(float)
    poses = np.array([f.pose for f in result.footsteps], dtype=float)
    q = relative_parameters(support, poses)
    strides = []
    for k, j in result.crossings:
        bar = scene.obstacles[k]
        assert isinstance(bar, Bar)
        a = np.array([bar.x0, bar.y0])
        d = np.array([bar.x1 - bar.x0, bar.y1 - bar.y0]) / bar.length
        nrm = np.array([-d[1], d[0]])
        before = float(np.sign((poses[j - 1, :2] - a) @ nrm))
        sides = np.where(np.arange(len(poses)) < j, before, -before).astype(float)
        strides.append(BarStride(k, j, sides))
    goal = scene.goal
    assert isinstance(goal, StanceGoal)
    th_end = poses[-2, 2] + 0.5 * wrap_angle(poses[-1, 2] - poses[-2, 2]) if len(poses) > 1 else poses[-1, 2]
    return FootstepSeed(first, support, poses, q, tuple(strides), float(th_end + wrap_angle(goal.theta - th_end)))
