"""Which estimates are worth a replan: a change threshold set by the uncertainty, and a rate limit.

An estimate is *sent* (to the planner, as an obstacle update or a new hand
target) when all of these hold:

- it is ``seen`` (a lost target keeps the last plan; nothing is invented);
- it differs from the last sent estimate by more than
  ``max(k_sigma · σ_new, min_change)``: for the ball the distance of the centres
  against the largest standard deviation of the new centre; for the bar the
  offset of the last sent axis from the new line against ``σ_offset``, or the yaw
  difference against ``σ_yaw`` (either triggers);
- at least ``min_interval`` [s] has passed since the last one was sent.

The bar's filter can also judge the change *at a point* ``a`` of the axis (where the robot
crosses it): the last sent axis' point nearest ``a``, ``p``, against the new line, with the
new line's standard deviation there, ``σ(p) = sqrt(σ_offset² + (s σ_yaw)²)``, ``s`` the distance
along the axis from the estimate's point to ``p``; the yaw alone no longer triggers (a short
visible piece far from ``a`` turns the line without moving it at ``a``).

The first seen estimate is always sent. The threshold uses the *new*
estimate's uncertainty only: as the robot closes in, the estimate sharpens and
a correction that was inside the noise at 3 m is sent at 1 m (the plan follows
the improving estimate, as in the paper), while frame-to-frame noise of about
1 mm never triggers a replan.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from stepopt.perception.errors import PerceptionError
from stepopt.perception.estimates import BallEstimate, BarEstimate, Status


@dataclass(frozen=True)
class ChangeFilterParams:
    """Settings of the change filter.

    Attributes:
        k_sigma: A change must exceed this many standard deviations of the new estimate.
        min_change: ... and at least this [m] (ball centre, bar offset).
        min_yaw_change: ... and for the bar's yaw at least this [rad].
        min_interval: Shortest time between two sent estimates [s].
    """

    k_sigma: float = 3.0
    min_change: float = 0.01
    min_yaw_change: float = math.radians(1.0)
    min_interval: float = 0.4

    def __post_init__(self) -> None:
        for name in ("k_sigma", "min_change", "min_yaw_change", "min_interval"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0.0):
                raise PerceptionError(f"change_filter.{name} = {v} must be a finite number >= 0")


@dataclass(frozen=True)
class Decision:
    """Whether to send an estimate, and why.

    Attributes:
        send: Send it.
        reason: ``"first"``, ``"changed"``, ``"not_seen"``, ``"within_noise"`` or ``"rate_limited"``.
        change: Size of the change against the last sent estimate, in units of its threshold (``> 1`` exceeds).
    """

    send: bool
    reason: str
    change: float = 0.0


class BallChangeFilter:
    """Change filter of the ball's centre (module docstring)."""

    def __init__(self, params: ChangeFilterParams = ChangeFilterParams()) -> None:
        self.params = params
        self.sent: BallEstimate | None = None
        self._t_sent = -math.inf

    def offer(self, est: BallEstimate) -> Decision:
        """Decide on ``est`` (at its own ``stamp``); a sent estimate becomes the reference."""
        if est.status is not Status.SEEN or est.centre is None:
            return Decision(False, "not_seen")
        if self.sent is None or self.sent.centre is None:
            return self._send(est, "first", math.inf)
        p = self.params
        threshold = max(p.k_sigma * est.sigma, p.min_change)
        change = float(np.linalg.norm(est.centre - self.sent.centre)) / threshold
        if change <= 1.0:
            return Decision(False, "within_noise", change)
        if est.stamp - self._t_sent < p.min_interval:
            return Decision(False, "rate_limited", change)
        return self._send(est, "changed", change)

    def _send(self, est: BallEstimate, reason: str, change: float) -> Decision:
        self.sent, self._t_sent = est, est.stamp
        return Decision(True, reason, change)


class BarChangeFilter:
    """Change filter of the bar's axis (module docstring)."""

    def __init__(self, params: ChangeFilterParams = ChangeFilterParams()) -> None:
        self.params = params
        self.sent: BarEstimate | None = None
        self._t_sent = -math.inf

    def offer(self, est: BarEstimate, at: np.ndarray | None = None) -> Decision:
        """Decide on ``est`` (at its own ``stamp``); a sent estimate becomes the reference.

        Args:
            est: The new estimate.
            at: Judge the change at this ground point ``(x, y)`` [m] of the axis (module docstring).
        """
        if est.status is not Status.SEEN or est.point is None or est.yaw is None:
            return Decision(False, "not_seen")
        if self.sent is None or self.sent.point is None or self.sent.yaw is None:
            return self._send(est, "first", math.inf)
        p = self.params
        if at is not None:
            d = self.sent.direction
            q = self.sent.point + float((np.asarray(at, dtype=float)[:2] - self.sent.point) @ d) * d
            s = float((q - est.point) @ est.direction)
            sigma = math.hypot(est.sigma_offset, s * est.sigma_yaw)
            change = abs(est.offset_of(q)) / max(p.k_sigma * sigma, p.min_change)
        else:
            offset = abs(est.offset_of(self.sent.point)) / max(p.k_sigma * est.sigma_offset, p.min_change)
            dyaw = abs(math.remainder(est.yaw - self.sent.yaw, math.pi)) / max(
                p.k_sigma * est.sigma_yaw, p.min_yaw_change
            )
            change = max(offset, dyaw)
        if change <= 1.0:
            return Decision(False, "within_noise", change)
        if est.stamp - self._t_sent < p.min_interval:
            return Decision(False, "rate_limited", change)
        return self._send(est, "changed", change)

    def _send(self, est: BarEstimate, reason: str, change: float) -> Decision:
        self.sent, self._t_sent = est, est.stamp
        return Decision(True, reason, change)
