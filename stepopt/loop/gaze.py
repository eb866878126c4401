"""Where the head looks while walking: at what perception tracks, so the cameras keep it in view.

With the neck at 0 the head cameras (vertical field of view 60°, 1.4 m up) see the
floor only beyond 2.4 m; a bar 1 m ahead, or a ball on the floor, would leave the image.
The walking controller's gaze task (:meth:`~stepopt.control.WalkingController.set_gaze_target`,
priority below the grippers, above the posture) turns the neck toward a point:

- a hand goal: the ball, the goal's point (its latest perceived place), all the way
  through the reach;
- a bar: while a crossing step has not lifted off, the point of the bar's axis
  nearest to the middle of that step's swing, ``m = (p_before + p_landing) / 2``,
  projected on the axis (at the axis height ``r``): where the foot will cross it;
- otherwise nothing (the task is removed and the posture brings the neck back).

Once the crossing steps have lifted off, a new estimate of the bar could not move them
any more (:func:`bar_ahead` is also what decides whether bar estimates still go to the
planner).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.geometry.obstacles import Bar
from stepopt.scene import HandGoal, Scene
from stepopt.walking.schedule import Schedule


@dataclass(frozen=True)
class BarAhead:
    """The bar the next crossing step swings over.

    Attributes:
        index: Its index in the scene's obstacles.
        bar: The bar (as the loop knows it).
        step: Index of the crossing step (not lifted off yet).
        point: Point of the axis nearest the middle of that step's swing, at the axis height [m].
    """

    index: int
    bar: Bar
    step: int
    point: NDArray[np.float64]


def _nearest_on_segment(bar: Bar, p: NDArray[np.float64]) -> tuple[NDArray[np.float64], float]:
    """``(point, distance)`` of the axis point nearest to the ground point ``p`` [m]."""
    a, b = np.array([bar.x0, bar.y0]), np.array([bar.x1, bar.y1])
    d = b - a
    s = float(np.clip((p - a) @ d / max(float(d @ d), 1e-12), 0.0, 1.0))
    q = a + s * d
    return q, float(np.linalg.norm(p - q))


def bar_ahead(scene: Scene, schedule: Schedule, t: float) -> BarAhead | None:
    """The bar of the first crossing step that has not lifted off at ``t`` [s], or ``None``."""
    bars = [(k, o) for k, o in enumerate(scene.obstacles) if isinstance(o, Bar)]
    if not bars or schedule.crossing is None:
        return None
    for i in range(schedule.n_started(t), schedule.n):
        if not schedule.crossing[i]:
            continue
        f = schedule.steps[i]
        before = schedule.foot_before(i, f.side)
        mid = 0.5 * (np.array([before.x, before.y]) + np.array([f.x, f.y]))
        k, bar = min(bars, key=lambda kb: _nearest_on_segment(kb[1], mid)[1])
        q, _ = _nearest_on_segment(bar, mid)
        return BarAhead(k, bar, i, np.array([q[0], q[1], bar.radius]))
    return None


def gaze_target(scene: Scene, schedule: Schedule, t: float) -> NDArray[np.float64] | None:
    """The point [m] the head camera should look at at ``t`` [s] (module docstring), or ``None``."""
    if isinstance(scene.goal, HandGoal):
        return np.asarray(scene.goal.point, dtype=float)
    ahead = bar_ahead(scene, schedule, t)
    return None if ahead is None else ahead.point
