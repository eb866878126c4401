"""What the walking loop learns from perception: estimates in, the scene's bar and the hand target out.

Per perception result (one stereo frame's estimates, stamped with the frame's time)::

    bar   seen, a crossing step over it not lifted off yet (WalkingLoop.bar_ahead), the
          crossing point inside the piece seen and within crossing_reach of its middle
          → BarChangeFilter at the crossing point (threshold max(3 σ there, 1 cm), at
            most every 0.4 s)
          → sent: est.apply_to(the loop's bar) → WalkingLoop.perceive_obstacle(index, bar)
            (a replan with the committed steps: Algorithm 1 moves the crossing pair)
    ball  seen, at rest (within max(k σ, rest_min) of the previous seen estimate), the
          hand not near it → the inverse-variance mean of the estimates since it came to
          rest → resting on its support (below) → BallChangeFilter → sent:
          WalkingLoop.observe_ball(...) → the hand target (and a replan while steps remain)
    else  lost, not in view, moving, or nothing left to adapt: nothing is sent;
          the last plan stands (nothing is invented)

The bar perception tracks is the scene's first bar (one tracker per bar is future work).
Close to the bar the neck (pitch at most 45°) cannot bring the crossing point into the
image; the piece seen is then a far end of the bar, whose yaw was 1.5-2.8° off in
``sim_bar_moved`` (a 2 m bar turned that much moves 1.6 cm where the foot crosses it, and
the plan kept 2.6 mm from the true bar instead of 2 cm): an estimate changes the bar only
where it sees it, and near the middle of what it sees (a yaw error δ moves the line by
``s δ`` at a distance ``s`` from the estimate's point: 1.5° over 0.5 m is 1.3 cm, and one such
send in a run through the services left 0.4 mm between a sole and the true bar).
Near the end of the reach the hand comes into the image beside the ball and hides part of
it; the disparities along its edge are the hand's. Estimates 0.7-1 m away were 2-9 mm off
before, and up to 44 mm once the hand came near (``sim_grasp_ground``, 320x240), so once the
gripper (forward kinematics of the measured configuration) is within ``hand_near`` of the
ball the target stays the last one sent.
A ball at rest lies on something: when the ball's radius ``r`` is known (``ball_radius``) and the
estimate's centre is within ``r`` of resting on the support under it (the highest box top whose
footprint contains the centre, else the floor), its height becomes the support's plus ``r``. Stereo
depth errs most along the line of sight, which looks down on the ball: estimates of a ball on a table
were 1-2 cm low, and a hand target 1.6 cm low put the gripper's URDF shape into the table at every
step count (``sim_grasp_side_left``: the first two replans of each run refused).
The ball's speed from frame-to-frame differences is mostly noise at 5 Hz, so "at rest" is
the agreement of two consecutive estimates instead; an estimate that is not at rest is
not offered to the change filter (it would become the filter's reference, and the ball's
resting place, the same within the noise, would then never be sent).

:class:`PerceptionRecorder` keeps the figures of the summary's ``perception`` field:
frames, statuses, what was sent, and the error of each estimate against the truth
(given by the simulation, for the summary only) by range.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import NDArray
from shapely.geometry import Point

from stepopt.geometry.obstacles import Bar, Box
from stepopt.loop.observation import ObjectObservation
from stepopt.perception.change_filter import BallChangeFilter, BarChangeFilter, ChangeFilterParams, Decision
from stepopt.perception.errors import PerceptionError
from stepopt.perception.estimates import BallEstimate, BarEstimate, Status
from stepopt.perception.pipeline import PerceptionResult
from stepopt.scene import HandGoal, Scene

if TYPE_CHECKING:
    from stepopt.loop.controller import WalkingLoop


@dataclass(frozen=True)
class PerceivedParams:
    """How estimates become scene updates.

    Attributes:
        bar: Change filter of the bar's axis.
        ball: Change filter of the ball's centre (a finer floor than the bar's: the hand goes there).
        rest_k_sigma: The ball is at rest when two consecutive seen estimates agree within
            ``max(rest_k_sigma σ, rest_min)``.
        rest_min: ... [m].
        crossing_reach: A bar estimate is used when the crossing point lies within its visible
            piece and at most this far from the piece's middle [m].
        hand_near: Ball estimates are not used once the gripper is this close to the ball [m].
    """

    bar: ChangeFilterParams = field(default_factory=ChangeFilterParams)
    ball: ChangeFilterParams = field(default_factory=lambda: ChangeFilterParams(min_change=0.005))
    rest_k_sigma: float = 3.0
    rest_min: float = 0.01
    crossing_reach: float = 0.25
    hand_near: float = 0.25

    def __post_init__(self) -> None:
        if not (
            math.isfinite(self.rest_k_sigma)
            and self.rest_k_sigma > 0.0
            and math.isfinite(self.rest_min)
            and self.rest_min > 0.0
        ):
            raise PerceptionError(
                f"perceived.rest_k_sigma {self.rest_k_sigma} and rest_min {self.rest_min} must be finite numbers > 0"
            )


@dataclass(frozen=True)
class Sent:
    """What one perception result changed in the loop: the bar sent, the ball sent, and the filters' reasons."""

    bar: Bar | None = None
    ball: NDArray[np.float64] | None = None
    bar_reason: str = ""
    ball_reason: str = ""


