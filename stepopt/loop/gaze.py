"""Where the head looks while walking: at what perception tracks, so the cameras keep it in view.

With the neck at 0 the head cameras (vertical field of view 60°, 1.4 m up) see the
floor only beyond 2.4 m; a bar 1 m ahead, or a ball on the floor, would leave the image.
The walking controller's gaze task (:meth:`~stepopt.control.WalkingController.set_gaze_target`,
priority below the grippers, above the posture) turns the neck toward a point:

- a hand goal: the ball, the goal's point (its latest perceived place), until the reach
  starts. During the reach the higher tasks need the neck: bending to a ball on the floor
  (chest pitch on its stop) they tilt the head up and back; a gaze holding it pitched down
  put the head's mass forward, the soles slid 10 cm and the hand ended 19 cm from the ball
  (``sim_grasp_ground``, ground truth, gaze on: ZMP inside 94 %);
- a bar: while a crossing step has not lifted off, the point of the bar's axis
  nearest to the middle of that step's swing, ``m = (p_before + p_landing) / 2``,
  projected on the axis (at the axis height ``r``): where the foot will cross it;
- otherwise nothing (the task is removed and the posture brings the neck back).

Once the crossing steps have lifted off, a new estimate of the bar could not move them
any more (:func:`bar_ahead` is also what decides whether bar estimates still go to the
planner).

**Reachable targets.** A point that needs the neck beyond its limits (a bar 0.8 m ahead is
59° below the horizon, the neck pitches 45°; a ball beside the hand during a reach is past the
yaw stop) kept the neck on its stop every cycle, and the stack of tasks re-solved each cycle for
the saturated joint in every level that uses the neck (about 6 solves per cycle, +0.65 ms of a
5 ms period). :func:`reachable` turns such a target, as seen from the chest (the neck's base),
to the nearest direction the neck can reach.
"""

from __future__ import annotations

import math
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


@dataclass(frozen=True)
class NeckLimits:
    """The angles the gaze can reach [rad]: neck pitch (positive looks down) and yaw ranges, with a margin."""

    pitch: tuple[float, float]
    yaw: tuple[float, float]
    margin: float = 0.08
    min_horizontal: float = 0.3


def reachable(
    target: NDArray[np.float64], camera: NDArray[np.float64], R_neck: NDArray[np.float64], limits: NeckLimits
) -> NDArray[np.float64] | None:
    """``target`` [m] turned, if needed, to where the camera at ``camera`` [m] can look with the neck in ``limits``.

    ``R_neck`` is the orientation of the neck's base (the frame the neck yaw turns in: the chest's, so a
    bent or turned chest counts). With ``d = R_neckᵀ (target - camera)``, the bearing ``ψ = atan2(d_y, d_x)``
    and the depression ``β = atan2(-d_z, |d_xy|)`` are clipped to the ranges (less the margin) and the
    target is put at the same distance in the clipped direction. A target less than ``min_horizontal``
    from the camera horizontally (under the head: the bar while the foot crosses it), or behind the neck
    (``d_x <= 0``: the clipped bearing would flip between the two yaw stops), gives ``None``: nothing
    useful is in view there.
    """
    R = np.asarray(R_neck, dtype=float)
    d = R.T @ (np.asarray(target, dtype=float) - np.asarray(camera, dtype=float))
    horiz = float(math.hypot(d[0], d[1]))
    if horiz < limits.min_horizontal or d[0] <= 0.0:
        return None
    psi = math.atan2(d[1], d[0])
    beta = math.atan2(-d[2], horiz)
    m = limits.margin
    psi_c = min(max(psi, limits.yaw[0] + m), limits.yaw[1] - m)
    beta_c = min(max(beta, limits.pitch[0] + m), limits.pitch[1] - m)
    if psi_c == psi and beta_c == beta:
        return np.asarray(target, dtype=float)
    r = float(np.linalg.norm(d))
    u = np.array([math.cos(beta_c) * math.cos(psi_c), math.cos(beta_c) * math.sin(psi_c), -math.sin(beta_c)])
    return np.asarray(camera, dtype=float) + R @ (r * u)
