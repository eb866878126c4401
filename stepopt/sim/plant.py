"""The PyBullet plant: the world of a scene, the robot's sensors and its joint motors.

It turns a :class:`~stepopt.loop.observation.JointCommand` into motor targets,
steps the physics, and reports an :class:`~stepopt.loop.observation.Observation`:

    motors: position control toward q[7:] with the feed-forward velocity,
            at most the URDF efforts (PyBullet's POSITION_CONTROL)
    T / time_step physics steps (1 kHz), contacts accumulated
    observation (base, joints, soles, ZMP, fall, grippers, ball)

Scene changes (an obstacle moved, the ball put elsewhere) happen to the world through
:meth:`Plant.set_scene`; what the robot learns of them is the loop's business.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
import pybullet as pb
from numpy.typing import NDArray

from stepopt.loop.observation import JointCommand, Observation
from stepopt.robot import Robot
from stepopt.scene import Scene
from stepopt.sim.sensors import SensorParams, Sensors
from stepopt.sim.world import SimulationError, World, WorldParams, build_world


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
class PlantConfig:
    """The simulated robot and world.

    Attributes:
        world: Physics and geometry.
        sensors: Contact, fall and ZMP thresholds.
        motors: Joint position control.
    """

    world: WorldParams = field(default_factory=WorldParams)
    sensors: SensorParams = field(default_factory=SensorParams)
    motors: MotorParams = field(default_factory=MotorParams)


class Plant:
    """The world of ``scene`` in PyBullet (DIRECT, or GUI with ``gui``), its sensors and motors.

    Args:
        scene: The scene (start stance, obstacles; a hand goal puts a ball in the world).
        robot: The robot.
        config: World, sensors and motors.
        gui: Open PyBullet's GUI (needs a display).

    Raises:
        SimulationError: PyBullet cannot connect or load the robot.
    """

    def __init__(self, scene: Scene, robot: Robot, config: PlantConfig | None = None, gui: bool = False) -> None:
        self.config = config or PlantConfig()
        self.robot = robot
        self.world: World = build_world(scene, robot, self.config.world, gui=gui)
        try:
            self.sensors = Sensors(self.world, self.config.sensors)
        except BaseException:
            self.world.close()
            raise

    @property
    def scene(self) -> Scene:
        """The scene as it is in the world now."""
        return self.world.scene

    def substeps(self, dt: float) -> int:
        """Physics steps per control period ``dt`` [s].

        Raises:
            SimulationError: ``dt`` is not a multiple of the physics time step.
        """
        n = dt / self.config.world.time_step
        if abs(n - round(n)) > 1e-9 or round(n) < 1:
            raise SimulationError(
                f"control period {dt} s must be a multiple of world.time_step {self.config.world.time_step} s"
            )
        return int(round(n))

    def reset(self, q: NDArray[np.float64]) -> None:
        """Teleport the robot to the configuration ``q`` (nq,), at rest, motors holding its joints."""
        self.world.set_configuration(q)
        self.apply(JointCommand(np.asarray(q[7:], dtype=float), np.zeros(len(self.robot.joint_names))))

    def apply(self, command: JointCommand) -> None:
        """Joint motor targets: positions, feed-forward velocities, at most the scaled URDF efforts."""
        w, m = self.world, self.config.motors
        n = len(command.q)
        pb.setJointMotorControlArray(
            w.body,
            w.joint_indices,
            pb.POSITION_CONTROL,
            targetPositions=command.q.tolist(),
            targetVelocities=command.qd.tolist(),
            forces=(m.effort_scale * w.effort_limits).tolist(),
            positionGains=[m.position_gain] * n,
            velocityGains=[m.velocity_gain] * n,
            physicsClientId=w.client,
        )

    def step(self, n: int) -> None:
        """``n`` physics steps, the contacts of each accumulated for the next observation."""
        for _ in range(n):
            self.world.step()
            self.sensors.accumulate()

    def observe(self, t: float) -> Observation:
        """The robot now, stamped ``t`` [s] (contact quantities averaged since the last observation)."""
        return self.sensors.measure(t)

    def set_scene(self, scene: Scene) -> None:
        """Apply ``scene`` (same obstacle list, possibly moved; possibly another goal) to the world."""
        self.world.set_scene(scene)

    def close(self) -> None:
        """Disconnect PyBullet."""
        self.world.close()

    def __enter__(self) -> Plant:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
