"""A simulated walk: the walking loop (:class:`~stepopt.loop.WalkingLoop`) joined to the PyBullet plant.

Every control period ``T = gait.dt`` (5 ms)::

    events due      → the world changes (Plant.set_scene) and the loop learns of it
                      (WalkingLoop.apply_events: replanning with the committed steps)
    command = loop.command(T)             (plans, pattern generator, stack of tasks)
    plant.apply(command); T / time_step physics steps
    observation = plant.observe(t) → loop.observe(observation)

With perception (``config.perception``, a :class:`~stepopt.sim.perception_link.StereoConfig`)
the robot learns of the bar and the ball through its cameras only:

    perception results → PerceivedScene.offer: the bar as an obstacle update, the ball
                         as the hand target (change filters; lost targets send nothing)
    events due         → the world changes; the loop is told only what it cannot see
                         (a new stance goal, a moved box or hole, a switch of hand), not
                         the perceived bar moved or the ball put elsewhere
    observation        → the loop gets it without the ground-truth ball and grippers
    every 1 / rate s   → a frame is asked for (PerceptionLink.request) with the measured
                         configuration and the world's truth (for the renderer)

The gaze task is switched on (``LoopConfig.gaze``). The truth of each frame (ball, bar)
is kept for the summary's errors only; ``grasp_error_m`` is then PyBullet's gripper
against PyBullet's ball, and ``bar_clearance_m`` the landed soles against the true bars.

:meth:`Simulation.start` builds nothing new: it gives the loop the first observation,
waits (on the plan source, with a timeout) for the first plan, puts the robot on the
posture the loop starts from and only then starts the clock, so scripted events keep
their times whatever the planner's latency. ``real_time`` paces the loop to the wall
clock; by default it runs as fast as it can.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field, replace

import numpy as np
from shapely.geometry import LineString, Polygon

from stepopt.geometry.obstacles import Bar
from stepopt.loop import LoopConfig, Observation, PlanSource, Summary, WalkingLoop
from stepopt.loop.events import Event, EventScript, apply_event
from stepopt.loop.perceived import ObjectTruth, PerceivedScene, PerceptionRecorder
from stepopt.perception.pipeline import PerceptionResult
from stepopt.robot import Robot, load_robot
from stepopt.scene import HandGoal, Scene
from stepopt.sim.perception_link import FrameRequest, InProcessStereo, PerceptionLink, StereoConfig, world_truth
from stepopt.sim.plant import Plant, PlantConfig
from stepopt.sim.world import SimulationError


@dataclass(frozen=True)
class SimConfig:
    """A simulated run.

    Attributes:
        loop: The walking loop (gait, controller, planner, grasp, ...).
        plant: World, sensors and motors.
        settle_time: Simulated time after the walk has finished (and after the
            last event) before the run ends [s].
        max_time: Simulated time after which the run ends regardless [s].
        fall_grace: Simulated time kept after a fall is detected [s].
        perception: See the bar and the ball with the head cameras (module docstring); ``None``:
            the loop is told the ground truth.
    """

    loop: LoopConfig = field(default_factory=LoopConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    settle_time: float = 1.0
    max_time: float = 120.0
    fall_grace: float = 0.0
    perception: StereoConfig | None = None


CycleCallback = Callable[["Simulation", Observation], None]


class Simulation:
    """One simulated walk through ``scene`` (see the module docstring).

    Example::

        sim = Simulation(load_scene("models/scenes/sim_holes.json"), InProcessPlanner())
        summary = sim.run()
        print(summary.to_json())

    Args:
        scene: The scene (start stance, goal, obstacles).
        plans: Where plans come from.
        events: Scripted scene changes.
        config: Run parameters.
        robot: The robot (default :func:`load_robot`).
        gui: Open PyBullet's GUI instead of DIRECT.
        on_cycle: Called after every control cycle with the simulation and the observation.
        plan_timeout: Wall time to wait for the first plan [s].
        real_time: Pace the loop to the wall clock.
        perception: Where frames are processed when ``config.perception`` is set (default: rendered in
            this process, :class:`~stepopt.sim.perception_link.InProcessStereo`).

    Raises:
        SimulationError: PyBullet cannot be set up as asked.
        PerceptionError: perception is asked for, but the scene has no bar and no ball.
    """

    def __init__(
        self,
        scene: Scene,
        plans: PlanSource,
        events: Sequence[Event] = (),
        config: SimConfig | None = None,
        robot: Robot | None = None,
        gui: bool = False,
        on_cycle: CycleCallback | None = None,
        plan_timeout: float = 30.0,
        real_time: bool = False,
        perception: PerceptionLink | None = None,
    ) -> None:
        t0 = time.perf_counter()
        self.config = config or SimConfig()
        self.robot = robot or load_robot()
        self.script = EventScript(tuple(events))
        self.on_cycle = on_cycle
        self.plan_timeout = plan_timeout
        self.real_time = real_time
        self.stereo = self.config.perception
        loop_config = self.config.loop if self.stereo is None else replace(self.config.loop, gaze=True)
        self.plant = Plant(scene, self.robot, self.config.plant, gui=gui)
        self.dt = self.config.loop.gait.dt
        self.perception: PerceptionLink | None = None
        self.perceived: PerceivedScene | None = None
        self.perception_recorder: PerceptionRecorder | None = None
        self.perception_results: list[PerceptionResult] = []
        """The perception results that arrived in the last cycle (oldest first), for ``on_cycle`` (a recording)."""
        try:
            self.loop = WalkingLoop(self.robot, scene, plans, loop_config)
            self._substeps = self.plant.substeps(self.dt)
            if self.stereo is not None:
                self.perception = perception or InProcessStereo(self.plant.world, scene, self.stereo)
                self.perceived = PerceivedScene(scene, self.stereo.perceived, self.plant.world.params.ball_radius)
                cam = self.stereo.camera
                self.perception_recorder = PerceptionRecorder(cam.rate, (cam.width, cam.height), self.stereo.keep_trace)
        except BaseException:
            self.plant.close()
            raise
        self._frames: dict[float, tuple[ObjectTruth, float]] = {}  # stamp -> truth, wall time asked
        self._next_frame = 0.0
        self.frame_requested_at: float | None = None  # stamp of the last frame asked for [s]
        self.truth: Observation | None = None  # the last observation with the ground truth (summary only)
        self._setup_s = time.perf_counter() - t0
        self._started = False
        self._done_at: float | None = None

    @property
    def t(self) -> float:
        """Simulation time [s]."""
        return self.loop.t

    @property
    def world(self):
        return self.plant.world

    def start(self) -> None:
        """First observation, first plan (waited for), the robot put on the loop's start posture.

        Raises:
            InfeasibleError: the first request was answered with an error.
            SimulationError: no plan within ``plan_timeout``.
        """
        t0 = time.perf_counter()
        self.loop.begin(self._for_loop(self.plant.observe(0.0)))
        deadline = time.monotonic() + self.plan_timeout
        while not self.loop.poll_first_plan():
            left = deadline - time.monotonic()
            if left <= 0.0:
                raise SimulationError(f"no plan within {self.plan_timeout:g} s; is the planner service running?")
            self.loop.plans.wait(min(left, 1.0))
        self.plant.reset(self.loop.initial_configuration())
        obs = self.plant.observe(0.0)
        self.loop.start(self._for_loop(obs))
        self._setup_s += time.perf_counter() - t0
        self._started = True

    def _for_loop(self, obs: Observation) -> Observation:
        """What the loop is given: with perception, the observation without the ground-truth ball and grippers."""
        self.truth = obs
        if self.stereo is None:
            return obs
        return replace(obs, ball=None, grippers={})

    def _told(self, events: Sequence[Event]) -> list[Event]:
        """The events the loop is told of (module docstring): all of them without perception."""
        if self.perceived is None:
            return list(events)
        out = []
        known = self.loop.scene
        for ev in events:
            if ev.move is not None and ev.move.obstacle == self.perceived.bar_index:
                continue  # the perceived bar: seen, not told
            if isinstance(ev.goal, HandGoal) and isinstance(known.goal, HandGoal):
                if ev.goal.side == known.goal.side:
                    continue  # the ball put elsewhere: seen, not told
                ev = replace(ev, goal=HandGoal(known.goal.point, ev.goal.side))  # the other hand: told
            out.append(ev)
            known = apply_event(known, ev)
        return out

    def _perceive(self) -> None:
        """Results that arrived → the loop's scene (bar, ball) and the summary's figures."""
        assert self.perception is not None and self.perceived is not None and self.perception_recorder is not None
        now = time.perf_counter()
        self.perception_results = self.perception.poll()
        for result in self.perception_results:
            truth, asked = self._frames.pop(result.stamp, (None, None))
            k = self.perceived.bar_index
            known = self.loop.scene.obstacles[k] if k is not None else None  # the planner's when the frame came
            sent = self.perceived.offer(result, self.loop)
            self.perception_recorder.record(
                result, truth, sent, None if asked is None else now - asked, known if isinstance(known, Bar) else None
            )

    def _request_frame(self, obs: Observation) -> None:
        """Ask for a frame when one is due (every ``1 / rate`` s of simulation time)."""
        assert self.perception is not None and self.stereo is not None and self.perception_recorder is not None
        if obs.t < self._next_frame - 1e-9:
            return
        self._next_frame = max(self._next_frame + 1.0 / self.stereo.camera.rate, obs.t)
        truth = world_truth(self.plant.world, obs.q, obs.t)  # in simulation the measured q is exact
        bar_index = self.perceived.bar_index if self.perceived is not None else None
        self._frames[obs.t] = (truth.objects(bar_index), time.perf_counter())
        self.perception_recorder.requested += 1
        self.frame_requested_at = obs.t
        self.perception.request(FrameRequest(obs.t, obs.q, truth))

    def cycle(self) -> Observation:
        """One control period: perception results, events, command, physics, observation, frame request."""
        loop, rec = self.loop, self.loop.recorder
        c0 = time.perf_counter()
        if self.perception is not None:
            self._perceive()
        events = self.script.due(self.t)
        if events:
            scene = self.plant.scene
            for ev in events:
                scene = apply_event(scene, ev)
            self.plant.set_scene(scene)
            loop.apply_events(self._told(events))
        command = loop.command(self.dt)
        c3 = time.perf_counter()
        self.plant.apply(command)
        self.plant.step(self._substeps)
        c4 = time.perf_counter()
        obs = self.plant.observe(self.t)
        loop.observe(self._for_loop(obs))
        c5 = time.perf_counter()
        if self.perception is not None:
            self._request_frame(obs)
            rec.time("perception", time.perf_counter() - c5)
        rec.time("physics", c4 - c3)
        rec.time("measurement", c5 - c4)
        rec.time("cycle", time.perf_counter() - c0)
        if self.on_cycle is not None:
            self.on_cycle(self, obs)
        return obs

    def finished(self) -> bool:
        """The walk (and reach) is over, no event is pending and ``settle_time`` has passed; or fallen; or
        ``max_time``."""
        cfg, rec = self.config, self.loop.recorder
        if self.t >= cfg.max_time - 1e-9:
            return True
        if rec.fell:
            return self.t >= (rec.fall_time or 0.0) + cfg.fall_grace - 1e-9
        if self.loop.walk_done and self.script.pending == 0:
            if self._done_at is None:
                self._done_at = self.t
            return self.t >= self._done_at + cfg.settle_time - 1e-9
        self._done_at = None
        return False

    def run(self) -> Summary:
        """Run until :meth:`finished`; return the summary (the plant is closed)."""
        try:
            if not self._started:
                self.start()
            t0 = time.perf_counter()
            while not self.finished():
                self.cycle()
                if self.real_time:
                    lag = self.t - (time.perf_counter() - t0)
                    if lag > 0.0:
                        time.sleep(lag)  # pacing to the wall clock, not synchronisation
            return self.summary(time.perf_counter() - t0)
        finally:
            if self.perception is not None:
                self.perception.close()
            self.plant.close()

    def summary(self, wall_time_s: float) -> Summary:
        """The loop's summary, with the truth-based figures of a run with perception."""
        s = self.loop.summary(wall_time_s, self._setup_s)
        s = replace(s, bar_clearance_m=bar_clearance(self.plant.scene, s, self.robot))
        if self.stereo is None or self.perception_recorder is None:
            return s
        perception = self.perception_recorder.summary(s.sim_time_s, wall_time_s)
        if self.perception_recorder.trace is not None:
            perception["trace"] = self.perception_recorder.trace
        return replace(
            s,
            grasp_error_m=self._true_grasp_error(),
            perception=perception,
            calibration=self.stereo.calibration_summary(self.robot),
        )

    def _true_grasp_error(self) -> float | None:
        """PyBullet's gripper against PyBullet's ball at the end [m] (``None`` without a hand goal)."""
        goal, m = self.loop.scene.goal, self.truth
        if not isinstance(goal, HandGoal) or m is None or m.ball is None or goal.side not in m.grippers:
            return None
        return float(np.linalg.norm(m.grippers[goal.side] - m.ball.position))


def bar_clearance(scene: Scene, summary: Summary, robot: Robot) -> float | None:
    """Smallest distance [m] between a landed sole (its measured rectangle) and a bar of ``scene``
    (negative when one overlaps); ``None`` without bars or landings."""
    bars = [o for o in scene.obstacles if isinstance(o, Bar)]
    if not bars or not summary.landings:
        return None
    hl, hw = 0.5 * robot.config.sole_length, 0.5 * robot.config.sole_width
    corners = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    best = math.inf
    for landing in summary.landings:
        x, y, yaw = landing.measured
        R = np.array([[math.cos(yaw), -math.sin(yaw)], [math.sin(yaw), math.cos(yaw)]])
        sole = Polygon(corners @ R.T + np.array([x, y]))
        for b in bars:
            axis = LineString([(b.x0, b.y0), (b.x1, b.y1)])
            d = sole.distance(axis) - b.radius if not sole.intersects(axis) else -b.radius
            best = min(best, float(d))
    return best
