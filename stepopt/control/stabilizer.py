"""Balance feedback: a DCM / ZMP stabilizer on the CoM reference (after Kajita et al. 2010).

The pattern generator plans the CoM ``c_r`` and the ZMP ``p_r`` of a linear
inverted pendulum (LIP, ``ω = sqrt(g / z_c)``); the robot, position
controlled and flexible, drifts from them. Every control cycle the stabilizer
reads the measured CoM ``c``, its velocity ``ċ`` and the measured ZMP ``p``,
and moves the CoM reference given to the stack of tasks:

1. DCM feedback, the ZMP to ask for (Englsberger / Kajita LIP tracking)::

       ξ = c + ċ / ω,   ξ_r = c_r + ċ_r / ω
       p_d = p_r + (1 + k_ξ / ω) (ξ - ξ_r)            clamped to the support polygon

2. CoM admittance, what makes the ZMP go to ``p_d`` on a position-controlled
   robot (moving the CoM backwards pushes the ZMP forwards)::

       Δċ = -k_z (p_d - p̄) - k_c (c - c_r)... as a correction on the command
       Δc ← (1 - dt / τ_leak) Δc + dt Δċ,   |Δc| <= max_offset

   with ``p̄`` the measured ZMP low-passed over ``zmp_filter`` [s].

The controller is then given ``c_r + Δc`` and ``ċ_r + Δċ``. All quantities are
horizontal (x, y) in the world frame [m, m/s].
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import TYPE_CHECKING

import numpy as np

from stepopt.control.errors import ControlError

if TYPE_CHECKING:
    from stepopt.walking import WalkingSample


@dataclass(frozen=True)
class StabilizerParams:
    """Gains of :class:`Stabilizer`.

    Attributes:
        enabled: Apply the correction (``False`` passes the samples through).
        dcm_gain: ``k_ξ`` [1/s], DCM error feedback into the desired ZMP.
        zmp_gain: ``k_z`` [1/s], CoM velocity per metre of ZMP error.
        com_gain: ``k_c`` [1/s], CoM velocity per metre of CoM error (measured - reference).
        zmp_filter: Time constant of the low-pass filter on the measured ZMP [s].
        com_vel_filter: Time constant of the low-pass filter on the measured CoM velocity [s].
        leak: Time constant with which the offset returns to zero [s].
        max_offset: Bound on the CoM offset, per axis [m].
        max_velocity: Bound on the CoM velocity correction, per axis [m/s].
        support_margin: The desired ZMP is kept this far inside the support polygon [m].
    """

    enabled: bool = True
    dcm_gain: float = 1.0
    zmp_gain: float = 0.3
    com_gain: float = 0.0
    zmp_filter: float = 0.01
    com_vel_filter: float = 0.01
    leak: float = 2.0
    max_offset: float = 0.05
    max_velocity: float = 0.3
    support_margin: float = 0.02

    def __post_init__(self) -> None:
        for name in (
            "dcm_gain",
            "zmp_gain",
            "com_gain",
            "zmp_filter",
            "com_vel_filter",
            "leak",
            "max_offset",
            "max_velocity",
            "support_margin",
        ):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise ControlError(f"stabilizer.{name}: {v} must be a finite number >= 0")


def _clamp_to_polygon(polygon: np.ndarray, p: np.ndarray, margin: float) -> np.ndarray:
    """``p`` (2,) moved into the ccw convex ``polygon`` (k, 2) shrunk by ``margin`` [m] (unchanged if k < 3)."""
    if len(polygon) < 3:
        return p
    c = polygon.mean(axis=0)
    scale = np.maximum(0.0, 1.0 - margin / np.maximum(np.linalg.norm(polygon - c, axis=1), 1e-9))
    shrunk = c + (polygon - c) * scale[:, None]
    a, b = shrunk, np.roll(shrunk, -1, axis=0)
    e = b - a
    n = np.stack([-e[:, 1], e[:, 0]], axis=1)
    if np.all(np.einsum("ij,ij->i", p[None, :] - a, n) >= 0.0):
        return p
    L2 = np.maximum(np.einsum("ij,ij->i", e, e), 1e-18)
    u = np.clip(np.einsum("ij,ij->i", p[None, :] - a, e) / L2, 0.0, 1.0)
    q = a + u[:, None] * e
    return q[np.argmin(np.linalg.norm(q - p[None, :], axis=1))]


class Stabilizer:
    """DCM / ZMP feedback on the CoM reference (see the module docstring).

    Example (every control cycle, before the stack of tasks)::

        stab = Stabilizer(StabilizerParams(), com_height=0.81, dt=0.005)
        sample = stab.correct(pg.step(), com, com_vel, zmp, support)
        q = controller.step(sample)
    """

    def __init__(self, params: StabilizerParams, com_height: float, dt: float, gravity: float = 9.81) -> None:
        if com_height <= 0.0 or dt <= 0.0:
            raise ControlError(f"stabilizer: com_height {com_height} m and dt {dt} s must be > 0")
        self.params = params
        self.omega = math.sqrt(gravity / com_height)
        self.dt = dt
        self.offset = np.zeros(2)
        self.velocity = np.zeros(2)
        self.zmp_filtered: np.ndarray | None = None
        self.com_vel_filtered: np.ndarray | None = None
        self.desired_zmp = np.zeros(2)

    def _lowpass(self, old: np.ndarray | None, new: np.ndarray, tau: float) -> np.ndarray:
        if old is None or tau <= 0.0:
            return new.copy()
        a = self.dt / (tau + self.dt)
        return old + a * (new - old)

    def correct(
        self, sample: WalkingSample, com: np.ndarray, com_vel: np.ndarray, zmp: np.ndarray | None, support: np.ndarray
    ) -> WalkingSample:
        """``sample`` with its CoM moved by the feedback.

        Args:
            sample: Pattern-generator sample (reference ``c_r``, ``ċ_r``, ``p_r``).
            com: Measured CoM (3,) [m].
            com_vel: Measured CoM velocity (3,) [m/s].
            zmp: Measured ZMP (2,) [m], ``None`` when airborne.
            support: Measured support polygon (k, 2), ccw [m].
        """
        P = self.params
        if not P.enabled:
            return sample
        w, dt = self.omega, self.dt
        self.com_vel_filtered = self._lowpass(self.com_vel_filtered, np.asarray(com_vel[:2], float), P.com_vel_filter)
        if zmp is not None:
            self.zmp_filtered = self._lowpass(self.zmp_filtered, np.asarray(zmp, float), P.zmp_filter)
        c_r, v_r = np.asarray(sample.com[:2]), np.asarray(sample.com_vel[:2])
        xi = com[:2] + self.com_vel_filtered / w
        xi_r = c_r + v_r / w
        p_d = np.asarray(sample.zmp_ref[:2], float) + (1.0 + P.dcm_gain / w) * (xi - xi_r)
        p_d = _clamp_to_polygon(support, p_d, P.support_margin)
        self.desired_zmp = p_d
        dv = -P.com_gain * (com[:2] - c_r)
        if self.zmp_filtered is not None and len(support) >= 3:
            dv = dv - P.zmp_gain * (p_d - self.zmp_filtered)
        dv = np.clip(dv, -P.max_velocity, P.max_velocity)
        self.velocity = dv
        self.offset = np.clip(
            (1.0 - dt / P.leak) * self.offset + dt * dv if P.leak > 0 else self.offset + dt * dv,
            -P.max_offset,
            P.max_offset,
        )
        com_cmd = np.array(sample.com, dtype=float)
        com_cmd[:2] += self.offset
        vel_cmd = np.array(sample.com_vel, dtype=float)
        vel_cmd[:2] += dv
        return replace(sample, com=com_cmd, com_vel=vel_cmd)
