"""Swing-foot trajectory: smooth lift, travel and touch-down of one sole.

With normalised time ``τ = (t - t_lift) / T_ss`` in [0, 1], arc height ``h``,
rise fraction ``a`` and clearance ``c`` (see :class:`SwingArc`), and the quintic
smoothstep ``s5(u) = 10u³ - 15u⁴ + 6u⁵`` (zero velocity and acceleration at 0 and 1)::

    z(τ)   = h s5(τ/a)           τ < a          (rise)
           = h                   a <= τ <= 1-a  (hold; absent when a = 1/2)
           = h s5((1-τ)/a)       τ > 1-a        (descend)
    σ(τ)   = s5((τ - b)/(1 - 2b)), clipped to [0, 1],  b = a s5⁻¹(c/h)
    (x, y) = (x0, y0) + σ(τ) (x1 - x0, y1 - y0)
    yaw    = θ0 + σ(τ) wrap(θ1 - θ0)

so the sole starts and lands exactly on the footprints with zero velocity,
reaches ``h`` and moves horizontally only while ``z >= c``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stepopt.footsteps.step import Footstep
from stepopt.walking.gait import SwingArc


def s5(u: float) -> float:
    """Quintic smoothstep ``10u³ - 15u⁴ + 6u⁵`` on u clipped to [0, 1]."""
    u = min(max(u, 0.0), 1.0)
    return u * u * u * (10.0 + u * (-15.0 + 6.0 * u))


def ds5(u: float) -> float:
    """Derivative ``30u²(1-u)²`` of :func:`s5`, zero outside [0, 1]."""
    if u <= 0.0 or u >= 1.0:
        return 0.0
    return 30.0 * u * u * (1.0 - u) * (1.0 - u)


def s5_inverse(v: float) -> float:
    """``u`` in [0, 1] with ``s5(u) = v``, by bisection (s5 is increasing)."""
    v = min(max(v, 0.0), 1.0)
    lo, hi = 0.0, 1.0
    for _ in range(60):
        mid = 0.5 * (lo + hi)
        if s5(mid) < v:
            lo = mid
        else:
            hi = mid
    return 0.5 * (lo + hi)


@dataclass(frozen=True)
class FootState:
    """Pose and velocity of one sole (centre of the sole, world frame).

    Attributes:
        position: ``(x, y, z)`` [m].
        yaw: Heading about z [rad].
        velocity: Linear velocity ``(ẋ, ẏ, ż)`` [m/s].
        yaw_rate: ``θ̇`` [rad/s].
    """

    position: np.ndarray
    yaw: float
    velocity: np.ndarray
    yaw_rate: float

    @property
    def pose(self) -> np.ndarray:
        """Homogeneous transform (4, 4) of the sole frame, ``[[R_z(yaw), p], [0, 1]]``."""
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        T = np.eye(4)
        T[:2, :2] = [[c, -s], [s, c]]
        T[:3, 3] = self.position
        return T

    def as_array(self) -> np.ndarray:
        """``(x, y, z, yaw)`` [m, rad]."""
        return np.array([*self.position, self.yaw])

    def velocity_array(self) -> np.ndarray:
        """``(ẋ, ẏ, ż, θ̇)`` [m/s, rad/s]."""
        return np.array([*self.velocity, self.yaw_rate])

    @classmethod
    def standing(cls, f: Footstep) -> FootState:
        """Sole at rest on footprint ``f`` (z = 0)."""
        return cls(np.array([f.x, f.y, 0.0]), f.theta, np.zeros(3), 0.0)


def swing_state(start: Footstep, end: Footstep, arc: SwingArc, t: float, duration: float) -> FootState:
    """Sole pose and velocity ``t`` [s] after lift-off of a swing lasting ``duration`` [s].

    Args:
        start: Footprint the sole leaves.
        end: Footprint it lands on.
        arc: Shape of the arc (height, clearance, rise fraction).
        t: Time since lift-off [s], clipped to [0, duration].
        duration: Single-support duration ``T_ss`` [s].
    """
    tau = min(max(t / duration, 0.0), 1.0)
    h, a = arc.height, arc.rise_fraction
    if tau < a:
        z, dz = h * s5(tau / a), h * ds5(tau / a) / a
    elif tau > 1.0 - a:
        z, dz = h * s5((1.0 - tau) / a), -h * ds5((1.0 - tau) / a) / a
    else:
        z, dz = h, 0.0
    b = a * s5_inverse(arc.clearance / h) if arc.clearance > 0.0 else 0.0
    u = (tau - b) / (1.0 - 2.0 * b)
    sig, dsig = s5(u), ds5(u) / (1.0 - 2.0 * b)
    d = np.array([end.x - start.x, end.y - start.y])
    dth = math.remainder(end.theta - start.theta, 2.0 * math.pi)
    pos = np.array([start.x + sig * d[0], start.y + sig * d[1], z])
    vel = np.array([dsig * d[0], dsig * d[1], dz]) / duration
    return FootState(pos, start.theta + sig * dth, vel, dsig * dth / duration)
