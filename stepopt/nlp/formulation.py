"""A planning request as numbers: what every term packs its parameters, bounds and checks from.

The planner's *formulate* stage (:mod:`stepopt.planner.formulate`) turns a scene, the
committed steps and a seed into a :class:`Formulation`; terms read it and never the
scene's JSON. Nothing here is symbolic.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.chain import chain_poses
from stepopt.footsteps.step import Footstep, Side
from stepopt.geometry.footprint import FootSize
from stepopt.nlp.capacity import Capacity
from stepopt.scene import Scene


@dataclass(frozen=True)
class BarCrossing:
    """A bar the plan steps over, in its slot.

    Attributes:
        obstacle: Index of the bar in the scene's obstacles.
        point: A point ``a`` of the bar's axis [m].
        normal: Unit normal ``n`` of the axis (towards the goal side when ``goal_side = 1``).
        radius: Bar radius ``ρ`` [m].
        goal_side: ``σ_g``: the side (``±1`` along ``n``) of the goal; the start is on ``-σ_g``.
        sides: Side ``σ_i`` of every step slot (N values, ``±1``).
        step: The step that strides over the bar: steps ``< step`` are on the start side.
    """

    obstacle: int
    point: NDArray[np.float64]
    normal: NDArray[np.float64]
    radius: float
    goal_side: float
    sides: NDArray[np.float64]
    step: int


@dataclass(frozen=True)
class Formulation:
    """One solve's numbers.

    Attributes:
        cap: Capacity of the NLP it is packed for.
        scene: The scene (for the exact checks).
        foot: Sole rectangle.
        n: Active steps (committed ones included); slots ``n … N-1`` are parked.
        sides: Side of every step slot (N), alternating.
        support: Pose of the start support foot ``p0`` [m, rad].
        committed: World poses (k, 3) of the committed steps (the first ``k``, held fixed).
        goal: Goal stance ``(x, y, θ)``, θ unwrapped near the plan's heading.
        slots: Obstacle slot values (N, K, 4M+1): the obstacles near each step.
        slot_active: Which slots hold an obstacle (N, K).
        slot_margin: Clearance of each slot's obstacle [m] (N, K).
        slot_obstacle: Scene index of each slot's obstacle, -1 for an empty one (N, K).
        slot_piece: Which obstacle piece each slot holds, -1 for an empty one (N, K) (kept by a warm
            start, so the slots keep their pieces and the multipliers their rows).
        bars: The bars crossed (at most ``cap.bars``).
        long_steps: Steps allowed the longer crossing stride ``dx_max_crossing``.
        step_dx_max: Tighter forward bound of some steps (beside a bar) [m].
        pins: Steps pinned to a world pose (Algorithm 1): step -> pose [m, rad].
        seed: Poses (n×3) of the active steps the solve starts from.
        extra: Values that user terms read (name -> anything), e.g. a point to face.
    """

    cap: Capacity
    scene: Scene
    foot: FootSize
    n: int
    sides: tuple[Side, ...]
    support: NDArray[np.float64]
    committed: NDArray[np.float64]
    goal: NDArray[np.float64]
    slots: NDArray[np.float64]
    slot_active: NDArray[np.bool_]
    slot_margin: NDArray[np.float64]
    slot_obstacle: NDArray[np.int_]
    slot_piece: NDArray[np.int_]
    bars: tuple[BarCrossing, ...] = ()
    long_steps: frozenset[int] = frozenset()
    step_dx_max: Mapping[int, float] = field(default_factory=dict)
    pins: Mapping[int, NDArray[np.float64]] = field(default_factory=dict)
    seed: NDArray[np.float64] = field(default_factory=lambda: np.zeros((0, 3)))
    extra: Mapping[str, object] = field(default_factory=dict)

    @property
    def k(self) -> int:
        """Number of committed steps."""
        return len(self.committed)

    @property
    def side_signs(self) -> NDArray[np.float64]:
        """``σ_i`` (N): +1 left, -1 right."""
        return np.array([1.0 if s == "left" else -1.0 for s in self.sides])

    def active(self) -> NDArray[np.bool_]:
        """Which step slots are active (N)."""
        return np.arange(self.cap.steps) < self.n

    def q_free(self) -> NDArray[np.bool_]:
        """Steps whose link ``q_i`` is free (N): active and not committed."""
        i = np.arange(self.cap.steps)
        return (i >= self.k) & (i < self.n)

    def p_free(self) -> NDArray[np.bool_]:
        """Steps whose pose ``p_i`` is free (N): active, not committed, not pinned."""
        free = self.q_free()
        for i in self.pins:
            if 0 <= i < self.cap.steps:
                free[i] = False
        return free

    def parked_poses(self) -> NDArray[np.float64]:
        """Poses (N×3) the solve starts from and fixes: the seed, the committed poses, the pins, and the
        parked steps ``i ≥ n`` repeating the final stance ``p_{n-2}, p_{n-1}``."""
        N, n = self.cap.steps, self.n
        P = np.zeros((N, 3))
        P[:n] = self.seed
        P[: self.k] = self.committed
        for i, t in self.pins.items():
            if self.k <= i < n:
                P[i] = t
        a = P[n - 2] if n >= 2 else np.asarray(self.support, dtype=float)
        b = P[n - 1]
        for i in range(n, N):
            P[i] = a if (i - n) % 2 == 0 else b
        return P

    def poses_of(self, x: NDArray[np.float64]) -> NDArray[np.float64]:
        """World poses (N×3) of a solution ``x = (q, p, …)``: the chain of its ``q``."""
        N = self.cap.steps
        return chain_poses(self.support, np.asarray(x, dtype=float)[: 3 * N])

    def footsteps(self, x: NDArray[np.float64]) -> list[Footstep]:
        """The active footsteps of a solution ``x`` (the committed ones exactly as given, not recomputed)."""
        P = self.poses_of(x)
        P[: self.k] = self.committed
        return [Footstep(self.sides[i], float(P[i, 0]), float(P[i, 1]), float(P[i, 2])) for i in range(self.n)]
