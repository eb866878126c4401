"""Step schedule: when each step lifts off and lands, and which sole supports it.

Step ``i`` (the i-th footprint of the plan, 0-based) lifts off at ``lift_off[i]``
[s] and lands at ``touch_down[i] = lift_off[i] + T_ss,i``. Normally
``lift_off[0] = initial_double_support`` and

    lift_off[i] = touch_down[i-1] + T_ds(i-1, i)

with ``T_ss,i`` and ``T_ds`` from :meth:`GaitParams.single_support_of` and
:meth:`GaitParams.double_support_of` (``step_period`` per step, slower around a
step executed as a crossing step, ``crossing[i]``). Its swing foot leaves the
previous footprint of the same side (or the start stance) and the other sole
supports the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from stepopt.footsteps.step import Footstep, Side, other_side
from stepopt.walking.errors import WalkingError
from stepopt.walking.gait import GaitParams, SwingArc
from stepopt.walking.stance import Stance

_EPS = 1e-9  # [s] tolerance on time comparisons


class SupportPhase(str, Enum):
    """Which soles carry the robot: both, or only the left / right one."""

    DOUBLE = "double"
    LEFT = "left"
    RIGHT = "right"


@dataclass(frozen=True)
class Schedule:
    """Timing of a walk from ``start`` through ``steps``.

    Attributes:
        params: Gait parameters.
        start: Start stance.
        steps: Steps to take, sides alternating.
        lift_off: Lift-off time of each step [s], (n,), increasing; each lift-off is after
            the previous touch-down.
        crossing: Which steps are executed as steps over an obstacle (slower, ZMP rolling
            forward, CoM lowered), (n,) bool; default ``params.is_crossing(arcs[i])``.
            Kept apart from the arcs so a replan can keep the timing of a step the
            preview controller has already acted on.
        arcs: Swing-arc override of each step (e.g. a high arc over a bar), ``None`` for the
            gait's default arc; default: no override.
    """

    params: GaitParams
    start: Stance
    steps: tuple[Footstep, ...]
    lift_off: np.ndarray
    crossing: np.ndarray | None = None
    arcs: tuple[SwingArc | None, ...] | None = None

    def __post_init__(self) -> None:
        lo = np.asarray(self.lift_off, dtype=float)
        arcs = tuple(self.arcs) if self.arcs is not None else (None,) * len(self.steps)
        if len(arcs) != len(self.steps):
            raise WalkingError(f"schedule: {len(self.steps)} steps but {len(arcs)} swing arcs")
        object.__setattr__(self, "arcs", arcs)
        given = self.crossing
        cr = np.asarray([self.params.is_crossing(a) for a in arcs] if given is None else given, dtype=bool)
        if lo.shape != (len(self.steps),) or cr.shape != lo.shape:
            raise WalkingError(
                f"schedule: {len(self.steps)} steps but {lo.size} lift-off times and {cr.size} crossing flags"
            )
        object.__setattr__(self, "lift_off", lo)
        object.__setattr__(self, "crossing", cr)
        P = self.params
        # Derived, not dataclass fields (no constructor argument, not in eq/repr): declared for the type checker.
        self._single_support: np.ndarray
        self._touch_down: np.ndarray
        ss = np.where(cr, P.crossing_single_support, P.single_support)
        object.__setattr__(self, "_single_support", ss)
        object.__setattr__(self, "_touch_down", lo + ss)
        if np.any(lo[1:] < self._touch_down[:-1] - _EPS):
            raise WalkingError("schedule: a step lifts off before the previous one has landed")

    @classmethod
    def nominal(
        cls,
        params: GaitParams,
        start: Stance,
        steps: tuple[Footstep, ...],
        arcs: tuple[SwingArc | None, ...] | None = None,
    ) -> Schedule:
        """``lift_off[0] = initial_double_support``, ``lift_off[i] = touch_down[i-1] + T_ds(i-1, i)``."""
        steps = tuple(steps)
        arcs = tuple(arcs) if arcs is not None else (None,) * len(steps)
        crossing = np.array([params.is_crossing(a) for a in arcs], dtype=bool)
        return cls(
            params, start, steps, chain_lift_offs(params, crossing, params.initial_double_support), crossing, arcs
        )

    def arc(self, i: int) -> SwingArc:
        """Swing arc of step ``i``: its override or the gait's default arc."""
        assert self.arcs is not None
        return self.arcs[i] or self.params.default_arc

    @property
    def single_support(self) -> np.ndarray:
        """Single-support (swing) duration ``T_ss,i`` of each step [s], (n,)."""
        return self._single_support

    @property
    def n(self) -> int:
        """Number of steps."""
        return len(self.steps)

    @property
    def touch_down(self) -> np.ndarray:
        """Touch-down time of each step ``lift_off + T_ss,i`` [s], (n,)."""
        return self._touch_down

    def n_started(self, t: float) -> int:
        """Number of steps whose lift-off time is ``<= t`` [s] (they are committed)."""
        return int(np.searchsorted(self.lift_off, t + _EPS, side="right"))

    def foot_before(self, i: int, side: Side) -> Footstep:
        """Pose of the ``side`` sole before step ``i`` starts: its last footprint among steps < i."""
        for j in range(min(i, self.n) - 1, -1, -1):
            if self.steps[j].side == side:
                return self.steps[j]
        return self.start.foot(side)

    def support_foot(self, i: int) -> Footstep:
        """Sole that supports the robot while step ``i`` swings."""
        return self.foot_before(i, other_side(self.steps[i].side))

    @property
    def final_stance(self) -> Stance:
        """Stance after the last step."""
        return Stance(self.foot_before(self.n, "left"), self.foot_before(self.n, "right"))

    @property
    def last_touch_down(self) -> float:
        """Touch-down of the last step [s]; 0 if there is no step."""
        return float(self.touch_down[-1]) if self.n else 0.0

    def swinging(self, t: float) -> int:
        """Index of the step in single support at ``t`` [s] (lift-off <= t < touch-down), else -1."""
        i = self.n_started(t) - 1
        if i >= 0 and t < self.touch_down[i] - _EPS:
            return i
        return -1

    def phase(self, t: float) -> SupportPhase:
        """Support phase at ``t`` [s]."""
        i = self.swinging(t)
        if i < 0:
            return SupportPhase.DOUBLE
        return SupportPhase(other_side(self.steps[i].side))


def chain_lift_offs(params: GaitParams, crossing: np.ndarray, first: float) -> np.ndarray:
    """Lift-off times [s] of steps with crossing flags ``crossing`` (n,): ``first`` for the
    first one, then ``lift_off[i] = lift_off[i-1] + T_ss,i-1 + T_ds(i-1, i)``."""
    lo = np.empty(len(crossing))
    t = first
    for i in range(len(crossing)):
        if i:
            a, b = bool(crossing[i - 1]), bool(crossing[i])
            t += params.single_support_of(a) + params.double_support_of(a, b)
        lo[i] = t
    return lo