class PerceivedScene:
    """Turns perception results into the loop's scene updates (module docstring).

    Args:
        scene: The scene as the robot is told it (the priors: its first bar, the goal's ball).
        params: Change filters and the rest test.
        ball_radius: The ball's radius [m], for its support (module docstring); ``None``: no support prior.
    """

    def __init__(
        self, scene: Scene, params: PerceivedParams = PerceivedParams(), ball_radius: float | None = None
    ) -> None:
        self.params = params
        self.ball_radius = ball_radius
        self.boxes = tuple(o for o in scene.obstacles if isinstance(o, Box))
        self.bar_index = next((k for k, o in enumerate(scene.obstacles) if isinstance(o, Bar)), None)
        self.bar_filter = BarChangeFilter(params.bar)
        self.ball_filter = BallChangeFilter(params.ball)
        self._last_ball: BallEstimate | None = None
        self._fused: tuple[NDArray[np.float64], float, float] | None = None  # Σ c/σ², Σ 1/σ², min σ

    def offer(self, result: PerceptionResult, loop: WalkingLoop) -> Sent:
        """Send what ``result`` changed to ``loop`` (module docstring); return what was sent."""
        bar, bar_reason = self._offer_bar(result.bar, loop)
        ball, ball_reason = self._offer_ball(result.ball, loop)
        return Sent(bar, ball, bar_reason, ball_reason)

    def _offer_bar(self, est: BarEstimate | None, loop: WalkingLoop) -> tuple[Bar | None, str]:
        if est is None or self.bar_index is None:
            return None, ""
        if est.status is not Status.SEEN:
            return None, est.status.value
        ahead = loop.bar_ahead()
        if ahead is None or ahead.index != self.bar_index:
            return None, "no_crossing_ahead"
        assert est.point is not None and est.extent is not None
        s = float((ahead.point[:2] - est.point) @ est.direction)
        if not (est.extent[0] <= s <= est.extent[1] and abs(s) <= self.params.crossing_reach):
            return None, "crossing_not_seen"
        d: Decision = self.bar_filter.offer(est, at=ahead.point[:2])
        if not d.send:
            return None, d.reason
        known = loop.scene.obstacles[self.bar_index]
        assert isinstance(known, Bar)
        bar = est.apply_to(known)
        loop.perceive_obstacle(self.bar_index, bar)
        return bar, d.reason

    def _fuse(self, est: BallEstimate) -> BallEstimate:
        """The inverse-variance mean of the estimates since the ball came to rest where ``est`` is.

        ``c = Σ c_i / σ_i² / Σ 1 / σ_i²``; its σ is the smallest ``σ_i`` (the errors of one ball seen from
        one approach are correlated: no credit is taken for their number). An estimate farther than
        ``max(k σ, rest_min)`` from the mean starts a new one (the ball was moved).
        """
        assert est.centre is not None
        p, f = self.params, self._fused
        if f is not None and float(np.linalg.norm(est.centre - f[0] / f[1])) > max(
            p.rest_k_sigma * est.sigma, p.rest_min
        ):
            f = None
        w = 1.0 / max(est.sigma, 1e-6) ** 2
        f = (est.centre * w, w, est.sigma) if f is None else (f[0] + est.centre * w, f[1] + w, min(f[2], est.sigma))
        self._fused = f
        centre = f[0] / f[1]
        return BallEstimate(Status.SEEN, est.stamp, centre, (f[2] ** 2) * np.eye(3), est.points, est.range)

    def _supported(self, est: BallEstimate) -> BallEstimate:
        """``est`` with the centre's height on its support when it is within a radius of it (module docstring)."""
        r = self.ball_radius
        assert est.centre is not None
        if r is None:
            return est
        rest = support_height(est.centre[:2], self.boxes) + r
        if abs(float(est.centre[2]) - rest) > r:
            return est
        centre = est.centre.copy()
        centre[2] = rest
        return replace(est, centre=centre)

    def _offer_ball(self, est: BallEstimate | None, loop: WalkingLoop) -> tuple[NDArray[np.float64] | None, str]:
        if est is None or not isinstance(loop.scene.goal, HandGoal):
            return None, ""
        if est.status is not Status.SEEN or est.centre is None:
            return None, est.status.value
        near = loop.hand_distance(est.centre)
        if near is not None and near < self.params.hand_near:
            return None, "hand_near"
        last, self._last_ball = self._last_ball, est
        if last is None or last.centre is None:
            return None, "first_frame"
        p = self.params
        if float(np.linalg.norm(est.centre - last.centre)) > max(p.rest_k_sigma * est.sigma, p.rest_min):
            self._fused = None
            return None, "moving"
        d = self.ball_filter.offer(self._supported(self._fuse(est)))
        if not d.send:
            return None, d.reason
        fused = self.ball_filter.sent
        assert fused is not None and fused.centre is not None
        loop.observe_ball(ObjectObservation(fused.centre.copy(), 0.0, True))
        return fused.centre.copy(), d.reason


