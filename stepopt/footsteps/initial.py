"""Initial footstep sequences laid along a stance path, and step-count estimates.

The stance (midpoint of the two soles, mean heading) moves along a path
``σ(s)``; footprint ``i`` of ``n`` is put at progress ``t_i = min(i/(n-1), 1)``,
offset by ``±w/2`` laterally (``w`` the nominal width), so the last two steps
form the goal stance. Two heading profiles are considered:

- *facing*: turn towards the path, walk forwards, turn to the goal heading;
- *keeping*: interpolate the heading from start to goal (side or back steps).

:func:`estimate_steps` counts the steps each needs under the step bounds and
the cheaper profile is used.
"""

from __future__ import annotations

import functools
import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.bounds import StepBounds
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.step import Side
from stepopt.geometry.se2 import wrap_angle

Profile = Literal["facing", "keeping"]


@dataclass(frozen=True)
class StanceTrajectory:
    """A stance path with a heading profile: ``points`` (K×2) [m], cumulative length [m],
    start and goal headings [rad] (goal unwrapped) and the profile."""

    points: NDArray[np.float64]
    theta_start: float
    theta_goal: float
    profile: Profile

    @functools.cached_property
    def lengths(self) -> NDArray[np.float64]:
        """Cumulative arc length at each point [m]."""
        seg = np.linalg.norm(np.diff(self.points, axis=0), axis=1)
        return np.concatenate([[0.0], np.cumsum(seg)])

    @property
    def length(self) -> float:
        return float(self.lengths[-1])

    def point(self, s: float) -> NDArray[np.float64]:
        """Point at arc length ``s`` [m]."""
        L = self.lengths
        if L[-1] < 1e-9:
            return self.points[0].copy()
        return np.array([np.interp(s, L, self.points[:, 0]), np.interp(s, L, self.points[:, 1])])

    def _segment(self, s: NDArray[np.float64]) -> NDArray[np.int64]:
        L = self.lengths
        return np.clip(np.searchsorted(L, s, side="right") - 1, 0, len(L) - 2)

    @functools.cached_property
    def facing(self) -> tuple[NDArray[np.float64], float, float]:
        """The *facing* profile's headings: per segment the path's direction ``a_k`` unwrapped along the
        path (continuous, however much it winds) and shifted by ``2πj``, then the headings ``h0 = a_0``
        onto the path and ``h1 = a_{K-1}`` off it [rad].

        The profile turns from ``θ_s`` to ``h0``, follows the path, and turns from ``h1`` to ``θ_g``
        exactly (the goal as unwrapped for the NLP, whose goal term compares unwrapped angles). ``j``
        minimises the turns ``|h0 - θ_s| + |θ_g - h1|``. Unwrapping each end on its own (``h0`` near
        ``θ_s``, the final heading near ``h1``) left a seed 2π from its goal where the path winds (the goal
        behind, the path curving round an obstacle): 13 of the 200 random scenes of ``bench cold``, whose
        solves then spent some 20 iterations unwinding a full turn and stopped at the limit (up to 260 ms).
        """
        d = np.diff(self.points, axis=0)
        a = np.arctan2(d[:, 1], d[:, 0])
        real = np.nonzero(np.hypot(d[:, 0], d[:, 1]) > 1e-9)[0]  # a repeated point has no direction
        a = np.unwrap(a[real])[np.clip(np.searchsorted(real, np.arange(len(a)), side="right") - 1, 0, None)]
        tau = 2.0 * math.pi
        j0 = round((self.theta_start - a[0]) / tau)
        j1 = round((self.theta_goal - a[-1]) / tau)
        js = range(min(j0, j1) - 1, max(j0, j1) + 2)
        j = min(js, key=lambda j: abs(a[0] + tau * j - self.theta_start) + abs(self.theta_goal - a[-1] - tau * j))
        a = a + tau * j
        return a, float(a[0]), float(a[-1])

    def pose(self, t: float) -> NDArray[np.float64]:
        """Stance pose at progress ``t ∈ [0, 1]`` (see :meth:`poses`)."""
        return self.poses(np.array([t]))[0]

    def poses(self, t: NDArray[np.float64]) -> NDArray[np.float64]:
        """Stance poses (len(t)×3) at progresses ``t ∈ [0, 1]``, vectorized.

        *keeping*: ``θ = θ_s + t (θ_g - θ_s)``; *facing*: the first and last fifths
        of the progress turn between the start/goal headings and the path's.
        """
        t = np.asarray(t, dtype=float)
        L = self.lengths
        s = t * L[-1]
        out = np.empty((len(t), 3))
        if L[-1] < 1e-9:
            out[:, :2] = self.points[0]
        else:
            out[:, 0] = np.interp(s, L, self.points[:, 0])
            out[:, 1] = np.interp(s, L, self.points[:, 1])
        if self.profile == "keeping" or self.length < 1e-6:
            out[:, 2] = self.theta_start + t * (self.theta_goal - self.theta_start)
            return out
        a, h0, h1 = self.facing
        mid = a[self._segment(s)]
        out[:, 2] = np.where(
            t < 0.2,
            self.theta_start + (t / 0.2) * (h0 - self.theta_start),
            np.where(t > 0.8, h1 + ((t - 0.8) / 0.2) * (self.theta_goal - h1), mid),
        )
        return out


