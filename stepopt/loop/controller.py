"""The walking loop: plans → pattern generator → stabilizer → foothold → stack of tasks, as a controller.

``WalkingLoop.cycle(observation, dt) -> command`` once per control period ``T = gait.dt``
(5 ms, 200 Hz); it never touches a simulator (the PyBullet plant is
:class:`stepopt.sim.plant.Plant`, joined to the loop by :mod:`stepopt.sim.runner`)::

    observation     → recorded (summary); the gripper by forward kinematics of the measured
                      configuration for the reach's hand-eye correction
    scene changes   → (:meth:`WalkingLoop.apply_events`, :meth:`WalkingLoop.perceive_obstacle`,
                      from outside) replanning requested with the committed steps (those that
                      have lifted off)
    the ball        → from the observation (a motion-capture view) or from perception
                      (:meth:`WalkingLoop.observe_ball`)
    plans arrived   → footprints of the steps not started replaced
                      (PatternGenerator.update_footprints); a plan that changes a
                      started step is rejected and replanning is requested again
    sample = pg.step()                    CoM, ZMP, feet at t + T
    stabilizer, foothold correction       from the observed CoM, ZMP and soles
    q = controller.step(sample)           joint targets q[7:] [rad]
    command: q[7:] and the feed-forward velocity (q[7:] - q_prev[7:]) / T

The constructor does no work: :meth:`WalkingLoop.begin` takes the first observation and
asks for the first plan; until a plan has arrived (:attr:`WalkingLoop.ready`) a cycle
holds the standing posture. Steps whose swing passes over a bar get a high swing arc
(:func:`~stepopt.loop.arcs.assign_arcs`).

Hand goals (a ball to grasp): the target is the ball's *observed* centre (the observation's,
or the last one perception sent; before any, the scene's goal point). At the start,
and whenever the ball has come to rest more than ``grasp.retarget_distance`` away from the
current goal (it was moved, or perception sees it better), the goal becomes the observed
centre and a plan is requested (while steps remain), and the hand's spline is retargeted. Requests for hand goals also
commit the steps that lift off within ``commit_ahead`` [s] (the whole-body planner replans
cold, in about 0.2-1 s), so its answer still applies to steps not started. The grasp itself
is :class:`~stepopt.loop.grasp.GraspPhase`.

Gaze (``config.gaze``): the head camera looks at the ball or at the bar ahead
(:func:`~stepopt.loop.gaze.gaze_target`), so that perception keeps it in view.
"""

from __future__ import annotations

import math
import time
from collections.abc import Sequence

import numpy as np

from stepopt.control import WalkingController
from stepopt.control.stabilizer import Stabilizer
from stepopt.errors import InfeasibleError, StepoptError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Obstacle
from stepopt.loop.arcs import assign_arcs
from stepopt.loop.config import LoopConfig
from stepopt.loop.events import Event, apply_event
from stepopt.loop.gaze import BarAhead, NeckLimits, bar_ahead, gaze_target, reachable
from stepopt.loop.grasp import GraspPhase
from stepopt.loop.observation import JointCommand, ObjectObservation, Observation
from stepopt.loop.plans import PlanSource
from stepopt.loop.summary import Summary, SummaryRecorder
from stepopt.planner.plan import Plan
from stepopt.robot import Robot
from stepopt.scene import HandGoal, Scene, StanceGoal
from stepopt.walking import CommittedStepError, PatternGenerator, Stance, SwingArc, WalkingSample
from stepopt.walking.errors import WalkingError
from stepopt.walking.foothold import FootholdCorrection


def _point3(p: np.ndarray) -> tuple[float, float, float]:
    """A point ``(3,)`` [m] as the float triple of a :class:`~stepopt.scene.HandGoal`."""
    x, y, z = map(float, p)
    return x, y, z


def _neck_limits(robot: Robot) -> tuple[NeckLimits, int] | None:
    """The neck's pitch and yaw ranges from the model and the neck yaw joint's id (``None`` without them)."""
    m = robot.model
    out = []
    for name in ("neck_pitch", "neck_yaw"):
        if not m.existJointName(name):
            return None
        i = m.joints[m.getJointId(name)].idx_q
        out.append((float(m.lowerPositionLimit[i]), float(m.upperPositionLimit[i])))
    return NeckLimits(pitch=out[0], yaw=out[1]), m.getJointId("neck_yaw")


class LoopError(StepoptError):
    """The walking loop cannot go on as asked (no ball for a hand goal, a call out of order)."""