def support_height(point: NDArray[np.float64], boxes: tuple[Box, ...]) -> float:
    """Height [m] of what is under ``point`` ``(x, y)``: the highest :attr:`~stepopt.geometry.obstacles.Box.top` of the
    boxes whose ground footprint covers it, else the floor (0)."""
    p = Point(float(point[0]), float(point[1]))
    return max((b.top for b in boxes if b.ground_shape().covers(p)), default=0.0)


@dataclass(frozen=True)
class ObjectTruth:
    """Where the objects really were when a frame was taken (simulation truth, for the summary only).

    Attributes:
        ball: The ball's centre [m] (``None`` without a ball).
        bar: The tracked bar (``None`` without one).
    """

    ball: NDArray[np.float64] | None = None
    bar: Bar | None = None


def bar_errors(est: BarEstimate, bar: Bar) -> tuple[float, float]:
    """``(offset, yaw)`` error of a seen estimate against the true bar [m, rad]: the distance of the
    estimate's axis point to the true axis line, and the axis angle difference (mod π)."""
    assert est.point is not None and est.yaw is not None
    x, y, yaw = bar.pose
    n = np.array([-math.sin(yaw), math.cos(yaw)])
    return abs(float((est.point - np.array([x, y])) @ n)), abs(math.remainder(est.yaw - yaw, math.pi))


def bar_offset(known: Bar, true: Bar) -> float:
    """Distance [m] from the true bar's middle to the axis line of the bar the loop knows."""
    x, y, yaw = known.pose
    tx, ty, _ = true.pose
    return abs(float((np.array([tx, ty]) - np.array([x, y])) @ np.array([-math.sin(yaw), math.cos(yaw)])))


RANGE_BINS = (0.0, 1.0, 1.5, 2.0, 3.0, 4.0, 6.0, math.inf)
"""[m] Edges of the range bins of the summary's errors."""


@dataclass
class _ObjectStats:
    status: dict[str, int] = field(default_factory=lambda: {s.value: 0 for s in Status})
    sent: int = 0
    errors: list[tuple[float, float, float]] = field(default_factory=list)  # (range, error [m], yaw error [rad])


