"""Hand trajectory: cubic spline through a way-point, geodesic orientation.

Position: the C² cubic spline through ``p0`` (at ``t0``), the way-points and
``p1`` (at ``t1``), with zero velocity at both ends (clamped, scipy
``CubicSpline``). Orientation: ``R(t) = R0 exp3(σ(τ) log3(R0ᵀ R1))`` with
``τ = (t - t0)/(t1 - t0)`` and the cubic smoothstep ``σ = 3τ² - 2τ³`` (zero
angular velocity at both ends). Before ``t0`` and after ``t1`` the pose is
held.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
from scipy.interpolate import CubicSpline

from stepopt.control.errors import ControlError


@dataclass(frozen=True)
class PoseSample:
    """Pose and twist (world axes) of a trajectory at one time.

    Attributes:
        pose: Placement.
        twist: ``[ṗ; ω]`` (6,) [m/s; rad/s].
    """

    pose: pin.SE3
    twist: np.ndarray


class WaypointTrajectory:
    """Pose from ``start`` to ``goal`` through way-point positions, over ``[t0, t1]`` [s]."""

    def __init__(
        self,
        start: pin.SE3,
        goal: pin.SE3,
        t0: float,
        t1: float,
        waypoints: Sequence[np.ndarray] = (),
        waypoint_times: Sequence[float] | None = None,
    ) -> None:
        """Args:
        start, goal: End placements.
        t0, t1: Start and end times [s], ``t1 > t0``.
        waypoints: Intermediate positions (3,) [m], world frame.
        waypoint_times: Their times in ``(t0, t1)``, increasing (default: evenly spaced).
        """
        if not t1 > t0:
            raise ControlError(f"hand trajectory: t1 = {t1} s must be after t0 = {t0} s")
        pts = [np.asarray(p, dtype=float).reshape(3) for p in waypoints]
        if waypoint_times is None:
            times = list(np.linspace(t0, t1, len(pts) + 2)[1:-1])
        else:
            times = [float(t) for t in waypoint_times]
        if len(times) != len(pts):
            raise ControlError(f"hand trajectory: {len(pts)} way-points but {len(times)} way-point times")
        knots = np.array([t0, *times, t1])
        if np.any(np.diff(knots) <= 0.0):
            raise ControlError(f"hand trajectory: times {knots.tolist()} must increase strictly from t0 to t1")
        self.t0, self.t1 = float(t0), float(t1)
        self.start, self.goal = start.copy(), goal.copy()
        self._spline = CubicSpline(knots, np.vstack([start.translation, *pts, goal.translation]), bc_type="clamped")
        self._dspline = self._spline.derivative()
        self._omega = pin.log3(start.rotation.T @ goal.rotation)  # body-axis rotation vector [rad]

    def __call__(self, t: float) -> PoseSample:
        """Pose and twist at time ``t`` [s]."""
        t = float(t)
        if t <= self.t0:
            return PoseSample(self.start.copy(), np.zeros(6))
        if t >= self.t1:
            return PoseSample(self.goal.copy(), np.zeros(6))
        T = self.t1 - self.t0
        tau = (t - self.t0) / T
        sig = tau * tau * (3.0 - 2.0 * tau)
        dsig = 6.0 * tau * (1.0 - tau) / T
        R = self.start.rotation @ pin.exp3(sig * self._omega)
        omega_world = R @ (dsig * self._omega)
        return PoseSample(pin.SE3(R, self._spline(t)), np.concatenate([self._dspline(t), omega_world]))
