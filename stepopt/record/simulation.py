"""Recording a walk as it runs: the controller's topics, from the simulation's ``on_cycle`` callback.

:class:`WalkRecording` is called after every control cycle with the simulation and the
observation (:data:`stepopt.sim.runner.CycleCallback`; the Zenoh controller's
``services.controller.run(on_cycle=...)`` passes the same) and records, on the controller's
topics of :mod:`stepopt.record.topics`:

- ``/stepopt/viz/robot`` once (the URDF's visuals as primitives), ``/stepopt/viz/obstacles``
  at the first cycle and whenever the plant's obstacles change (a scripted move);
- ``/stepopt/robot/state`` every ``state_period`` [s] of the walk (100 Hz; 0: every cycle);
- ``/tf`` (Pinocchio forward kinematics of the measured configuration) and the measured
  CoM, ZMP and support polygon on ``/stepopt/viz/com_zmp`` at their contract rates;
- the planned CoM and ZMP lines (``/stepopt/viz/com_zmp``, entity ``planned``) each time
  the loop follows a new plan and every ``planned_period`` [s]: the whole planned ZMP
  reference (the pattern generator's, :attr:`~stepopt.walking.PatternGenerator.zmp_reference`:
  its knots and ``ZMP_SUBDIVISIONS`` points between two), and the CoM the pattern generator
  planned so far, sampled every ``planned_dt`` [s] (its future is not computed: running the
  preview controller over a whole plan costs ~0.2 s, 4 % of a 25 s walk per plan);
- each landed step (``/stepopt/robot/steps`` and ``/stepopt/viz/executed``)
  ``landing_delay`` after its touch-down, the measured sole against its footprint;
- on ``/stepopt/log`` (logger ``stepopt.walk``), what happened: the walk's start, each new
  plan followed, obstacles that moved, plan errors the loop reported, a fall.

Nothing is recorded before the walk starts (the first cycle). Times: ``time_ns(t)`` maps
the walk's time ``t`` [s] to the recorder's clock [ns]: ``t0 + t`` for a simulation
recorded alone (the file plays at the walk's speed), the recorder's wall clock when other
processes record beside it.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Obstacle
from stepopt.record import topics as T
from stepopt.record.convert.balance import com_zmp_scene, measured_balance_entity, planned_balance_entity
from stepopt.record.convert.footsteps import executed_step_scene
from stepopt.record.convert.log import log_line
from stepopt.record.convert.obstacles import obstacles_scene
from stepopt.record.convert.robot import frame_names, frame_transforms, link_frames, robot_links_scene
from stepopt.record.convert.state import executed_step_message, robot_state_from_measurement
from stepopt.record.errors import RecordingError
from stepopt.record.perception import perception_messages
from stepopt.record.writer import Recorder

ZMP_SUBDIVISIONS = 4
"""Points of the planned ZMP line between two knots of the reference (a smoothstep: 4 are within 1 mm)."""

if TYPE_CHECKING:
    from stepopt.loop.observation import Observation
    from stepopt.planner.plan import Plan
    from stepopt.sim.runner import Simulation
    from stepopt.walking import PatternGenerator
    from stepopt.walking.schedule import Schedule


@dataclass(frozen=True)
class WalkRecordingParams:
    """What a walk recording keeps.

    Attributes:
        state_period: Least walk time between two ``/stepopt/robot/state`` messages [s] (0: every cycle;
            default the contract's 100 Hz).
        tf_period: ... between two ``/tf`` messages [s] (0: no ``/tf``).
        com_zmp_period: ... between two measured CoM/ZMP drawings [s] (0: none).
        planned_dt: Sampling of the planned CoM line [s] (0: no planned lines).
        planned_period: Least walk time between two drawings of the planned lines besides the one
            of each new plan [s] (0: only on a new plan).
        landing_delay: A step is recorded as landed this long after its touch-down [s]
            (the walking loop measures its landing error at the same time).
    """

    state_period: float = T.ROBOT_STATE.period
    tf_period: float = T.TF.period
    com_zmp_period: float = T.COM_ZMP.period
    planned_dt: float = 0.1
    planned_period: float = 1.0
    landing_delay: float = 0.1

    def __post_init__(self) -> None:
        for name in ("state_period", "tf_period", "com_zmp_period", "planned_dt", "planned_period", "landing_delay"):
            v = getattr(self, name)
            if not (v >= 0.0 and np.isfinite(v)):
                raise RecordingError(f"walk recording: {name} = {v} must be a finite number >= 0 [s]")


class WalkRecording:
    """The controller's topics of one walk (module docstring); use as ``on_cycle``.

    Args:
        recorder: The session being written.
        time_ns: Walk time [s] -> recorder clock [ns].
        params: Rates and sampling.

    Attributes:
        cycles: Cycles seen. seconds: Wall time spent in :meth:`__call__` [s] (the recording's
            cost on the control loop's thread, waits for the GIL included); cpu_seconds: its
            CPU time on that thread [s] (``time.thread_time``).
    """

    def __init__(
        self, recorder: Recorder, time_ns: Callable[[float], int], params: WalkRecordingParams = WalkRecordingParams()
    ) -> None:
        self.recorder = recorder
        self.time_ns = time_ns
        self.params = params
        self._state = replace(T.ROBOT_STATE, period=params.state_period)
        self._tf = replace(T.TF, period=params.tf_period)
        self._com_zmp = replace(T.COM_ZMP, period=params.com_zmp_period)
        self._planned_com: list[np.ndarray] = []
        self._next_trail = 0.0
        self._next_planned = 0.0
        self._obstacles: tuple[Obstacle, ...] | None = None
        self._scene: object = None
        self._plan: Plan | None = None
        self._landed = 0
        self._plans = 0
        self._errors = 0
        self._fell = False
        self._model: pin.Model | None = None
        self._data: pin.Data | None = None
        self._frames: list[int] = []
        self._frame_names: list[str] = []
        self._joint_names: list[str] = []
        self.cycles = 0
        self.seconds = 0.0
        self.cpu_seconds = 0.0

    def __call__(self, sim: Simulation, obs: Observation) -> None:
        c0, u0 = time.perf_counter(), time.thread_time()
        try:
            self._cycle(sim, obs)
        finally:
            self.cycles += 1
            self.seconds += time.perf_counter() - c0
            self.cpu_seconds += time.thread_time() - u0

    def _start(self, sim: Simulation, t_ns: int) -> None:
        robot = sim.robot
        self._model = robot.model
        self._data = robot.model.createData()
        self._frames = link_frames(robot.model)
        self._frame_names = frame_names(robot.model, self._frames)
        self._joint_names = list(robot.joint_names)
        visual = pin.buildGeomFromUrdf(robot.model, str(robot.config.urdf_path), pin.GeometryType.VISUAL)
        self.recorder.log(T.ROBOT_LINKS, robot_links_scene(t_ns, robot.model, visual), t_ns)

    def _cycle(self, sim: Simulation, obs: Observation) -> None:
        loop, rec, p = sim.loop, self.recorder, self.params
        t_ns = self.time_ns(obs.t)
        if self._model is None:
            self._start(sim, t_ns)
        scene = sim.plant.scene
        if scene is not self._scene:
            self._scene = scene
            obstacles = tuple(scene.obstacles)
            if self._obstacles is not None and obstacles != self._obstacles:
                moved = [
                    f"{k} ({o.kind}): {old.to_json()} -> {o.to_json()}"
                    for k, (o, old) in enumerate(zip(obstacles, self._obstacles))
                    if o != old
                ]
                self._say(t_ns, f"t = {obs.t:.2f} s: obstacles changed: {', '.join(moved) or 'added or removed'}")
            if obstacles != self._obstacles:
                self._obstacles = obstacles
                rec.log(T.OBSTACLES, obstacles_scene(t_ns, obstacles), t_ns)
        sample = loop.sample
        plan = loop.current_plan
        new_plan = plan is not None and plan is not self._plan
        if p.planned_dt > 0.0 and sample is not None and loop.pg is not None:
            if obs.t >= self._next_trail - 1e-9:
                self._planned_com.append(np.asarray(sample.com, dtype=float).copy())
                self._next_trail = obs.t + p.planned_dt
            if new_plan or (p.planned_period > 0.0 and obs.t >= self._next_planned - 1e-9):
                self._planned(loop.pg, t_ns)
                self._next_planned = obs.t + p.planned_period
        if new_plan:
            assert plan is not None
            self._plans += 1
            what = "walk started on a plan of" if self._plans == 1 else "new plan followed:"
            self._say(t_ns, f"t = {obs.t:.2f} s: {what} {len(plan.footsteps)} steps, {plan.committed} committed")
        self._plan = plan
        if len(loop.plan_errors) > self._errors:
            for e in loop.plan_errors[self._errors :]:
                self._say(t_ns, f"t = {obs.t:.2f} s: plan refused: {e}", logging.WARNING)
            self._errors = len(loop.plan_errors)
        if obs.fall_reason is not None and not self._fell:
            self._fell = True
            self._say(t_ns, f"t = {obs.t:.2f} s: the robot fell: {obs.fall_reason}", logging.ERROR)
        if sample is not None and rec.due(self._state, t_ns):
            rec.log(T.ROBOT_STATE, robot_state_from_measurement(t_ns, obs, self._joint_names, sample), t_ns)
        if p.tf_period > 0.0 and rec.due(self._tf, t_ns):
            assert self._model is not None and self._data is not None
            pin.framesForwardKinematics(self._model, self._data, obs.q)
            rec.log(T.TF, frame_transforms(t_ns, self._model, self._data, self._frames, self._frame_names), t_ns)
        if p.com_zmp_period > 0.0 and rec.due(self._com_zmp, t_ns):
            rec.log(T.COM_ZMP, com_zmp_scene(measured_balance_entity(t_ns, obs.com, obs.zmp, obs.support)), t_ns)
        for result in sim.perception_results:  # the closed loop's own estimates, as they reached the loop
            perception_messages(rec, t_ns, result, tuple(loop.scene.obstacles))
        if loop.pg is not None:
            self._land(loop.pg.schedule, obs)

    def _say(self, t_ns: int, message: str, level: int = logging.INFO) -> None:
        self.recorder.log(T.LOG, log_line(t_ns, message, level, "stepopt.walk"), t_ns)

    def _planned(self, pg: PatternGenerator, t_ns: int) -> None:
        """The planned ZMP reference (whole) and the planned CoM so far, as the entity ``planned``."""
        ref = pg.zmp_reference
        knots = np.asarray(ref.t, dtype=float)
        s = np.linspace(0.0, 1.0, ZMP_SUBDIVISIONS + 1)[:-1]
        t = np.append((knots[:-1, None] + s[None, :] * np.diff(knots)[:, None]).ravel(), knots[-1])
        zmp = ref(np.unique(t))
        com = (
            np.array(self._planned_com)
            if len(self._planned_com) >= 2
            else np.repeat(np.asarray(pg.sample().com, dtype=float)[None, :], 2, axis=0)
        )
        self.recorder.log(T.COM_ZMP, com_zmp_scene(planned_balance_entity(t_ns, com, zmp)), t_ns)

    def _land(self, schedule: Schedule, obs: Observation) -> None:
        """Record the steps whose touch-down was at least ``landing_delay`` ago (in order, once each)."""
        td = schedule.touch_down
        while self._landed < schedule.n and obs.t >= td[self._landed] + self.params.landing_delay - 1e-9:
            i = self._landed
            step = schedule.steps[i]
            measured = obs.sole(step.side).xy_yaw.tolist()
            t_ns = self.time_ns(obs.t)
            self.recorder.log(T.EXECUTED_STEPS, executed_step_message(t_ns, obs.t, i, step, measured), t_ns)
            foot = self._plan.foot if self._plan is not None else FootSize()
            self.recorder.log(T.EXECUTED, executed_step_scene(t_ns, i, step.side, measured, foot), t_ns)
            self._landed += 1
