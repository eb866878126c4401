"""The closed loop: planner → pattern generator → stack of tasks → PyBullet.

Every control period ``T = gait.dt`` (5 ms, 200 Hz)::

    events due      → scene changed in the world, replanning requested with the
                      committed steps (those that have lifted off)
    plans arrived   → footprints of the steps not started replaced
                      (PatternGenerator.update_footprints); a plan that changes a
                      started step is rejected and replanning is requested again
    sample = pg.step()                    CoM, ZMP, feet at t + T
    q = controller.step(sample)           joint targets q[7:] [rad]
    motors: position control toward q[7:] with feed-forward velocity
            (q[7:] - q_prev[7:]) / T, at most the URDF efforts
    T / time_step physics steps (1 kHz), contacts accumulated
    measurement (base, joints, soles, ZMP, fall) → summary

Plans come from a :class:`PlanSource`: :class:`InProcessPlanner` (a
:class:`~stepopt.planning.GoalPlanner`, footstep or whole-body planner by
goal kind, called synchronously, the plan applies in the same cycle) or the Zenoh client of ``services/controller.py``
(plans arrive asynchronously, a few cycles later). Steps whose swing passes
over a bar get a high swing arc (:func:`assign_arcs`).

Hand goals (a ball to grasp): the target is the ball's *measured* centre. At the
start, and whenever the ball has come to rest more than
``grasp.retarget_distance`` away from the current goal (an event moved it), the
goal becomes the measured centre and a plan is requested (while steps remain),
and the hand's spline is retargeted. Requests for hand goals also commit the
steps that lift off within ``commit_ahead`` [s] (the whole-body planner replans
cold, in about 0.2-1 s), so its answer still applies to steps not started.
The grasp itself is :class:`~stepopt.sim.grasp.GraspPhase`.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pybullet as pb
import shapely
from shapely.geometry import LineString, MultiPoint

from stepopt.control import WalkingController, WalkingControllerConfig
from stepopt.control.grasp import GraspParams
from stepopt.control.stabilizer import Stabilizer, StabilizerParams
from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Bar
from stepopt.planner import PlannerConfig
from stepopt.planning import GoalPlanner
from stepopt.robot import Robot, load_robot
from stepopt.scene import HandGoal, Scene, StanceGoal
from stepopt.sim.events import Event, EventScript, apply_event
from stepopt.sim.grasp import GraspPhase
from stepopt.sim.measurement import Measurement, SensorParams, Sensors
from stepopt.sim.summary import Summary, SummaryRecorder
from stepopt.sim.world import SimulationError, World, WorldParams, build_world, start_configuration
from stepopt.walking import CommittedStepError, Footprint, GaitParams, PatternGenerator, Stance, SwingArc
from stepopt.walking.errors import WalkingError
from stepopt.walking.foothold import FootholdCorrection, FootholdParams


@dataclass(frozen=True)
class ArcParams:
    """Swing arcs over bars.

    A step whose swing (the convex hull of the sole rectangles it leaves and
    lands on) passes within ``bar_margin`` [m] of a bar gets the arc
    ``clearance = 2 r + bar_clearance``, ``height = clearance + extra_height``:
    the sole moves horizontally only while its bottom is ``bar_clearance``
    above the bar's top (``2 r`` for a bar of radius ``r`` on the floor).
    """

    bar_clearance: float = 0.05
    extra_height: float = 0.03
    bar_margin: float = 0.05


@dataclass(frozen=True)
class MotorParams:
    """PyBullet joint position control (one constraint per joint, solved with the contacts).

    Attributes:
        position_gain: ``k_p`` of PyBullet's POSITION_CONTROL (fraction of the
            position error removed per physics step).
        velocity_gain: ``k_d`` (weight of the velocity error).
        effort_scale: Maximum motor torque as a fraction of the URDF effort limits.
    """

    position_gain: float = 0.1
    velocity_gain: float = 1.0
    effort_scale: float = 1.0


@dataclass(frozen=True)
class SimConfig:
    """Everything a simulated run needs besides the scene.

    Attributes:
        world: Physics and geometry.
        sensors: Contact, fall and ZMP thresholds.
        gait: Pattern generator (its ``dt`` is the control period).
        controller: Stack of tasks (its ``dt`` must equal ``gait.dt``).
        planner: Footstep planner (in-process planning).
        motors: Joint position control.
        arcs: Swing arcs over bars.
        settle_time: Simulated time after the walk has finished (and after the
            last event) before the run ends [s].
        max_time: Simulated time after which the run ends regardless [s].
        landing_delay: A landed sole is measured this long after touch-down [s].
        fall_grace: Simulated time kept after a fall is detected [s].
        grasp: Reach of a hand goal (timing, way-point, retargeting).
        commit_ahead: Requests for hand goals also commit the steps lifting off
            within this time [s] (covers the whole-body planner's latency).
        ball_rest_speed: The ball counts as at rest (its place is taken as the
            target) below this speed [m/s].
        foothold: Correction of the stance-foot slip (the swing foot lands on the planned footprint).
    """

    world: WorldParams = field(default_factory=WorldParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    gait: GaitParams = field(default_factory=GaitParams)
    controller: WalkingControllerConfig = field(default_factory=WalkingControllerConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    motors: MotorParams = field(default_factory=MotorParams)
    arcs: ArcParams = field(default_factory=ArcParams)
    stabilizer: StabilizerParams = field(default_factory=StabilizerParams)
    settle_time: float = 1.0
    max_time: float = 120.0
    landing_delay: float = 0.1
    fall_grace: float = 0.0
    grasp: GraspParams = field(default_factory=GraspParams)
    commit_ahead: float = 1.0
    ball_rest_speed: float = 0.01
    foothold: FootholdParams = field(default_factory=FootholdParams)

    def __post_init__(self) -> None:
        if abs(self.controller.dt - self.gait.dt) > 1e-12:
            raise SimulationError(f"controller.dt {self.controller.dt} s must equal gait.dt {self.gait.dt} s")
        n = self.gait.dt / self.world.time_step
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise SimulationError(f"gait.dt {self.gait.dt} s must be a multiple of world.time_step "
                                  f"{self.world.time_step} s")

    @property
    def substeps(self) -> int:
        """Physics steps per control period."""
        return int(round(self.gait.dt / self.world.time_step))


# ---------------------------------------------------------------- plan sources

@dataclass(frozen=True)
class PlanUpdate:
    """A plan (format v1 dict) or an error reply, as received by the loop."""

    plan: dict[str, Any] | None = None
    error: str | None = None


class PlanSource(Protocol):
    """Where plans come from: requests go out, plans come back (maybe later)."""

    def request(self, scene: Scene, committed: Sequence[Footstep]) -> None:
        """Ask for a plan of ``scene`` that keeps the ``committed`` steps."""

    def poll(self) -> list[PlanUpdate]:
        """Plans and errors received since the last call, oldest first."""

    def close(self) -> None:
        """Release resources."""


class InProcessPlanner:
    """A :class:`GoalPlanner` in this process: each request is planned at once (warm when it can)."""

    def __init__(self, config: PlannerConfig = PlannerConfig()) -> None:
        self.planner = GoalPlanner(config)
        self._queue: list[PlanUpdate] = []
        self.solve_ms: list[float] = []

    def request(self, scene: Scene, committed: Sequence[Footstep]) -> None:
        t0 = time.perf_counter()
        try:
            plan = self.planner.plan(scene, list(committed))
        except (InfeasibleError, SceneError) as exc:
            self._queue.append(PlanUpdate(error=str(exc)))
        else:
            self._queue.append(PlanUpdate(plan=plan.to_json()))
        self.solve_ms.append(1e3 * (time.perf_counter() - t0))

    def poll(self) -> list[PlanUpdate]:
        out, self._queue = self._queue, []
        return out

    def close(self) -> None:
        pass


# ---------------------------------------------------------------- swing arcs

def assign_arcs(start: Stance, steps: Sequence[Footprint], scene: Scene,
                params: ArcParams = ArcParams()) -> list[Footprint]:
    """``steps`` with a high :class:`SwingArc` on each step whose swing passes over or near a bar."""
    bars = [o for o in scene.obstacles if isinstance(o, Bar)]
    if not bars:
        return list(steps)
    hl, hw = 0.5 * scene.foot.length, 0.5 * scene.foot.width
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])

    def corners(f: Footprint) -> np.ndarray:
        c, s = math.cos(f.theta), math.sin(f.theta)
        return local @ np.array([[c, s], [-s, c]]) + np.array([f.x, f.y])

    last = {"left": start.left, "right": start.right}
    out = []
    for f in steps:
        hull = MultiPoint(np.vstack([corners(last[f.side]), corners(f)])).convex_hull
        top = 0.0
        for b in bars:
            d = shapely.distance(hull, LineString([(b.x0, b.y0), (b.x1, b.y1)])) - b.radius
            if d < params.bar_margin:
                top = max(top, 2.0 * b.radius)
        if top > 0.0:
            clearance = top + params.bar_clearance
            f = Footprint(f.side, f.x, f.y, f.theta, SwingArc(height=clearance + params.extra_height,
                                                            clearance=clearance, rise_fraction=0.3))
        out.append(f)
        last[f.side] = f
    return out


def start_stance(scene: Scene) -> Stance:
    """The scene's start stance as the pattern generator's :class:`Stance`."""
    return Stance(Footprint("left", *map(float, scene.left)), Footprint("right", *map(float, scene.right)))


# ---------------------------------------------------------------- the loop

CycleCallback = Callable[["ClosedLoop", Measurement], None]


class ClosedLoop:
    """One simulated walk through ``scene`` (see the module docstring).

    Example::

        loop = ClosedLoop(load_scene("models/scenes/sim_holes.json"), InProcessPlanner())
        summary = loop.run()
        print(summary.to_json())

    Args:
        scene: The scene (start stance, goal, obstacles).
        plans: Where plans come from.
        events: Scripted scene changes.
        config: Simulation parameters.
        robot: The robot (default :func:`load_robot`).
        gui: Open PyBullet's GUI instead of DIRECT.
        on_cycle: Called after every control cycle with the loop and the measurement.
        plan_timeout: Wall time to wait for the first plan [s].
    """

    def __init__(self, scene: Scene, plans: PlanSource, events: Sequence[Event] = (),
                 config: SimConfig = SimConfig(), robot: Robot | None = None, gui: bool = False,
                 on_cycle: CycleCallback | None = None, plan_timeout: float = 30.0) -> None:
        t0 = time.perf_counter()
        self.config = config
        self.robot = robot or load_robot()
        self.scene = scene
        self.plans = plans
        self.script = EventScript(tuple(events))
        self.on_cycle = on_cycle
        self.recorder = SummaryRecorder(config.landing_delay)
        self.start = start_stance(scene)
        self.world: World = build_world(scene, self.robot, config.world, gui=gui)
        try:
            self.grasp: GraspPhase | None = None
            if isinstance(scene.goal, HandGoal):
                # The target is where the ball is (it has settled on its support).
                ball = self.world.ball_position()
                if ball is None:
                    raise SimulationError("a hand goal needs the ball in the world; build_world made none")
                if float(np.linalg.norm(ball - np.asarray(scene.goal.point))) > 1e-3:
                    self.scene = scene = scene.with_goal(HandGoal(tuple(map(float, ball)), scene.goal.side))
                    self.world.scene = scene
                self.grasp = GraspPhase(self.robot, scene.goal.side, ball, config.grasp)
            self.sensors = Sensors(self.world, config.sensors)
            self.plans.request(scene, [])
            first = self._wait_first_plan(plan_timeout)
            self.pg = PatternGenerator(self.start, self._footprints(first), config.gait)
            self.current_plan = first
            self.sample = self.pg.sample()
            self.recorder.plans_received += 1
            self.controller = WalkingController(self.robot, config.controller, q=start_configuration(self.robot, scene))
            self.q_cmd = self.controller.settle(self.pg.sample())
            self.world.set_configuration(self.q_cmd)
            self._command(self.q_cmd[7:], np.zeros(len(self.robot.joint_names)))
            self.measurement = self.sensors.measure(0.0)
            self.stabilizer = Stabilizer(config.stabilizer, config.gait.com_height, config.gait.dt,
                                         config.gait.gravity)
            self.foothold = FootholdCorrection(config.foothold, config.gait.dt)
            self._com_prev = self.measurement.com.copy()
        except BaseException:
            self.world.close()
            raise
        self.setup_time_s = time.perf_counter() - t0
        self._pending_request = False
        self._done_at: float | None = None
        self.plan_errors: list[str] = []

    # ------------------------------------------------------------ plumbing
    def _wait_first_plan(self, timeout: float) -> dict[str, Any]:
        deadline = time.monotonic() + timeout
        while True:
            for u in self.plans.poll():
                if u.plan is not None:
                    return u.plan
                raise InfeasibleError(f"no plan for the scene: {u.error}")
            if time.monotonic() > deadline:
                raise SimulationError(f"no plan within {timeout:g} s; is the planner service running?")
            time.sleep(0.002)

    def _footprints(self, plan: dict[str, Any]) -> list[Footprint]:
        steps = [Footprint.from_dict(s, f"plan.footsteps[{i}]") for i, s in enumerate(plan["footsteps"])]
        return assign_arcs(self.start, steps, self.scene, self.config.arcs)

    def _command(self, q: np.ndarray, qd: np.ndarray) -> None:
        w, m = self.world, self.config.motors
        n = len(q)
        pb.setJointMotorControlArray(
            w.body, w.joint_indices, pb.POSITION_CONTROL, targetPositions=q.tolist(), targetVelocities=qd.tolist(),
            forces=(m.effort_scale * w.effort_limits).tolist(), positionGains=[m.position_gain] * n,
            velocityGains=[m.velocity_gain] * n, physicsClientId=w.client)

    def committed(self) -> list[Footstep]:
        """Steps that have lifted off, as the planner wants them.

        For a hand goal, also those lifting off within ``commit_ahead`` [s] (they will have
        started by the time the whole-body plan arrives).
        """
        if isinstance(self.scene.goal, HandGoal):
            sched = self.pg.schedule
            k = sched.n_started(self.t + self.config.commit_ahead)
            steps = list(sched.steps[:k])
        else:
            steps = self.pg.committed_steps()
        return [Footstep(f.side, f.x, f.y, f.theta) for f in steps]

    def request_plan(self) -> None:
        """Ask for a plan of the current scene with the committed steps."""
        self.plans.request(self.scene, self.committed())

    def _apply_plan(self, plan: dict[str, Any]) -> None:
        self.recorder.plans_received += 1
        try:
            steps = self._footprints(plan)
            if [s.to_dict() for s in steps] == [f.to_dict() for f in self.pg.footsteps]:
                self.current_plan = plan
                return
            self.pg.update_footprints(steps, start_index=0)
        except CommittedStepError:
            # It was planned before the latest lift-off: ask again with the steps now committed.
            self.recorder.plan_changes_rejected += 1
            self.request_plan()
            return
        except WalkingError as exc:
            self.recorder.plan_changes_rejected += 1
            self.plan_errors.append(str(exc))
            return
        self.current_plan = plan
        self.recorder.plan_changes_applied += 1

    # ------------------------------------------------------------ the cycle
    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return self.pg.t

    def cycle(self) -> Measurement:
        """One control period: events, plans, pattern generator, controller, physics, measurement."""
        rec, cfg = self.recorder, self.config
        c0 = time.perf_counter()
        events = self.script.due(self.t)
        if events:
            for ev in events:
                self.scene = apply_event(self.scene, ev)
                rec.events_applied += 1
            self.world.set_scene(self.scene)
            self.request_plan()
        for u in self.plans.poll():
            if u.plan is not None:
                self._apply_plan(u.plan)
            else:
                self.plan_errors.append(u.error or "")
        if self.grasp is not None and not isinstance(self.scene.goal, HandGoal):  # an event gave a stance goal
            self.grasp.cancel(self.sample, self.controller)
            self.grasp = None
        if self.grasp is not None:
            self._track_ball()
        c1 = time.perf_counter()
        sample = self.pg.step()
        if self.grasp is not None:
            sample = self.grasp.apply(sample, self.pg.schedule, self.current_plan, self.controller)
        m0 = self.measurement
        com_vel = (m0.com - self._com_prev) / cfg.gait.dt
        self._com_prev = m0.com.copy()
        command = self.stabilizer.correct(sample, m0.com, com_vel, m0.zmp, m0.support)
        command = self.foothold.correct(command, m0.left.xy_yaw, m0.right.xy_yaw)
        c2 = time.perf_counter()
        q_prev = self.q_cmd
        self.q_cmd = self.controller.step(command)
        c3 = time.perf_counter()
        self._command(self.q_cmd[7:], (self.q_cmd[7:] - q_prev[7:]) / cfg.gait.dt)
        for _ in range(cfg.substeps):
            self.world.step()
            self.sensors.accumulate()
        c4 = time.perf_counter()
        m = self.sensors.measure(sample.t)
        rec.record(m, self.pg.schedule)
        if self.grasp is not None:
            self.grasp.observe(self.gripper_position(), self.controller, cfg.gait.dt)  # type: ignore[arg-type]
        c5 = time.perf_counter()
        self.sample = sample
        self.measurement = m
        if events or c1 - c0 > 1e-3:
            rec.time("replan", c1 - c0)
        rec.time("pattern_generator", c2 - c1)
        rec.time("controller", c3 - c2)
        rec.time("physics", c4 - c3)
        rec.time("measurement", c5 - c4)
        rec.time("cycle", c5 - c0)
        if self.on_cycle is not None:
            self.on_cycle(self, m)
        return m

    def _track_ball(self) -> None:
        """The ball at rest away from the goal becomes the goal (replan while steps remain); the reach follows the goal."""
        assert self.grasp is not None and isinstance(self.scene.goal, HandGoal)
        if self.scene.goal.side != self.grasp.side:  # an event gave the ball to the other hand
            self.grasp.switch_side(self.scene.goal.side, self.sample, self.controller)
        ball = self.world.ball_position()
        goal = np.asarray(self.scene.goal.point, dtype=float)
        if (ball is not None and self.world.ball_speed() <= self.config.ball_rest_speed
                and float(np.linalg.norm(ball - goal)) > self.config.grasp.retarget_distance):
            self.scene = self.scene.with_goal(HandGoal(tuple(map(float, ball)), self.scene.goal.side))
            self.world.scene = self.scene  # the ball stays where it is
            self.recorder.retargets += 1
            goal = ball
            if self.pg.n_committed < self.pg.schedule.n:
                self.request_plan()
        if not np.array_equal(goal, self.grasp.target):  # moved by an event or just seen elsewhere
            self.grasp.retarget(self.t, goal)

    def finished(self) -> bool:
        """The walk (and reach) is over, no event is pending and ``settle_time`` has passed; or fallen; or ``max_time``."""
        cfg = self.config
        if self.t >= cfg.max_time - 1e-9:
            return True
        if self.recorder.fell:
            return self.t >= (self.recorder.fall_time or 0.0) + cfg.fall_grace - 1e-9
        reach_done = self.grasp is None or (self.grasp.finished_at is not None and self.t >= self.grasp.finished_at)
        if self.pg.finished and self.script.pending == 0 and reach_done:
            if self._done_at is None:
                self._done_at = self.t
            return self.t >= self._done_at + cfg.settle_time - 1e-9
        self._done_at = None
        return False

    def run(self) -> Summary:
        """Run until :meth:`finished`; return the summary (the world is closed)."""
        t0 = time.perf_counter()
        try:
            while not self.finished():
                self.cycle()
            wall = time.perf_counter() - t0
            return self.summary(wall)
        finally:
            self.world.close()

    # ------------------------------------------------------------ results
    def goal_error(self) -> float | None:
        """Distance [m] between the measured final stance midpoint and a stance goal."""
        g = self.scene.goal
        if not isinstance(g, StanceGoal):
            return None
        m = self.measurement
        mid = 0.5 * (m.left.xy_yaw[:2] + m.right.xy_yaw[:2])
        return float(math.hypot(mid[0] - g.x, mid[1] - g.y))

    def gripper_position(self) -> np.ndarray | None:
        """Measured position [m] of the grasping gripper frame (PyBullet), ``None`` without a hand goal."""
        g = self.scene.goal
        if not isinstance(g, HandGoal):
            return None
        cfg = self.robot.config
        frame = cfg.left_gripper if g.side == "left" else cfg.right_gripper
        link = self.world.link_index[frame]
        s = pb.getLinkState(self.world.body, link, computeForwardKinematics=True, physicsClientId=self.world.client)
        return np.asarray(s[4], dtype=float)

    def grasp_error(self) -> float | None:
        """Distance [m] between the measured gripper frame and the measured ball centre; ``None`` without a hand goal."""
        hand, ball = self.gripper_position(), self.world.ball_position()
        if hand is None or ball is None:
            return None
        return float(np.linalg.norm(hand - ball))

    def summary(self, wall_time_s: float) -> Summary:
        """The summary now, for a loop that ran ``wall_time_s`` [s]."""
        return self.recorder.summary(schedule=self.pg.schedule, sim_time_s=self.t, wall_time_s=wall_time_s,
                                     grasp_error_m=self.grasp_error(), goal_error_m=self.goal_error(),
                                     setup_time_s=self.setup_time_s, plan_errors=len(self.plan_errors),
                                     grasp_restarts=self.grasp.restarts if self.grasp is not None else 0)
