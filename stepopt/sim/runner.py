"""A simulated walk: the walking loop (:class:`~stepopt.loop.WalkingLoop`) joined to the PyBullet plant.

Every control period ``T = gait.dt`` (5 ms)::

    events due      → the world changes (Plant.set_scene) and the loop learns of it
                      (WalkingLoop.apply_events: replanning with the committed steps)
    command = loop.command(T)             (plans, pattern generator, stack of tasks)
    plant.apply(command); T / time_step physics steps
    observation = plant.observe(t) → loop.observe(observation)

:meth:`Simulation.start` builds nothing new: it gives the loop the first observation,
waits (on the plan source, with a timeout) for the first plan, puts the robot on the
posture the loop starts from and only then starts the clock, so scripted events keep
their times whatever the planner's latency. ``real_time`` paces the loop to the wall
clock; by default it runs as fast as it can.
"""

from __future__ import annotations

import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field

from stepopt.loop import LoopConfig, Observation, PlanSource, Summary, WalkingLoop
from stepopt.loop.events import Event, EventScript, apply_event
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene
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
    """

    loop: LoopConfig = field(default_factory=LoopConfig)
    plant: PlantConfig = field(default_factory=PlantConfig)
    settle_time: float = 1.0
    max_time: float = 120.0
    fall_grace: float = 0.0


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

    Raises:
        SimulationError: PyBullet cannot be set up as asked.
    """

    def __init__(self, scene: Scene, plans: PlanSource, events: Sequence[Event] = (),
                 config: SimConfig | None = None, robot: Robot | None = None, gui: bool = False,
                 on_cycle: CycleCallback | None = None, plan_timeout: float = 30.0, real_time: bool = False) -> None:
        t0 = time.perf_counter()
        self.config = config or SimConfig()
        self.robot = robot or load_robot()
        self.script = EventScript(tuple(events))
        self.on_cycle = on_cycle
        self.plan_timeout = plan_timeout
        self.real_time = real_time
        self.plant = Plant(scene, self.robot, self.config.plant, gui=gui)
        self.loop = WalkingLoop(self.robot, scene, plans, self.config.loop)
        self.dt = self.config.loop.gait.dt
        try:
            self._substeps = self.plant.substeps(self.dt)
        except BaseException:
            self.plant.close()
            raise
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
        self.loop.begin(self.plant.observe(0.0))
        deadline = time.monotonic() + self.plan_timeout
        while not self.loop.poll_first_plan():
            left = deadline - time.monotonic()
            if left <= 0.0:
                raise SimulationError(f"no plan within {self.plan_timeout:g} s; is the planner service running?")
            self.loop.plans.wait(min(left, 1.0))
        self.plant.reset(self.loop.initial_configuration())
        self.loop.start(self.plant.observe(0.0))
        self._setup_s += time.perf_counter() - t0
        self._started = True

    def cycle(self) -> Observation:
        """One control period: events, command, physics, observation."""
        loop, rec = self.loop, self.loop.recorder
        c0 = time.perf_counter()
        events = self.script.due(self.t)
        if events:
            scene = self.plant.scene
            for ev in events:
                scene = apply_event(scene, ev)
            self.plant.set_scene(scene)
            loop.apply_events(events)
        command = loop.command(self.dt)
        c3 = time.perf_counter()
        self.plant.apply(command)
        self.plant.step(self._substeps)
        c4 = time.perf_counter()
        obs = self.plant.observe(self.t)
        loop.observe(obs)
        c5 = time.perf_counter()
        rec.time("physics", c4 - c3)
        rec.time("measurement", c5 - c4)
        rec.time("cycle", c5 - c0)
        if self.on_cycle is not None:
            self.on_cycle(self, obs)
        return obs

    def finished(self) -> bool:
        """The walk (and reach) is over, no event is pending and ``settle_time`` has passed; or fallen; or ``max_time``."""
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
            return self.loop.summary(time.perf_counter() - t0, self._setup_s)
        finally:
            self.plant.close()
