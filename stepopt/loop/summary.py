"""The summary of a simulated walk, computed from what the simulation measured.

:class:`SummaryRecorder` is fed one :class:`~stepopt.loop.observation.Observation`
per control cycle, the pattern generator's schedule, and the plan changes; at
the end :meth:`SummaryRecorder.summary` gives a :class:`Summary`:

- ``fell``: the robot fell (base frame below 0.5 m, or a link other than the
  soles touching the floor), with ``fall_reason`` and ``fall_time_s``;
- ``steps_executed``: steps that landed (touch-down time passed and the sole
  carries load);
- ``landing_error_max_m``: over the landed steps, the largest horizontal
  distance between the *measured* sole frame, once the step has landed and
  settled (``landing_delay_s`` after touch-down, or at the end of the run), and
  the footprint it was planned to land on (the committed footprint of that
  step); ``landing_yaw_error_max_rad`` likewise for the heading;
- ``sole_slip_max_m``: the largest horizontal drift of a standing, loaded sole
  from where it was when it settled (``landing_delay_s`` after its touch-down,
  or the start), i.e. slipping that the landing error does not see;
- ``zmp_in_support_ratio``: fraction of control cycles whose measured ZMP lies
  at least the sensor margin inside the support polygon of the soles in contact;
- ``grasp_error_m``: distance between the gripper frame measured in PyBullet and
  the ball's measured centre at the end, ``null`` without a hand goal;
- ``sim_time_s``, ``wall_time_s`` (the loop, replanning included; building the
  world and the first plan are ``setup_time_s``),
  ``real_time_factor = sim_time_s / wall_time_s``.

Extra fields: the goal error of the measured final stance, plan counts (received,
applied to steps not started, rejected because they changed a started step),
events applied, times the target was moved to the ball's measured place
(``retargets``) and reaches started again after a replan (``grasp_restarts``),
cycles with a link touching a bar or box, and the wall time of each part of the
control cycle (median, p99, max [ms]).

``bar_clearance_m``: the smallest distance between a landed sole (measured) and a bar
of the world (the true one; filled in by the simulation). With perception
(:mod:`stepopt.loop.perceived`): ``obstacles_perceived`` (obstacle updates sent to the
planner), ``perception`` (frames, rates, statuses, errors against the truth by range) and
``calibration`` (the extrinsic in use); ``null`` otherwise.
"""

from __future__ import annotations

import math
from dataclasses import asdict, dataclass, field
from typing import Any

import numpy as np

from stepopt.footsteps.step import Footstep
from stepopt.loop.observation import Observation
from stepopt.walking.schedule import Schedule


@dataclass(frozen=True)
class StepLanding:
    """One executed step: planned footprint versus measured sole after landing.

    Attributes:
        index: Step index in the walk.
        side: Foot.
        planned: Planned footprint ``(x, y, theta)`` [m, rad].
        measured: Measured sole frame ``(x, y, yaw)`` [m, rad].
        error_m: Horizontal distance between them [m].
        yaw_error_rad: Heading difference [rad].
        t: Time of the measurement [s].
    """

    index: int
    side: str
    planned: tuple[float, float, float]
    measured: tuple[float, float, float]
    error_m: float
    yaw_error_rad: float
    t: float


@dataclass(frozen=True)
class Timing:
    """Wall time [ms] of one part of the control cycle over the run: median, p99, max."""

    median_ms: float
    p99_ms: float
    max_ms: float

    @classmethod
    def of(cls, samples_s: list[float]) -> Timing | None:
        if not samples_s:
            return None
        a = 1e3 * np.asarray(samples_s)
        return cls(float(np.median(a)), float(np.percentile(a, 99)), float(a.max()))


@dataclass(frozen=True)
class Summary:
    """Result of one simulated run (see the module docstring for each field)."""

    fell: bool
    steps_executed: int
    landing_error_max_m: float | None
    zmp_in_support_ratio: float | None
    grasp_error_m: float | None
    sim_time_s: float
    wall_time_s: float
    real_time_factor: float
    fall_reason: str | None = None
    fall_time_s: float | None = None
    landing_yaw_error_max_rad: float | None = None
    sole_slip_max_m: float | None = None
    steps_planned: int = 0
    goal_error_m: float | None = None
    plans_received: int = 0
    plan_changes_applied: int = 0
    plan_changes_rejected: int = 0
    events_applied: int = 0
    obstacles_perceived: int = 0
    plan_errors: int = 0
    retargets: int = 0
    grasp_restarts: int = 0
    setup_time_s: float | None = None
    obstacle_contact_cycles: int = 0
    control_cycles: int = 0
    timing: dict[str, Timing | None] = field(default_factory=dict)
    landings: tuple[StepLanding, ...] = ()
    bar_clearance_m: float | None = None
    perception: dict[str, Any] | None = None
    calibration: dict[str, Any] | None = None

    def to_json(self) -> dict[str, Any]:
        """Plain JSON (NaN never appears: unknown values are ``null``)."""
        d = asdict(self)
        d["landings"] = [asdict(s) for s in self.landings]
        return _clean(d)


def _clean(x: Any) -> Any:
    if isinstance(x, dict):
        return {k: _clean(v) for k, v in x.items()}
    if isinstance(x, (list, tuple)):
        return [_clean(v) for v in x]
    if isinstance(x, float) and not math.isfinite(x):
        return None
    return x


