"""Step schedule: when each step lifts off and lands, and which sole supports it.

Step ``i`` (the i-th footprint of the plan, 0-based) lifts off at ``lift_off[i]``
[s] and lands at ``touch_down[i] = lift_off[i] + T_ss,i``. Normally
``lift_off[0] = initial_double_support`` and

    lift_off[i] = touch_down[i-1] + T_ds(i-1, i)

with ``T_ss,i`` and ``T_ds`` from :meth:`GaitParams.single_support_for` and
:meth:`GaitParams.double_support_between` (``step_period`` per step, slower
around a step that crosses an obstacle). Its swing foot leaves the previous
footprint of the same side (or the start stance) and the other sole supports the robot.
"""

from __future__ import annotations

from dataclasses import dataclass
from enum import Enum

import numpy as np

from stepopt.walking.errors import WalkingError
from stepopt.walking.footprint import Footprint, Side, Stance, other_side
from stepopt.walking.gait import GaitParams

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
        single_support: Single-support (swing) duration of each step [s], (n,); default
            ``params.single_support_for(step.arc)``.
    """

    params: GaitParams
    start: Stance
    steps: tuple[Footprint, ...]
    lift_off: np.ndarray
    single_support: np.ndarray | None = None

    def __post_init__(self) -> None:
        lo = np.asarray(self.lift_off, dtype=float)
        ss = self.single_support
        if ss is None:
            ss = [self.params.single_support_for(f.arc) for f in self.steps]
        ss = np.asarray(ss, dtype=float)
        if lo.shape != (len(self.steps),) or ss.shape != lo.shape:
            raise WalkingError(f"schedule: {len(self.steps)} steps but {lo.size} lift-off times and "
                               f"{ss.size} single-support durations")
        if np.any(lo[1:] < lo[:-1] + ss[:-1] - _EPS):
            raise WalkingError("schedule: a step lifts off before the previous one has landed")
        object.__setattr__(self, "lift_off", lo)
        object.__setattr__(self, "single_support", ss)

    @classmethod
    def nominal(cls, params: GaitParams, start: Stance, steps: tuple[Footprint, ...]) -> Schedule:
        """``lift_off[0] = initial_double_support``, ``lift_off[i] = touch_down[i-1] + T_ds(i-1, i)``."""
        steps = tuple(steps)
        return cls(params, start, steps, chain_lift_offs(params, steps, params.initial_double_support))

    @property
    def n(self) -> int:
        """Number of steps."""
        return len(self.steps)

    @property
    def touch_down(self) -> np.ndarray:
        """Touch-down time of each step ``lift_off + T_ss,i`` [s], (n,)."""
        return self.lift_off + self.single_support

    def n_started(self, t: float) -> int:
        """Number of steps whose lift-off time is ``<= t`` [s] (they are committed)."""
        return int(np.searchsorted(self.lift_off, t + _EPS, side="right"))

    def foot_before(self, i: int, side: Side) -> Footprint:
        """Pose of the ``side`` sole before step ``i`` starts: its last footprint among steps < i."""
        for j in range(min(i, self.n) - 1, -1, -1):
            if self.steps[j].side == side:
                return self.steps[j]
        return self.start.foot(side)

    def support_foot(self, i: int) -> Footprint:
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


def chain_lift_offs(params: GaitParams, steps: tuple[Footprint, ...], first: float) -> np.ndarray:
    """Lift-off times [s] of ``steps``: ``first`` for ``steps[0]``, then
    ``lift_off[i] = lift_off[i-1] + T_ss,i-1 + T_ds(i-1, i)``.

    Args:
        params: Gait parameters (durations per step).
        steps: The steps, in order.
        first: Lift-off time of ``steps[0]`` [s].
    """
    lo = np.empty(len(steps))
    t = first
    for i, f in enumerate(steps):
        if i:
            prev = steps[i - 1]
            t += params.single_support_for(prev.arc) + params.double_support_between(prev.arc, f.arc)
        lo[i] = t
    return lo