class WalkingLoop:
    """One walk through ``scene`` with plans from ``plans`` (see the module docstring).

    Example (a runner joins it to a plant)::

        loop = WalkingLoop(robot, scene, InProcessPlanner())
        loop.begin(plant.observe(0.0))
        ...                                   # wait for loop.poll_first_plan()
        plant.reset(loop.initial_configuration())
        obs = plant.observe(0.0)
        loop.start(obs)
        while not loop.walk_done:
            plant.apply(loop.cycle(obs, dt)); plant.step(); obs = plant.observe(loop.t)

    Args:
        robot: The robot.
        scene: The scene as the robot knows it (start stance, goal, obstacles).
        plans: Where plans come from.
        config: Loop parameters.
    """

    def __init__(self, robot: Robot, scene: Scene, plans: PlanSource, config: LoopConfig | None = None) -> None:
        self.config = config or LoopConfig()
        self.robot = robot
        self.scene = scene
        self.plans = plans
        self.start_stance = Stance.of(scene.left, scene.right)
        self.recorder = SummaryRecorder(self.config.landing_delay)
        self.grasp: GraspPhase | None = None
        self.pg: PatternGenerator | None = None
        self.current_plan: Plan | None = None
        self.controller = WalkingController(robot, self.config.controller, q=robot.standing_at(scene.left, scene.right))
        self.stabilizer = Stabilizer(
            self.config.stabilizer, self.config.gait.com_height, self.config.gait.dt, self.config.gait.gravity
        )
        self.foothold = FootholdCorrection(self.config.foothold, self.config.gait.dt)
        self.q_cmd = self.controller.q.copy()
        self.sample: WalkingSample | None = None
        self.observation: Observation | None = None
        self.ball: ObjectObservation | None = None
        self._ball_sent = False
        self.gaze: np.ndarray | None = None
        self._neck = _neck_limits(robot)
        self._gaze_key: tuple[int, int, int] | None = None
        self._gaze_point: np.ndarray | None = None
        self.plan_errors: list[str] = []
        self._com_prev: np.ndarray | None = None
        self._t_start = math.inf
        self._event_s: float | None = None  # [s] spent on scene changes since the last command
        self._begun = False

    # ------------------------------------------------------------ start
    def begin(self, observation: Observation) -> None:
        """Take the first observation (not recorded) and ask for the first plan.

        For a hand goal the target becomes the observed ball; without one in the observation
        (the ball is perceived later, :meth:`observe_ball`) it is the scene's goal point.
        """
        self.observation = observation
        self._com_prev = observation.com.copy()
        goal = self.scene.goal
        if isinstance(goal, HandGoal):
            ball = np.asarray(goal.point, dtype=float)
            if observation.ball is not None:
                self.ball = observation.ball
                ball = observation.ball.position
            if float(np.linalg.norm(ball - np.asarray(goal.point))) > 1e-3:
                self.scene = self.scene.with_goal(HandGoal(_point3(ball), goal.side))
            self.grasp = GraspPhase(self.robot, goal.side, ball, self.config.grasp)  # the side is kept
        self._begun = True
        self.plans.request(self.scene, [])

    @property
    def ready(self) -> bool:
        """A first plan has arrived: the pattern generator runs."""
        return self.pg is not None

    def poll_first_plan(self) -> bool:
        """Take the first plan if it has arrived; whether the loop is :attr:`ready`.

        Raises:
            InfeasibleError: the planner answered the first request with an error.
        """
        if self.pg is not None:
            return True
        for u in self.plans.poll():
            if u.plan is None:
                raise InfeasibleError(f"no plan for the scene: {u.error}")
            self._start_walk(u.plan)
            return True
        return False

    def _start_walk(self, plan: Plan) -> None:
        steps, arcs = self._steps_of(plan)
        self.pg = PatternGenerator(self.start_stance, steps, self.config.gait, arcs)
        self.current_plan = plan
        self.sample = self.pg.sample()
        self.recorder.plans_received += 1
        self.q_cmd = self.controller.settle(self.pg.sample())

    def initial_configuration(self) -> np.ndarray:
        """The configuration (nq,) the walk starts from: the stack of tasks settled on the first sample.

        Raises:
            LoopError: no first plan yet.
        """
        if self.pg is None:
            raise LoopError("initial_configuration: no first plan yet (wait for WalkingLoop.ready)")
        return self.q_cmd.copy()

    def start(self, observation: Observation) -> None:
        """The observation the walk starts from, once the robot stands at :meth:`initial_configuration`
        (not recorded: it is the state before the first command)."""
        self.observation = observation
        self._com_prev = observation.com.copy()
        self._t_start = observation.t

    # ------------------------------------------------------------ plans
    @property
    def t(self) -> float:
        """Time of the walk [s] (0 until the first plan)."""
        return self.pg.t if self.pg is not None else 0.0

    def _steps_of(self, plan: Plan) -> tuple[list[Footstep], list[SwingArc | None]]:
        steps = list(plan.footsteps)
        return steps, assign_arcs(self.start_stance, steps, self.scene, self.config.arcs)

    def committed(self) -> list[Footstep]:
        """Steps that have lifted off, as the planner wants them.

        For a hand goal, also those lifting off within ``commit_ahead`` [s] (they will have
        started by the time the whole-body plan arrives).
        """
        if self.pg is None:
            return []
        if isinstance(self.scene.goal, HandGoal):
            sched = self.pg.schedule
            return list(sched.steps[: sched.n_started(self.t + self.config.commit_ahead)])
        return self.pg.committed_steps()

    def _replan_worthwhile(self) -> bool:
        """Whether a new plan is worth asking for: always for a stance goal (a plan may add steps to a moved goal);
        for a hand goal, while some step lies beyond the commit horizon (:meth:`committed`), or when the target moved
        more than ``restep_distance`` from the one the current plan reaches.

        With every step of a hand goal's plan committed, a replan can only add steps after the last stance, and it
        did for a ball estimate 1-2 cm off, answered after the last lift-off: four shuffling steps back and forth at
        the table (``sim_grasp_side_left``; the robot fell in 1 of 5 runs), where the reach alone absorbs it.
        """
        if self.pg is None or not isinstance(self.scene.goal, HandGoal):
            return True
        if len(self.committed()) < self.pg.schedule.n:
            return True
        wb = self.current_plan.wholebody if self.current_plan is not None else None
        if wb is None:
            return True
        moved = float(np.linalg.norm(np.subtract(self.scene.goal.point, wb.target)))
        return moved > self.config.restep_distance

    def request_plan(self) -> None:
        """Ask for a plan of the current scene with the committed steps."""
        self.plans.request(self.scene, self.committed())

    def perceive_obstacle(self, index: int, obstacle: Obstacle) -> None:
        """Obstacle ``index`` of the scene is now ``obstacle`` (perceived): replan with the committed steps.

        Raises:
            LoopError: ``index`` is not an obstacle of the scene, or ``obstacle`` is of another kind.
        """
        obs = list(self.scene.obstacles)
        if not 0 <= index < len(obs) or type(obs[index]) is not type(obstacle):
            raise LoopError(f"perceive_obstacle: the scene has no {obstacle.kind} at index {index}")
        t0 = time.perf_counter()
        obs[index] = obstacle
        self.scene = self.scene.with_obstacles(tuple(obs))
        self.recorder.obstacles_perceived += 1
        self.request_plan()
        self._event_s = (self._event_s or 0.0) + time.perf_counter() - t0

    def observe_ball(self, ball: ObjectObservation) -> None:
        """The ball as perception sees it now: the hand target from the next cycle on (any change; a plan is
        requested when it moved more than ``grasp.retarget_distance`` and steps remain)."""
        self.ball = ball
        self._ball_sent = True

    def hand_distance(self, point: np.ndarray) -> float | None:
        """Distance [m] from the grasping gripper (measured configuration, forward kinematics) to ``point``."""
        if self.observation is None or not isinstance(self.scene.goal, HandGoal):
            return None
        side = self.scene.goal.side
        g = self.controller.gripper_pose(side, self.observation.q).translation
        return float(np.linalg.norm(g - np.asarray(point, dtype=float)))

    @property
    def reaching(self) -> bool:
        """The reach of a hand goal has started (the hand moves toward the ball)."""
        return self.grasp is not None and self.grasp.motion is not None and self.grasp.motion.started

    def bar_ahead(self) -> BarAhead | None:
        """The bar of the first crossing step not lifted off yet (:func:`~stepopt.loop.gaze.bar_ahead`)."""
        if self.pg is None:
            return None
        return bar_ahead(self.scene, self.pg.schedule, self.t)

    def apply_events(self, events: Sequence[Event]) -> None:
        """Scene changes the robot learns of (a scripted event, a perceived obstacle): replan once."""
        if not events:
            return
        t0 = time.perf_counter()
        for ev in events:
            self.scene = apply_event(self.scene, ev)
            self.recorder.events_applied += 1
        self.request_plan()
        self._event_s = (self._event_s or 0.0) + time.perf_counter() - t0

    def _apply_plan(self, plan: Plan) -> None:
        assert self.pg is not None
        self.recorder.plans_received += 1
        try:
            steps, arcs = self._steps_of(plan)
            if steps == list(self.pg.footsteps) and tuple(arcs) == self.pg.schedule.arcs:
                self.current_plan = plan
                return
            self.pg.update_footprints(steps, start_index=0, arcs=arcs)
        except CommittedStepError:
            # It was planned before the latest lift-off: ask again with the steps now committed (for a hand goal,
            # only while a step is left to change: the reach follows the ball from the last stance).
            self.recorder.plan_changes_rejected += 1
            if self._replan_worthwhile():
                self.request_plan()
            return
        except WalkingError as exc:
            self.recorder.plan_changes_rejected += 1
            self.plan_errors.append(str(exc))
            return
        self.current_plan = plan
        self.recorder.plan_changes_applied += 1

    # ------------------------------------------------------------ the cycle
    def observe(self, observation: Observation) -> None:
        """Record an observation (the result of the last command) and feed the hand-eye correction.

        The correction compares the gripper of the measured configuration ``observation.q``
        (forward kinematics of the encoders and the base estimate: the frame the cameras
        measure the ball in) with the controller's model (``config.hand_correction``).
        Observations not later than the one of :meth:`start` are the state before the first
        command: they are kept but not recorded.
        """
        self.observation = observation
        if observation.ball is not None:
            self.ball = observation.ball
        if self.pg is None or observation.t <= self._t_start + 1e-12:
            return
        self.recorder.record(observation, self.pg.schedule)
        if (
            self.grasp is not None
            and isinstance(self.scene.goal, HandGoal)
            and self.config.hand_correction == "encoders"
        ):
            side = self.scene.goal.side
            measured = self.controller.gripper_pose(side, observation.q).translation
            self.grasp.observe(measured, self.controller, self.config.gait.dt)

    def command(self, dt: float) -> JointCommand:
        """The joint command of the next period from the last observation (:meth:`observe`).

        Before the first plan: the standing posture.

        Raises:
            LoopError: :meth:`begin` was not called, or ``dt`` is not the gait's control period.
        """
        if not self._begun or self.observation is None:
            raise LoopError("command: call begin(observation) first")
        if abs(dt - self.config.gait.dt) > 1e-12:
            raise LoopError(f"command: dt = {dt} s, but the loop runs at gait.dt = {self.config.gait.dt} s")
        if not self.poll_first_plan():
            return JointCommand(self.q_cmd[7:].copy(), np.zeros(len(self.robot.joint_names)))
        rec = self.recorder
        pg = self.pg
        assert pg is not None
        c0 = time.perf_counter()
        for u in self.plans.poll():
            if u.plan is not None:
                self._apply_plan(u.plan)
            else:
                self.plan_errors.append(u.error or "")
        if self.grasp is not None and not isinstance(self.scene.goal, HandGoal):  # an event gave a stance goal
            assert self.sample is not None
            self.grasp.cancel(self.sample, self.controller)
            self.grasp = None
        if self.grasp is not None:
            self._track_ball()
        if self.config.gaze and self.controller.gaze_task is not None:
            self._update_gaze()
        c1 = time.perf_counter()
        sample = pg.step()
        if self.grasp is not None:
            assert self.current_plan is not None
            sample = self.grasp.apply(sample, pg.schedule, self.current_plan, self.controller)
        m0 = self.observation
        assert self._com_prev is not None
        com_vel = (m0.com - self._com_prev) / dt
        self._com_prev = m0.com.copy()
        command = self.stabilizer.correct(sample, m0.com, com_vel, m0.zmp, m0.support)
        command = self.foothold.correct(command, m0.left.xy_yaw, m0.right.xy_yaw)
        c2 = time.perf_counter()
        q_prev = self.q_cmd
        self.q_cmd = self.controller.step(command)
        c3 = time.perf_counter()
        self.sample = sample
        replan = c1 - c0 + (self._event_s or 0.0)
        if self._event_s is not None or replan > 1e-3:  # the replanning part: events, plans, ball
            rec.time("replan", replan)
        self._event_s = None
        rec.time("pattern_generator", c2 - c1)
        rec.time("controller", c3 - c2)
        return JointCommand(self.q_cmd[7:].copy(), (self.q_cmd[7:] - q_prev[7:]) / dt)

    def cycle(self, observation: Observation, dt: float) -> JointCommand:
        """One control period: :meth:`observe` the observation, then the :meth:`command`."""
        self.observe(observation)
        return self.command(dt)

    def _track_ball(self) -> None:
        """The ball at rest away from the goal becomes the goal (replan while steps remain); the reach follows it."""
        assert self.grasp is not None and isinstance(self.scene.goal, HandGoal) and self.pg is not None
        assert self.sample is not None and self.observation is not None
        if self.scene.goal.side != self.grasp.side:  # an event gave the ball to the other hand
            self.grasp.switch_side(self.scene.goal.side, self.sample, self.controller)
        goal = np.asarray(self.scene.goal.point, dtype=float)
        ball = self.ball
        sent, self._ball_sent = self._ball_sent, False
        if ball is not None and ball.seen and ball.speed <= self.config.ball_rest_speed:
            d = float(np.linalg.norm(ball.position - goal))
            far = d > self.config.grasp.retarget_distance
            if far or (sent and d > 0.0):  # perception's change filter already judged a sent ball significant
                self.scene = self.scene.with_goal(HandGoal(_point3(ball.position), self.scene.goal.side))
                self.recorder.retargets += 1
                goal = ball.position
                if far and self._replan_worthwhile():
                    self.request_plan()
        if not np.array_equal(goal, self.grasp.target):  # moved or just seen elsewhere
            self.grasp.retarget(self.t, goal)

    def _update_gaze(self) -> None:
        """Point the head camera at :func:`~stepopt.loop.gaze.gaze_target` (or release it)."""
        assert self.pg is not None
        sched = self.pg.schedule
        key = (id(self.scene), id(sched), sched.n_started(self.t))  # the target changes with these only
        if key != self._gaze_key:
            self._gaze_key, self._gaze_point = key, gaze_target(self.scene, sched, self.t)
        target = None if self.reaching else self._gaze_point  # the neck is the balance's during a reach
        if target is None and self.gaze is None:
            return
        if target is not None and self._neck is not None and self.controller.gaze_task is not None:
            limits, joint = self._neck
            kin = self.controller.stack.kinematics  # at the configuration of the last control step
            cam = kin.placement(self.controller.gaze_task.frame_id).translation
            m = self.robot.model
            neck_base = kin.data.oMi[m.parents[joint]].rotation @ m.jointPlacements[joint].rotation
            target = reachable(target, cam, neck_base, limits)
        if target is None:
            if self.gaze is not None:
                self.gaze = None
                self.controller.set_gaze_target(None)
            return
        if self.gaze is None or not np.array_equal(target, self.gaze):
            self.gaze = target.copy()
            self.controller.set_gaze_target(self.gaze)

    # ------------------------------------------------------------ status
    @property
    def walk_done(self) -> bool:
        """The walk and the reach are over (the pattern generator finished, the hand arrived)."""
        if self.pg is None or not self.pg.finished:
            return False
        return self.grasp is None or (self.grasp.finished_at is not None and self.t >= self.grasp.finished_at)

    def goal_error(self) -> float | None:
        """Distance [m] between the observed final stance midpoint and a stance goal."""
        g, m = self.scene.goal, self.observation
        if not isinstance(g, StanceGoal) or m is None:
            return None
        mid = 0.5 * (m.left.xy_yaw[:2] + m.right.xy_yaw[:2])
        return float(math.hypot(mid[0] - g.x, mid[1] - g.y))

    def grasp_error(self) -> float | None:
        """Distance [m] between the observed grasping gripper and the observed ball; ``None`` without a hand goal."""
        g, m = self.scene.goal, self.observation
        if not isinstance(g, HandGoal) or m is None or m.ball is None or g.side not in m.grippers:
            return None
        return float(np.linalg.norm(m.grippers[g.side] - m.ball.position))

    def summary(self, wall_time_s: float, setup_time_s: float | None = None) -> Summary:
        """The summary now, for a loop that ran ``wall_time_s`` [s]."""
        if self.pg is None:
            raise LoopError("summary: the walk never started (no first plan)")
        return self.recorder.summary(
            schedule=self.pg.schedule,
            sim_time_s=self.t,
            wall_time_s=wall_time_s,
            grasp_error_m=self.grasp_error(),
            goal_error_m=self.goal_error(),
            setup_time_s=setup_time_s,
            plan_errors=len(self.plan_errors),
            grasp_restarts=self.grasp.restarts if self.grasp is not None else 0,
        )
