"""The reach of a grasp: from the end of the walk to the planned whole-body posture.

A whole-body plan gives the final posture ``q_p`` (base pose and joints) with
which the gripper reaches the target from the final stance. Over ``[t0, t1]``
(``t1 = t0 + duration``) the controller's references move there:

- gripper (6D): the cubic spline of :class:`~stepopt.control.spline.WaypointTrajectory`
  from its pose ``h0`` at ``t0`` through the way-point
  ``w = t + lift e_z - approach u`` (``u``: horizontal unit vector from the
  gripper at ``t0`` to the target ``t``; at ``t0 + waypoint_fraction (t1 - t0)``)
  to ``(R_g(q_p), t)``, ``R_g`` the planned gripper orientation. When ``w`` is
  above ``h0`` (an object on a table) the hand first rises: a way-point
  ``(h0,x, h0,y, w_z)`` at ``t0 + rise_fraction (t1 - t0)`` (``rise_first``), so it
  crosses a table's edge above the top; without it the spline moved the hand
  sideways while still below the top, and a hand hanging beside a table slid up
  its side;
- waist orientation: geodesic from its reference at ``t0`` to the planned base
  orientation ``R_b(q_p)``, smoothstep timing;
- CoM: the pattern generator's CoM ``c_pg(t)`` blended into the planned CoM
  ``c_p = c(q_p)`` with the smoothstep ``σ(t)`` (``σ = 3τ² - 2τ³``, ``τ = (t - t0)/(t1 - t0)``)::

      c* = (1 - σ) c_pg + σ c_p,    ċ* = (1 - σ) ċ_pg + σ̇ (c_p - c_pg)

  and the reference ZMP with it, ``p* = (1 - σ) p_pg + σ c_p,xy`` (quasi-static:
  the motion is slow, so the ZMP stays under the CoM);
- hand-eye correction: the controller integrates its own kinematics, and the
  robot in the world (compliant joints, soles rolled on an edge) puts the hand
  elsewhere by ``d = h_measured - h_model``. During the reach the gripper target
  is shifted by ``-d̂``, ``d̂`` the first-order low-pass of ``d``
  (``servo_time_constant``, at most ``servo_max``), so the measured gripper goes
  to the target (what a camera seeing hand and ball gives on a robot);
- posture (lowest priority): from ``t_prep`` (the lift-off of the last step, so the
  arm is prepared before the last step lands) the reference moves from the
  walking posture to the planned joints with the same smoothstep over ``[t_prep, t1]``.

All positions [m], times [s], world frame.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np
import pinocchio as pin

from stepopt.control.errors import ControlError
from stepopt.control.spline import WaypointTrajectory
from stepopt.robot import Robot

if TYPE_CHECKING:
    from stepopt.planner.plan import Plan
    from stepopt.walking import WalkingSample


@dataclass(frozen=True)
class GraspParams:
    """Timing and shape of the reach.

    Attributes:
        duration: ``t1 - t0``: hand, waist and CoM motion [s].
        waypoint_fraction: When the hand passes the way-point, as a fraction of ``duration``, in (0, 1).
        rise_first: A hand below the way-point first rises straight up to its height.
        rise_fraction: When it is there, as a fraction of ``duration``, in (0, ``waypoint_fraction``).
        rise_min: The rise way-point is used when the way-point is this much above the hand [m].
        approach: The way-point is this far back from the target, horizontally [m].
        lift: ... and this far above it [m].
        retarget_distance: A target that moves more than this is followed [m] (new spline,
            and a new plan while steps remain).
        min_retarget_time: A retargeted hand spline lasts at least this long [s].
        start_delay: The reach starts this long after the last touch-down [s].
        release_time: A reach given up (the footsteps changed) returns to the walking
            references over this time [s] (:class:`GraspRelease`).
        servo: Apply the hand-eye correction.
        servo_time_constant: Its low-pass time constant [s].
        servo_max: Its largest norm [m].
    """

    duration: float = 3.0
    waypoint_fraction: float = 0.6
    rise_first: bool = True
    rise_fraction: float = 0.3
    rise_min: float = 0.03
    approach: float = 0.08
    lift: float = 0.10
    retarget_distance: float = 0.01
    min_retarget_time: float = 1.0
    start_delay: float = 0.0
    release_time: float = 0.8
    servo: bool = True
    servo_time_constant: float = 0.3
    servo_max: float = 0.06

    def __post_init__(self) -> None:
        for name in (
            "duration",
            "approach",
            "lift",
            "retarget_distance",
            "min_retarget_time",
            "start_delay",
            "release_time",
            "servo_time_constant",
            "servo_max",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ControlError(f"grasp.{name}: {v} must be a finite number >= 0")
        if self.duration <= 0.0:
            raise ControlError(f"grasp.duration: {self.duration} s must be > 0")
        if not 0.0 < self.waypoint_fraction < 1.0:
            raise ControlError(f"grasp.waypoint_fraction: {self.waypoint_fraction} must be in (0, 1)")
        if not 0.0 < self.rise_fraction < self.waypoint_fraction:
            raise ControlError(
                f"grasp.rise_fraction: {self.rise_fraction} must be in (0, waypoint_fraction = "
                f"{self.waypoint_fraction})"
            )
        if not (math.isfinite(self.rise_min) and self.rise_min >= 0.0):
            raise ControlError(f"grasp.rise_min: {self.rise_min} must be a finite number >= 0")


def smoothstep(t: float, t0: float, t1: float) -> tuple[float, float]:
    """``(σ, σ̇)`` of ``σ = 3τ² - 2τ³``, ``τ = clip((t - t0)/(t1 - t0), 0, 1)`` [-, 1/s]."""
    if t <= t0:
        return 0.0, 0.0
    if t >= t1:
        return 1.0, 0.0
    T = t1 - t0
    tau = (t - t0) / T
    return tau * tau * (3.0 - 2.0 * tau), 6.0 * tau * (1.0 - tau) / T


@dataclass(frozen=True)
class PlannedPosture:
    """The final whole-body configuration of a plan and what it implies.

    Attributes:
        q: Configuration (nq,): base xyz [m] + quaternion xyzw, joints [rad] in ``robot.joint_names`` order.
        gripper: Placement of the grasping gripper at ``q``.
        base_rotation: Orientation of the base (root link) at ``q``.
        com: CoM at ``q`` [m].
    """

    q: np.ndarray
    gripper: pin.SE3
    base_rotation: np.ndarray
    com: np.ndarray

    @classmethod
    def from_plan(cls, robot: Robot, plan: Plan, side: str) -> PlannedPosture:
        """From a whole-body plan (its :class:`~stepopt.planner.plan.WholeBodyResult`).

        Raises:
            ControlError: the plan has no final posture, or names unknown joints.
        """
        wb = plan.wholebody
        if wb is None:
            raise ControlError(
                "grasp: the plan has no final posture; hand goals need a plan from the whole-body planner"
            )
        unknown = sorted(set(wb.posture) - set(robot.joint_names))
        if unknown:
            raise ControlError(f"grasp: plan.posture names unknown joints {unknown}")
        joints = robot.q0_joints.copy()
        for k, name in enumerate(robot.joint_names):
            if name in wb.posture:
                joints[k] = float(wb.posture[name])
        base = np.asarray(wb.base, dtype=float)
        q = np.concatenate([base, joints])
        model = robot.model
        data = model.createData()
        com = pin.centerOfMass(model, data, q)
        pin.updateFramePlacements(model, data)
        frame = robot.config.left_gripper if side == "left" else robot.config.right_gripper
        gripper = data.oMf[model.getFrameId(frame)].copy()
        return cls(q, gripper, pin.XYZQUATToSE3(base).rotation.copy(), np.asarray(com).copy())


class GraspMotion:
    """References of the reach over ``[t0, t1]`` (see the module docstring).

    Created at ``t_prep`` (the posture starts moving); :meth:`start` at ``t0`` gives the
    gripper and waist trajectories, from the controller's state then.

    Args:
        planned: The plan's final posture.
        target: Position to bring the gripper to [m] (the measured ball centre).
        t0: Start of the reach [s].
        t_prep: Start of the posture preparation [s] (``<= t0``).
        posture0: Posture reference of the walk (nq - 7,) [rad].
        params: Timing and shape.
    """

    def __init__(
        self,
        planned: PlannedPosture,
        target: np.ndarray,
        t0: float,
        t_prep: float,
        posture0: np.ndarray,
        params: GraspParams = GraspParams(),
    ) -> None:
        if t_prep > t0 + 1e-9:
            raise ControlError(f"grasp: preparation start {t_prep} s is after the reach start {t0} s")
        self.params = params
        self.planned = planned
        self.t0, self.t_prep = float(t0), float(t_prep)
        self.t1 = self.t0 + params.duration  # end of the body motion (waist, CoM, posture) [s]
        self.posture0 = np.asarray(posture0, dtype=float).copy()
        self.target = np.asarray(target, dtype=float).reshape(3).copy()
        self.hand: WaypointTrajectory | None = None
        self.waist: WaypointTrajectory | None = None
        self.correction = np.zeros(3)  # d̂ [m]

    @property
    def started(self) -> bool:
        """The reach (hand and waist trajectories) has started."""
        return self.hand is not None

    def start(self, gripper0: pin.SE3, waist0: np.ndarray) -> None:
        """Begin the reach at ``t0`` from the gripper placement and the waist orientation (3, 3) then."""
        self.hand = self._hand_path(gripper0, self.target, self.t0, self.t1)
        self.waist = WaypointTrajectory(
            pin.SE3(np.asarray(waist0), np.zeros(3)), pin.SE3(self.planned.base_rotation, np.zeros(3)), self.t0, self.t1
        )

    def _hand_path(self, start: pin.SE3, target: np.ndarray, t0: float, t1: float) -> WaypointTrajectory:
        P = self.params
        goal = pin.SE3(self.planned.gripper.rotation, target)
        d = target[:2] - start.translation[:2]
        dist = float(np.linalg.norm(d))
        tw = t0 + P.waypoint_fraction * (t1 - t0)
        if dist < 1e-3 or P.approach + P.lift <= 0.0:
            return WaypointTrajectory(start, goal, t0, t1)
        u = np.array([d[0] / dist, d[1] / dist, 0.0])
        waypoint = target + np.array([0.0, 0.0, P.lift]) - min(P.approach, dist) * u
        h0 = start.translation
        if P.rise_first and waypoint[2] > h0[2] + P.rise_min:
            rise = np.array([h0[0], h0[1], waypoint[2]])
            tr = t0 + P.rise_fraction * (t1 - t0)
            return WaypointTrajectory(start, goal, t0, t1, [rise, waypoint], [tr, tw])
        return WaypointTrajectory(start, goal, t0, t1, [waypoint], [tw])

    def retarget(self, t: float, target: np.ndarray) -> None:
        """Follow a target that moved [m]: a new spline from the hand reference at ``t`` [s].

        The waist, CoM and posture keep their timing; the hand's end moves to at least
        ``t + min_retarget_time``.
        """
        self.target = np.asarray(target, dtype=float).reshape(3).copy()
        if self.hand is None:
            return
        if t <= self.t0:
            self.hand = self._hand_path(self.hand.start, self.target, self.t0, self.hand.t1)
            return
        t1 = max(self.hand.t1, t + self.params.min_retarget_time)
        self.hand = self._hand_path(self.hand(t).pose, self.target, t, t1)

    def observe(self, measured: np.ndarray, model: np.ndarray, dt: float) -> np.ndarray:
        """Update ``d̂`` from the measured and the model gripper positions [m] over ``dt`` [s].

        ``d̂ ← d̂ + dt / (τ + dt) (d - d̂)``, ``|d̂| <= servo_max``. Returns the target
        offset ``-d̂`` (zeros when ``servo`` is off or before the reach).
        """
        P = self.params
        if not P.servo or not self.started:
            return np.zeros(3)
        d = np.asarray(measured, dtype=float) - np.asarray(model, dtype=float)
        self.correction = self.correction + dt / (P.servo_time_constant + dt) * (d - self.correction)
        n = float(np.linalg.norm(self.correction))
        if n > P.servo_max:
            self.correction *= P.servo_max / n
        return -self.correction

    def posture_reference(self, t: float) -> np.ndarray:
        """Posture reference at ``t`` [s]: walking posture → planned joints over ``[t_prep, t1]``."""
        s, _ = smoothstep(t, self.t_prep, self.t1)
        return self.posture0 + s * (self.planned.q[7:] - self.posture0)

    def com_weight(self, t: float) -> tuple[float, float]:
        """``(σ, σ̇)`` of the CoM blend at ``t`` [s]."""
        return smoothstep(t, self.t0, self.t1)

    def blend(self, sample: WalkingSample) -> WalkingSample:
        """``sample`` with its CoM and ZMP references moved towards the planned CoM at ``sample.t``."""
        return blend_com(sample, self.planned.com, *self.com_weight(sample.t))

    @property
    def finished_at(self) -> float:
        """End of the reach (hand and body) [s]."""
        return self.t1 if self.hand is None else max(self.t1, self.hand.t1)


def blend_com(sample: WalkingSample, cp: np.ndarray, s: float, ds: float) -> WalkingSample:
    """``sample`` with ``c* = (1-σ) c_pg + σ c_p``, ``ċ* = (1-σ) ċ_pg + σ̇ (c_p - c_pg)``, ZMP to ``c_p,xy``."""
    if s == 0.0 and ds == 0.0:
        return sample
    c = np.asarray(sample.com, dtype=float)
    com = (1.0 - s) * c + s * cp
    vel = (1.0 - s) * np.asarray(sample.com_vel, dtype=float) + ds * (cp - c)
    acc = (1.0 - s) * np.asarray(sample.com_acc, dtype=float)
    zmp_ref = (1.0 - s) * np.asarray(sample.zmp_ref, dtype=float) + s * cp[:2]
    zmp = (1.0 - s) * np.asarray(sample.zmp, dtype=float) + s * cp[:2]
    return replace(sample, com=com, com_vel=vel, com_acc=acc, zmp_ref=zmp_ref, zmp=zmp)


class GraspRelease:
    """Return from a reach given up at ``t_c`` to the walking references over ``[t_c, t_c + T]``.

    The CoM blend weight goes from its value and rate ``(σ_c, σ̇_c)`` to ``(0, 0)`` along
    the cubic Hermite ``σ = (2τ³ - 3τ² + 1) σ_c + (τ³ - 2τ² + τ) T σ̇_c``,
    ``τ = (t - t_c)/T`` (so the CoM reference keeps its position and velocity); with
    ``ρ = smoothstep(t; t_c, t_c + T)`` the posture reference goes from the configuration
    at ``t_c`` to the walking posture and the waist from its reference at ``t_c`` to the
    walking one. The gripper task is dropped at ``t_c`` (the arm then follows the posture).

    Args:
        motion: The reach given up.
        t: ``t_c`` [s].
        joints: Joint configuration of the controller at ``t_c`` (nq - 7,) [rad].
        waist: Waist orientation reference at ``t_c`` (3, 3).
        waist_walk: Walking waist orientation reference (3, 3) (upright, heading of the feet).
    """

    def __init__(
        self, motion: GraspMotion, t: float, joints: np.ndarray, waist: np.ndarray, waist_walk: np.ndarray
    ) -> None:
        self.t0 = float(t)
        self.t1 = self.t0 + motion.params.release_time
        self.sigma, self.sigma_rate = motion.com_weight(t)
        self.com = motion.planned.com.copy()
        self.posture_start = np.asarray(joints, dtype=float).copy()
        self.posture0 = motion.posture0.copy()
        self.waist = WaypointTrajectory(
            pin.SE3(np.asarray(waist), np.zeros(3)), pin.SE3(np.asarray(waist_walk), np.zeros(3)), self.t0, self.t1
        )

    def done(self, t: float) -> bool:
        """The walking references are back at ``t`` [s]."""
        return t >= self.t1 - 1e-9

    def posture_reference(self, t: float) -> np.ndarray:
        """Posture reference at ``t`` [s]."""
        r, _ = smoothstep(t, self.t0, self.t1)
        return self.posture_start + r * (self.posture0 - self.posture_start)

    def blend(self, sample: WalkingSample) -> WalkingSample:
        """``sample`` with the CoM blend fading out."""
        T = self.t1 - self.t0
        tau = min(max((sample.t - self.t0) / T, 0.0), 1.0)
        a, b = self.sigma, T * self.sigma_rate
        s = (2 * tau**3 - 3 * tau**2 + 1) * a + (tau**3 - 2 * tau**2 + tau) * b
        ds = ((6 * tau**2 - 6 * tau) * a + (3 * tau**2 - 4 * tau + 1) * b) / T if tau < 1.0 else 0.0
        return blend_com(sample, self.com, s, ds)
