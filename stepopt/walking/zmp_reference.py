"""ZMP reference of a walk: a smooth path through knots at the sole centres.

Knots ``(t_k, p_k)`` [s, m]: the start-stance midpoint at t = 0; the support sole
centre ``s_i`` of step i held from its lift-off to its touch-down (for a step
crossing an obstacle, rolling from ``s_i`` to ``s_i + f u`` along its swing
direction ``u``, see :class:`~stepopt.walking.gait.GaitParams`); the final
stance midpoint ``final_double_support`` after the last touch-down. Between two
knots the reference moves on the straight segment with a cubic smoothstep::

    p(t) = p_k + w(σ) (p_{k+1} - p_k),   σ = (t - t_k)/(t_{k+1} - t_k),   w = 3σ² - 2σ³

so it sits at the support-sole centre during single support and crosses
from sole to sole (inside the convex hull of both) during double support,
with a continuous velocity. Before the first knot it is ``p_0``, after the last ``p_M``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from stepopt.walking.schedule import Schedule


@dataclass(frozen=True)
class ZmpReference:
    """Knots of the reference: times (M,) [s], non-decreasing, and points (M, 2) [m]."""

    t: np.ndarray
    p: np.ndarray

    def __call__(self, t: np.ndarray | float) -> np.ndarray:
        """Reference at time(s) ``t`` [s]: (2,) for a scalar, (K, 2) for an array."""
        tt = np.atleast_1d(np.asarray(t, dtype=float))
        M = len(self.t)
        idx = np.clip(np.searchsorted(self.t, tt, side="right") - 1, 0, M - 1)
        nxt = np.minimum(idx + 1, M - 1)
        dT = self.t[nxt] - self.t[idx]
        with np.errstate(divide="ignore", invalid="ignore"):
            s = np.where(dT > 0.0, (tt - self.t[idx]) / np.where(dT > 0.0, dT, 1.0), 1.0)
        s = np.clip(s, 0.0, 1.0)
        w = s * s * (3.0 - 2.0 * s)
        out = self.p[idx] + w[:, None] * (self.p[nxt] - self.p[idx])
        return out[0] if np.ndim(t) == 0 else out

    @property
    def end_time(self) -> float:
        """Time of the last knot [s], after which the reference is constant."""
        return float(self.t[-1])


def _rolling_offsets(schedule: Schedule, i: int) -> tuple[np.ndarray, np.ndarray]:
    """ZMP offsets (2,) [m] from the support-sole centre at lift-off and at touch-down of
    step ``i``: ``0`` and ``f u`` for a step crossing an obstacle (``u`` the unit swing
    direction, ``f = crossing_zmp_front``), both zero otherwise. The lift-off knot stays at
    the centre, so a replan in the double support before the step does not move the
    reference just ahead."""
    P = schedule.params
    f = schedule.steps[i]
    zero = np.zeros(2)
    assert schedule.crossing is not None  # set by Schedule.__post_init__
    if not schedule.crossing[i]:
        return zero, zero
    d = f.xy - schedule.foot_before(i, f.side).xy
    n = float(np.linalg.norm(d))
    if n < 1e-9:
        return zero, zero
    u = d / n
    return zero, P.crossing_zmp_front * u


def build_zmp_reference(
    schedule: Schedule,
    anchor: tuple[float, np.ndarray] | None = None,
    min_end: float = 0.0,
) -> ZmpReference:
    """Knots of the ZMP reference of ``schedule``.

    Args:
        schedule: Step timing and footprints.
        anchor: Optional ``(t_a, p_a)`` [s, m] knot that replaces the reference at
            ``t_a``; used on a replan to keep the reference continuous at the
            current time when its current segment changes. Knots before ``t_a``
            are kept (they only shape the past).
        min_end: Earliest time [s] of the final knot (the final midpoint).
    """
    P = schedule.params
    knots: list[tuple[float, np.ndarray]] = [(0.0, schedule.start.midpoint)]
    lo, td = schedule.lift_off, schedule.touch_down
    for i in range(schedule.n):
        s = schedule.support_foot(i).xy
        back, front = _rolling_offsets(schedule, i)
        knots.append((float(lo[i]), s + back))
        knots.append((float(td[i]), s + front))
    t_end = max(schedule.last_touch_down + P.final_double_support, min_end)
    knots.append((t_end, schedule.final_stance.midpoint))
    if anchor is not None:
        ta, pa = anchor
        knots = [k for k in knots if k[0] < ta] + [(ta, np.asarray(pa, dtype=float))] + [k for k in knots if k[0] > ta]
    t = np.array([k[0] for k in knots])
    p = np.array([k[1] for k in knots])
    return ZmpReference(t, p)