def _body_motion(dx: float, dy: float, dth: float, b: StepBounds) -> float:
    """Steps needed to move the stance by ``(dx, dy)`` in its frame and turn by ``dth``.

    Each step advances the stance by at most ``dx_max`` (``-dx_min`` backwards),
    sideways by ``(w_max - w_nom)/2`` and turns it by ``(dθ_out + dθ_in)/2``; the
    three go on together, so the count is their maximum (a lower bound).
    """
    fwd = max(dx, 0.0) / b.dx_max + max(-dx, 0.0) / -b.dx_min
    lat = abs(dy) / (0.5 * (b.width_max - b.width_nominal))
    turn = abs(dth) / (0.5 * (b.dtheta_out + b.dtheta_in))
    return max(fwd, lat, turn)


def estimate_steps(traj: StanceTrajectory, bounds: StepBounds) -> int:
    """Lower estimate of the step count the trajectory needs (+1 for the closing step)."""
    L = traj.length
    if traj.profile == "keeping" or L < 1e-6:
        # Body-frame displacement at the mean heading.
        th = 0.5 * (traj.theta_start + traj.theta_goal)
        d = traj.points[-1] - traj.points[0]
        dx = math.cos(th) * d[0] + math.sin(th) * d[1]
        dy = -math.sin(th) * d[0] + math.cos(th) * d[1]
        extra = max(L - float(np.linalg.norm(d)), 0.0)
        n = _body_motion(dx + extra, dy, traj.theta_goal - traj.theta_start, bounds)
    else:
        # the turns onto and off the path the short way: the laid profile may turn farther where the path
        # winds (see StanceTrajectory.facing), but the NLP turns while it walks (counted so, the search
        # started 5-8 steps higher on two scenes of bench cold and ended there: 29 and 34 steps for 24 and 26)
        _a, h0, h1 = traj.facing
        turn = abs(wrap_angle(h0 - traj.theta_start)) + abs(wrap_angle(traj.theta_goal - h1))
        n = _body_motion(L, 0.0, 0.0, bounds) + _body_motion(0.0, 0.0, turn, bounds)
    return max(2, int(math.ceil(n)) + 1)


def fewest_steps(start: NDArray[np.float64], goal: NDArray[np.float64], bounds: StepBounds) -> int:
    """A lower bound of the steps from stance ``start`` to stance ``goal`` (``(x, y, θ)``, goal heading
    unwrapped): a step moves the stance by at most ``dx_max`` (walking straight at it) and turns it by
    at most ``(dθ_out + dθ_in)/2``, so ``n ≥ max(‖Δp‖/dx_max, |Δθ|/((dθ_out + dθ_in)/2))``.

    Unlike :func:`estimate_steps` (which adds turning and walking along the prior path), no plan
    does with fewer; the step-count search bisects down to it."""
    d = np.asarray(goal, dtype=float) - np.asarray(start, dtype=float)
    walk = float(np.hypot(d[0], d[1])) / bounds.dx_max
    turn = abs(float(d[2])) / (0.5 * (bounds.dtheta_out + bounds.dtheta_in))
    return max(1, int(math.ceil(max(walk, turn) - 1e-9)))


def trajectory(
    path: NDArray[np.float64], theta_start: float, theta_goal: float, bounds: StepBounds
) -> tuple[StanceTrajectory, int]:
    """The cheaper of the two heading profiles along ``path`` and its step estimate."""
    best: tuple[StanceTrajectory, int] | None = None
    profiles: tuple[Profile, ...] = ("keeping", "facing")
    for profile in profiles:
        tr = StanceTrajectory(np.asarray(path, float), theta_start, theta_goal, profile)
        n = estimate_steps(tr, bounds)
        if best is None or n < best[1]:
            best = (tr, n)
    assert best is not None
    return best


