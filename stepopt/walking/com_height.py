"""CoM height of a walk: lowered around the steps that cross an obstacle.

A long stride over a bar straightens the legs: at touch-down the landing ankle is
~0.27 m ahead of the hip, at lift-off of the trailing leg its ankle ~0.30 m behind,
and with the hip 0.54 m above the ankle the 0.6 m leg reaches its knee limit
(a singular, badly controlled leg). Lowering the CoM by ``h`` bends both knees.

The height is ``z(t) = z_c - h λ(t)`` with ``λ`` a path through knots ``(t_k, λ_k)``
blended by the quintic smoothstep ``s5`` (continuous velocity and acceleration)::

    λ(t) = λ_k + s5((t - t_k)/(t_{k+1} - t_k)) (λ_{k+1} - λ_k)

Knots at the lift-off ``a_i`` and touch-down ``b_i`` of every step ``i``:
``a_i = b_i = 1`` for a crossing step; for an ordinary step ``a_i = 1`` if step
``i-1`` crosses, ``b_i = 1`` if step ``i+1`` crosses, else 0. So the height only
changes during the single support of an ordinary step next to a crossing (or the
initial / final double support), never in a double support, and stays low from the
lift-off of the first crossing step to the touch-down of the last one. The cart-table
model keeps ``z_c``: a few centimetres of slow vertical motion (``|z̈| < 1 m/s²``)
change the ZMP by a few millimetres.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stepopt.walking.schedule import Schedule
from stepopt.walking.swing import ds5, s5

_D2 = 1e-9


def _dds5(u: float) -> float:
    """Second derivative ``60u - 180u² + 120u³`` of :func:`~stepopt.walking.swing.s5`, zero outside [0, 1]."""
    if u <= 0.0 or u >= 1.0:
        return 0.0
    return 60.0 * u - 180.0 * u * u + 120.0 * u * u * u


@dataclass(frozen=True)
class ComHeight:
    """Knots of the lowering ``λ``: times (M,) [s], non-decreasing, values (M,) in [0, 1].

    Attributes:
        t: Knot times [s].
        lam: Knot values of ``λ``.
        nominal: ``z_c`` [m].
        lowering: ``h`` [m].
    """

    t: np.ndarray
    lam: np.ndarray
    nominal: float
    lowering: float

    def __call__(self, t: float) -> tuple[float, float, float]:
        """``(z, ż, z̈)`` at ``t`` [s] (m, m/s, m/s²)."""
        M = len(self.t)
        k = int(np.clip(np.searchsorted(self.t, t, side="right") - 1, 0, M - 1))
        n = min(k + 1, M - 1)
        dT = float(self.t[n] - self.t[k])
        d = float(self.lam[n] - self.lam[k])
        if t < self.t[0]:
            lam, dlam, ddlam = float(self.lam[0]), 0.0, 0.0
        elif dT <= _D2 or d == 0.0:
            lam, dlam, ddlam = float(self.lam[k] if t < self.t[n] else self.lam[n]), 0.0, 0.0
        else:
            u = (t - float(self.t[k])) / dT
            lam = float(self.lam[k]) + s5(u) * d
            dlam, ddlam = ds5(u) * d / dT, _dds5(u) * d / (dT * dT)
        h = self.lowering
        return self.nominal - h * lam, -h * dlam, -h * ddlam

    def with_anchor(self, t_a: float, lam_a: float, hold: float) -> ComHeight:
        """This path re-anchored at ``(t_a, lam_a)``: knots in ``(t_a, t_a + hold)`` dropped
        so the height never changes faster than over ``hold`` [s] after a replan."""
        keep_before = self.t < t_a
        keep_after = self.t >= t_a + hold
        t = np.concatenate([self.t[keep_before], [t_a], self.t[keep_after]])
        lam = np.concatenate([self.lam[keep_before], [lam_a], self.lam[keep_after]])
        return ComHeight(t, lam, self.nominal, self.lowering)

    def lam_at(self, t: float) -> float:
        """``λ(t)``."""
        z, _, _ = self(t)
        return (self.nominal - z) / self.lowering if self.lowering > 0.0 else 0.0


def build_com_height(schedule: Schedule, end_time: float) -> ComHeight:
    """Knots of the CoM height of ``schedule`` (see the module docstring).

    Args:
        schedule: Step timing, footprints and crossing flags.
        end_time: Time [s] of the final knot, when the ZMP reaches the final stance midpoint.
    """
    P = schedule.params
    assert schedule.crossing is not None  # set by Schedule.__post_init__
    cross = [bool(c) for c in schedule.crossing]
    n = schedule.n
    knots: list[tuple[float, float]] = [(0.0, 0.0)]
    for i in range(n):
        if cross[i]:
            a = b = 1.0
        else:
            a = 1.0 if i > 0 and cross[i - 1] else 0.0
            b = 1.0 if i + 1 < n and cross[i + 1] else 0.0
        knots.append((float(schedule.lift_off[i]), a))
        knots.append((float(schedule.touch_down[i]), b))
    knots.append((max(end_time, knots[-1][0]), 0.0))
    t = np.array([k[0] for k in knots])
    lam = np.array([k[1] for k in knots])
    return ComHeight(t, lam, P.com_height, P.crossing_com_lowering)