class SummaryRecorder:
    """Accumulates per-cycle measurements into a :class:`Summary`.

    Args:
        landing_delay_s: A landed sole is measured this long after its touch-down [s]
            (the double support that follows, when the step is settled).
    """

    def __init__(self, landing_delay_s: float = 0.1) -> None:
        self.landing_delay_s = landing_delay_s
        self._cycles = 0
        self._inside = 0
        self._obstacle = 0
        self._landings: dict[int, StepLanding] = {}
        self._last: Observation | None = None
        self._fall: tuple[str, float] | None = None
        self.plans_received = 0
        self.plan_changes_applied = 0
        self.plan_changes_rejected = 0
        self.events_applied = 0
        self.obstacles_perceived = 0
        self.retargets = 0
        self._anchor: dict[str, np.ndarray | None] = {"left": None, "right": None}
        self._slip: float | None = None
        self.timings: dict[str, list[float]] = {}

    def time(self, name: str, seconds: float) -> None:
        """Record the wall time of one part of a cycle [s]."""
        self.timings.setdefault(name, []).append(seconds)

    @property
    def fell(self) -> bool:
        return self._fall is not None

    @property
    def fall_time(self) -> float | None:
        """Time the fall was detected [s], or ``None``."""
        return self._fall[1] if self._fall else None

    def record(self, m: Observation, schedule: Schedule) -> None:
        """Take one control cycle's measurement; land the steps whose landing time has come.

        The planned footprint of step ``i`` is ``schedule.steps[i]``: a step
        that has touched down was committed at lift-off and cannot change.
        """
        self._cycles += 1
        self._inside += int(m.zmp_in_support)
        self._obstacle += int(m.obstacle_contact)
        self._last = m
        if m.fall_reason is not None and self._fall is None:
            self._fall = (m.fall_reason, m.t)
        td = schedule.touch_down
        self._track_slip(m, schedule, td)
        for i in range(schedule.n):
            if i in self._landings or m.t < td[i] + self.landing_delay_s - 1e-9:
                continue
            self._land(i, schedule.steps[i], m)

    def _track_slip(self, m: Observation, schedule: Schedule, td: np.ndarray) -> None:
        """Drift of each standing, loaded sole from its place once settled (see ``sole_slip_max_m``)."""
        if self._fall is not None:
            return
        n_started = schedule.n_started(m.t)
        i = schedule.swinging(m.t)
        swinging = schedule.steps[i].side if i >= 0 else None
        for side in ("left", "right"):
            sole = m.sole(side)
            last = next((j for j in range(n_started - 1, -1, -1) if schedule.steps[j].side == side), None)
            settling = last is not None and m.t < td[last] + self.landing_delay_s - 1e-9
            if side == swinging or settling or not sole.in_contact:
                self._anchor[side] = None
                continue
            xy = sole.xy_yaw[:2]
            anchor = self._anchor[side]
            if anchor is None:
                self._anchor[side] = xy.copy()
            else:
                self._slip = max(self._slip or 0.0, float(np.linalg.norm(xy - anchor)))

    def _land(self, i: int, f: Footstep, m: Observation) -> None:
        sole = m.sole(f.side)
        x, y, yaw = sole.xy_yaw
        err = math.hypot(x - f.x, y - f.y)
        dyaw = abs(math.remainder(yaw - f.theta, 2.0 * math.pi))
        self._landings[i] = StepLanding(
            i, f.side, (f.x, f.y, f.theta), (float(x), float(y), float(yaw)), float(err), float(dyaw), m.t
        )

    def finish(self, schedule: Schedule) -> None:
        """Land the steps that touched down but whose settle time was not reached (the run ended)."""
        m = self._last
        if m is None or self._fall is not None:
            return
        td = schedule.touch_down
        for i in range(schedule.n):
            if i not in self._landings and m.t >= td[i] - 1e-9 and m.sole(schedule.steps[i].side).in_contact:
                self._land(i, schedule.steps[i], m)

    def summary(
        self,
        *,
        schedule: Schedule,
        sim_time_s: float,
        wall_time_s: float,
        grasp_error_m: float | None = None,
        goal_error_m: float | None = None,
        setup_time_s: float | None = None,
        plan_errors: int = 0,
        grasp_restarts: int = 0,
    ) -> Summary:
        """The summary of the run so far."""
        self.finish(schedule)
        landed = [self._landings[i] for i in sorted(self._landings)]
        if self._fall is not None:  # steps after the fall did not land
            landed = [s for s in landed if s.t <= self._fall[1]]
        return Summary(
            fell=self._fall is not None,
            steps_executed=len(landed),
            landing_error_max_m=max((s.error_m for s in landed), default=None),
            zmp_in_support_ratio=self._inside / self._cycles if self._cycles else None,
            grasp_error_m=grasp_error_m,
            sim_time_s=sim_time_s,
            wall_time_s=wall_time_s,
            real_time_factor=sim_time_s / wall_time_s if wall_time_s > 0 else math.inf,
            fall_reason=self._fall[0] if self._fall else None,
            fall_time_s=self._fall[1] if self._fall else None,
            landing_yaw_error_max_rad=max((s.yaw_error_rad for s in landed), default=None),
            sole_slip_max_m=self._slip,
            steps_planned=schedule.n,
            goal_error_m=goal_error_m,
            plans_received=self.plans_received,
            plan_changes_applied=self.plan_changes_applied,
            plan_changes_rejected=self.plan_changes_rejected,
            events_applied=self.events_applied,
            obstacles_perceived=self.obstacles_perceived,
            plan_errors=plan_errors,
            retargets=self.retargets,
            grasp_restarts=grasp_restarts,
            setup_time_s=setup_time_s,
            obstacle_contact_cycles=self._obstacle,
            control_cycles=self._cycles,
            timing={k: Timing.of(v) for k, v in self.timings.items()},
            landings=tuple(landed),
        )