class PerceptionRecorder:
    """The figures of the summary's ``perception`` field (module docstring).

    Args:
        rate: Frame rate asked for [Hz] (simulation time).
        size: Image size ``(width, height)`` [px].
        keep_trace: Keep one row per frame (:attr:`trace`, e.g. for the paper's Fig. 11).
    """

    def __init__(self, rate: float, size: tuple[int, int], keep_trace: bool = False) -> None:
        self.rate, self.size = rate, size
        self.requested = 0
        self.processed = 0
        self.latency_s: list[float] = []
        self.pipeline_ms: list[float] = []
        self.objects: dict[str, _ObjectStats] = {"ball": _ObjectStats(), "bar": _ObjectStats()}
        self.trace: list[dict[str, Any]] | None = [] if keep_trace else None

    def record(
        self,
        result: PerceptionResult,
        truth: ObjectTruth | None,
        sent: Sent,
        latency_s: float | None = None,
        known_bar: Bar | None = None,
    ) -> None:
        """One processed frame: its estimates, the truth when it was taken, what was sent, and the bar the
        loop knew when it arrived (its offset from the truth goes into the trace)."""
        self.processed += 1
        if latency_s is not None:
            self.latency_s.append(latency_s)
        if "total" in result.timings_ms:
            self.pipeline_ms.append(result.timings_ms["total"])
        row: dict[str, Any] = {"t": result.stamp}
        if result.bar is not None:
            st = self.objects["bar"]
            st.status[result.bar.status.value] += 1
            st.sent += int(sent.bar is not None)
            row["bar"] = {"status": result.bar.status.value, "sent": sent.bar is not None}
            if result.bar.status is Status.SEEN and result.bar.point is not None:
                row["bar"].update(
                    point=[float(v) for v in result.bar.point],
                    yaw=float(result.bar.yaw or 0.0),
                    range=result.bar.range,
                    sigma_offset=result.bar.sigma_offset,
                    sigma_yaw=result.bar.sigma_yaw,
                    height=result.bar.height,
                    extent=list(result.bar.extent or ()),
                    reason=sent.bar_reason,
                )
                if truth is not None and truth.bar is not None:
                    e, ey = bar_errors(result.bar, truth.bar)
                    st.errors.append((float(result.bar.range or 0.0), e, ey))
                    row["bar"].update(error=e, yaw_error=ey)
            if truth is not None and truth.bar is not None:
                row["bar_true"] = truth.bar.to_json()
                if known_bar is not None:
                    row["bar_known_error"] = bar_offset(known_bar, truth.bar)
        if result.ball is not None:
            st = self.objects["ball"]
            st.status[result.ball.status.value] += 1
            st.sent += int(sent.ball is not None)
            row["ball"] = {"status": result.ball.status.value, "sent": sent.ball is not None}
            if result.ball.status is Status.SEEN and result.ball.centre is not None:
                row["ball"].update(
                    centre=[float(v) for v in result.ball.centre],
                    range=result.ball.range,
                    sigma=result.ball.sigma,
                    reason=sent.ball_reason,
                )
                if truth is not None and truth.ball is not None:
                    e = float(np.linalg.norm(result.ball.centre - truth.ball))
                    st.errors.append((float(result.ball.range or 0.0), e, 0.0))
                    row["ball"]["error"] = e
            if truth is not None and truth.ball is not None:
                row["ball_true"] = [float(v) for v in truth.ball]
        if self.trace is not None:
            self.trace.append(row)

    def summary(self, sim_time_s: float, wall_time_s: float) -> dict[str, Any]:
        """The summary's ``perception`` field (plain JSON)."""
        out: dict[str, Any] = {
            "camera": f"{self.size[0]}x{self.size[1]}",
            "rate_hz": self.rate,
            "frames_requested": self.requested,
            "frames_processed": self.processed,
            "frames_lost": self.requested - self.processed,
            "frames_per_sim_s": self.processed / sim_time_s if sim_time_s > 0 else None,
            "frames_per_wall_s": self.processed / wall_time_s if wall_time_s > 0 else None,
            "pipeline_ms": _stats(self.pipeline_ms, 1.0),
            "latency_ms": _stats(self.latency_s, 1e3),
            "objects": {},
        }
        for name, st in self.objects.items():
            if not any(st.status.values()):
                continue
            bins = []
            for lo, hi in zip(RANGE_BINS[:-1], RANGE_BINS[1:]):
                rows = [(e, ey) for r, e, ey in st.errors if lo <= r < hi]
                if not rows:
                    continue
                err = np.array([e for e, _ in rows])
                b: dict[str, Any] = {
                    "range_m": [lo, hi if math.isfinite(hi) else None],
                    "frames": len(rows),
                    "median_mm": 1e3 * float(np.median(err)),
                    "max_mm": 1e3 * float(err.max()),
                }
                if name == "bar":
                    b["yaw_max_deg"] = math.degrees(max(ey for _, ey in rows))
                bins.append(b)
            out["objects"][name] = {"frames": dict(st.status), "sent": st.sent, "error_by_range": bins}
        return out


def _stats(values: list[float], scale: float) -> dict[str, float] | None:
    if not values:
        return None
    a = scale * np.asarray(values, dtype=float)
    return {
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "count": int(a.size),
    }
