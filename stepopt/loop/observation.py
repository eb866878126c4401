"""What the walking loop reads from the robot every control cycle, and what it sends back.

The loop (:class:`~stepopt.loop.controller.WalkingLoop`) is a controller in the sense of
``cycle(observation, dt) -> command``: it never talks to a simulator. A plant (the
PyBullet one is :class:`stepopt.sim.plant.Plant`; a real robot's would read its sensors)
produces an :class:`Observation` and applies a :class:`JointCommand`.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from stepopt.footsteps.step import Side


@dataclass(frozen=True)
class SoleState:
    """One sole, measured.

    Attributes:
        pose: World placement of the sole frame (centre of the sole, z out of it).
        force: Sum of the contact forces on the sole, world frame [N] (mean over the cycle).
        normal_force: Their component along world z [N].
        in_contact: The sole carries at least the contact threshold.
    """

    pose: pin.SE3
    force: NDArray[np.float64]
    normal_force: float
    in_contact: bool

    @property
    def xy_yaw(self) -> NDArray[np.float64]:
        """``(x, y, yaw)`` of the sole frame [m, rad] (yaw of its x axis projected on the ground)."""
        R = self.pose.rotation
        return np.array([self.pose.translation[0], self.pose.translation[1], math.atan2(R[1, 0], R[0, 0])])


@dataclass(frozen=True)
class ObjectObservation:
    """An object the robot sees: its centre [m] (world frame), speed [m/s] and whether it is seen.

    Attributes:
        position: Centre of the object [m], world frame.
        speed: Speed of the centre [m/s] (0 if unknown).
        seen: ``False`` when the object is not in view or lost (``position`` is then the last one).
    """

    position: NDArray[np.float64]
    speed: float = 0.0
    seen: bool = True


@dataclass(frozen=True)
class Observation:
    """The robot's state at one control cycle.

    Attributes:
        t: Time [s].
        q: Pinocchio configuration (nq,): base frame xyz [m], quaternion xyzw, joints [rad].
        v: Velocity (nv,): base linear and angular velocity in the base frame [m/s, rad/s]
            (Pinocchio's free-flyer convention), joints [rad/s].
        com: Centre of mass (3,) [m], world frame.
        left, right: The soles.
        zmp: Measured ZMP (2,) [m], or ``None`` when nothing touches the robot.
        support: Support polygon vertices (k, 2) [m], counter-clockwise; (0, 2) when no sole is in contact.
        zmp_in_support: ZMP at least the sensor margin inside the support polygon.
        fall_reason: Why the robot is considered fallen, or ``None``.
        obstacle_contact: Some robot link touches a bar or a box.
        grippers: Measured position [m] of each gripper frame (a motion-capture marker's view;
            empty when the plant has none).
        ball: The ball of a hand goal as seen, or ``None`` (no ball, or no such sensor).
    """

    t: float
    q: NDArray[np.float64]
    v: NDArray[np.float64]
    com: NDArray[np.float64]
    left: SoleState
    right: SoleState
    zmp: NDArray[np.float64] | None
    support: NDArray[np.float64]
    zmp_in_support: bool
    fall_reason: str | None
    obstacle_contact: bool
    grippers: Mapping[Side, NDArray[np.float64]] = field(default_factory=dict)
    ball: ObjectObservation | None = None

    @property
    def fell(self) -> bool:
        return self.fall_reason is not None

    def sole(self, side: Side) -> SoleState:
        return self.left if side == "left" else self.right

    @property
    def base(self) -> pin.SE3:
        """World placement of the base frame."""
        return pin.XYZQUATToSE3(self.q[:7])


@dataclass(frozen=True)
class JointCommand:
    """Joint targets of one control cycle, in the robot's joint order.

    Attributes:
        q: Position targets [rad].
        qd: Feed-forward velocities [rad/s].
    """

    q: NDArray[np.float64]
    qd: NDArray[np.float64]