def lay_footsteps(traj: StanceTrajectory, n: int, first: Side, width: float) -> NDArray[np.float64]:
    """World poses (n×3) of ``n`` footprints along ``traj``, sides alternating from ``first``: footprint
    ``i`` at the stance of progress ``t_i = min(i/(n-1), 1)`` shifted by ``±w/2`` across its heading."""
    if n <= 0:
        return np.zeros((0, 3))
    return _soles(traj.poses(_progress(n)), first, width)


def relay_footsteps(stances: NDArray[np.float64], n: int, first: Side, width: float) -> NDArray[np.float64]:
    """``n`` footprints laid along a sequence of stances (K×3, [m, m, rad], the first the stance they
    start from): footprint ``i`` at the stance of progress ``t_i = min(i/(n-1), 1)`` interpolated
    linearly in the stance index (heading unwrapped), shifted by ``±w/2`` across its heading.

    Used to re-lay a plan's own path with fewer steps (its stances are collision-free and
    about evenly spaced by the step regularisation), a better seed than the prior path.
    """
    if n <= 0:
        return np.zeros((0, 3))
    S = np.asarray(stances, dtype=float).copy()
    S[:, 2] = np.unwrap(S[:, 2])
    s = _progress(n) * (len(S) - 1)
    k = np.arange(len(S))
    st = np.column_stack([np.interp(s, k, S[:, j]) for j in range(3)])
    return _soles(st, first, width)


def _progress(n: int) -> NDArray[np.float64]:
    """Progress ``t_i = min(i/(n-1), 1)`` of footprints ``i = 1 … n`` (the last two close the stance)."""
    i = np.arange(1, n + 1)
    return np.ones(n) if n == 1 else np.minimum(i / (n - 1), 1.0)


def _soles(st: NDArray[np.float64], first: Side, width: float) -> NDArray[np.float64]:
    """Footprints at stances ``st`` (n×3), sides alternating from ``first``, ``±w/2`` across the heading."""
    sgn = np.where(np.arange(len(st)) % 2 == 0, 1.0, -1.0) * (1.0 if first == "left" else -1.0)
    out = st.copy()
    out[:, 0] -= sgn * 0.5 * width * np.sin(st[:, 2])
    out[:, 1] += sgn * 0.5 * width * np.cos(st[:, 2])
    return out


def initial_parameters(
    p0: NDArray[np.float64], poses: NDArray[np.float64], sides: list[Side], bounds: StepBounds
) -> NDArray[np.float64]:
    """Relative parameters (3n) of laid footprints, clipped into the step bounds."""
    q = relative_parameters(p0, poses).reshape(-1, 3)
    for i, s in enumerate(sides):
        lo, hi = bounds.box(s)
        q[i] = np.clip(q[i], lo, hi)
    return q.reshape(-1)


def choose_first(p_left: NDArray[np.float64], p_right: NDArray[np.float64], goal: NDArray[np.float64]) -> Side:
    """Which foot starts: the one on the side the goal lies or turns to (right when straight)."""
    mid = 0.5 * (p_left[:2] + p_right[:2])
    th = 0.5 * (p_left[2] + p_right[2])
    d = goal[:2] - mid
    lateral = -math.sin(th) * d[0] + math.cos(th) * d[1]
    turn = wrap_angle(goal[2] - th)
    score = lateral + 0.3 * turn
    return "left" if score > 0.02 else "right"


def elastic_band(
    poses: NDArray[np.float64], k: int, support: NDArray[np.float64], dxy: NDArray[np.float64], dth: float
) -> NDArray[np.float64]:
    """Warm start moved with the goal: spread the goal displacement along the free steps.

    ``p_i ← p_i + w_i (Δx, Δy, Δθ)`` with ``w_i = (i - k + 1)/(n - k)`` for the uncommitted
    steps ``i ≥ k`` of ``n`` (the final stance moves by the whole displacement), then
    ``q = relative_parameters(support, p)``. Returns ``(q, p)`` flattened (6n).
    """
    n = len(poses)
    P = np.array(poses, dtype=float).reshape(n, 3)
    if n > k:
        w = np.clip((np.arange(n) - k + 1) / (n - k), 0.0, 1.0)
        P[:, 0] += w * dxy[0]
        P[:, 1] += w * dxy[1]
        P[:, 2] += w * dth
    return np.concatenate([relative_parameters(support, P), P.reshape(-1)])
