"""The perception pipeline: a stereo frame and the camera's world pose in, object estimates out.

Per frame, for each configured target (a ball, a bar)::

    CAMShift on the left image's hue-saturation back-projection → the target's pixels
    (eroded by ``erode`` px: silhouette pixels mix the object's disparity with the background's)
    SGBM on the rows and columns the targets cover → disparities → camera-frame points
    statistical outlier removal → inliers
    ball: centre (camera frame) → world;  bar: points → world → axis line on the ground

The camera's world pose ``T_world_cam`` comes from the caller: the robot's
measured joints and odometry through Pinocchio and the (calibrated) extrinsic
(:class:`~stepopt.perception.camera_pose.CameraPoseModel`). The pipeline never
reads a pose from a simulator.

**Status.** A target is ``seen`` when it was tracked and has at least
``min_points`` inlier points. Otherwise it is ``not_in_view`` when the last
seen position (or the prior given by :meth:`Perception.set_prior`) projects
outside the image, or when the ball's pixels touch the image border (a cut
ball would bias its centre), and ``lost`` otherwise. A status other than
``seen`` carries no position.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field
from typing import Any

import cv2
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from stepopt.geometry.obstacles import Bar
from stepopt.perception.camera_model import StereoRig
from stepopt.perception.errors import PerceptionError
from stepopt.perception.estimates import (
    BAR_FITS,
    BallEstimate,
    BarEstimate,
    ExtrinsicSigma,
    Status,
    UncertaintyParams,
    estimate_ball,
    estimate_bar,
)
from stepopt.perception.images import StereoImages
from stepopt.perception.outliers import OutlierParams, statistical_inliers, subsample
from stepopt.perception.stereo import SgbmParams, StereoMatcher
from stepopt.perception.tracking import CamShiftTracker, ColourModel, Track, TrackerParams, to_hsv


@dataclass(frozen=True)
class BallTarget:
    """The ball to perceive: its colour model and radius [m]."""

    colour: ColourModel
    radius: float = 0.05


@dataclass(frozen=True)
class BarTarget:
    """The bar to perceive: its colour model and radius [m]."""

    colour: ColourModel
    radius: float = 0.03


@dataclass(frozen=True)
class PerceptionParams:
    """Settings of every stage of the pipeline.

    Attributes:
        sgbm: Stereo matcher.
        tracker: CAMShift and its lost / re-acquire rule.
        outliers: Statistical outlier removal.
        uncertainty: Error model of the stereo points.
        ball_method: ``"sphere_fit"`` or ``"centroid"`` (:mod:`stepopt.perception.estimates`); the fit measured
            better (docs/perception.md).
        min_points: A target needs at least this many inlier points to be ``seen``.
        erode_ball, erode_bar: Erosion of the target's pixel mask [px] before taking its points.
        bar_border: The bar's pixels this close to the image border [fraction of the image height] are
            not used: where the border cuts the bar, a column holds part of its cross-section only and the
            axis correction (``π r / 4`` toward the camera) is wrong there (a bar along the bottom edge
            read 2.3 cm too low and turned 4°). 0.04 is 10 px at 240 rows, about the bar's thickness at
            1.2 m.
        region_margin: Margin around the targets' windows where SGBM runs [px].
        bar_height_gate: A bar lies on the floor: its points (world frame) must lie within
            ``[-gate, 2 r + gate]`` of height [m]; wrong matches (a band matched with another) are far off.
        bar_fit: ``"fused"`` (stereo depth and the floor constraint, by their variances), ``"stereo"`` (the
            point cloud alone) or ``"floor"`` (:func:`~stepopt.perception.estimates.estimate_bar`).
    """

    sgbm: SgbmParams = SgbmParams()
    tracker: TrackerParams = TrackerParams()
    outliers: OutlierParams = OutlierParams()
    uncertainty: UncertaintyParams = UncertaintyParams()
    ball_method: str = "sphere_fit"
    min_points: int = 30
    erode_ball: int = 1
    erode_bar: int = 1
    bar_border: float = 0.04
    region_margin: int = 4
    bar_height_gate: float = 0.1
    bar_fit: str = "fused"

    def __post_init__(self) -> None:
        if self.bar_fit not in BAR_FITS:
            raise PerceptionError(f"perception.bar_fit {self.bar_fit!r} must be one of {BAR_FITS}")
        if self.ball_method not in ("centroid", "sphere_fit"):
            raise PerceptionError(f"perception.ball_method {self.ball_method!r} must be 'centroid' or 'sphere_fit'")
        if not (math.isfinite(self.bar_border) and 0.0 <= self.bar_border < 0.5):
            raise PerceptionError(f"perception.bar_border {self.bar_border} must lie in [0, 0.5) (image height)")
        if self.min_points < 3 or self.erode_ball < 0 or self.erode_bar < 0 or self.region_margin < 0:
            raise PerceptionError(f"perception parameters {self} out of range (min_points >= 3, margins >= 0)")


@dataclass(frozen=True)
class PerceptionResult:
    """What one stereo frame gave.

    Attributes:
        stamp: Time of the frame [s].
        ball: The ball's estimate (``None`` when no ball is configured).
        bar: The bar's estimate (``None`` when no bar is configured).
        timings_ms: Time of each stage [ms]: ``track``, ``stereo``, ``points``, ``filter``, ``fit``, ``total``.
        windows: Tracked window ``(x, y, w, h)`` [px] of each target found (``"ball"``, ``"bar"``).
    """

    stamp: float
    ball: BallEstimate | None
    bar: BarEstimate | None
    timings_ms: dict[str, float] = field(default_factory=dict)
    windows: dict[str, tuple[int, int, int, int]] = field(default_factory=dict)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: ``{"stamp", "ball", "bar", "timings_ms", "windows"}`` (estimates by their ``to_json``)."""
        return {
            "stamp": float(self.stamp),
            "ball": None if self.ball is None else self.ball.to_json(),
            "bar": None if self.bar is None else self.bar.to_json(),
            "timings_ms": {k: float(v) for k, v in self.timings_ms.items()},
            "windows": {k: [int(x) for x in w] for k, w in self.windows.items()},
        }

    @classmethod
    def from_json(cls, obj: Any, where: str = "perception") -> PerceptionResult:
        """Parse :meth:`to_json`'s form.

        Raises:
            PerceptionError: a field is missing or malformed (the message names it).
        """
        if not isinstance(obj, dict):
            raise PerceptionError(f"{where}: expected an object, got {type(obj).__name__}")
        stamp = obj.get("stamp")
        if isinstance(stamp, bool) or not isinstance(stamp, (int, float)) or not math.isfinite(stamp):
            raise PerceptionError(f"{where}.stamp: expected a finite number, got {stamp!r}")
        ball = None if obj.get("ball") is None else BallEstimate.from_json(obj["ball"], f"{where}.ball")
        bar = None if obj.get("bar") is None else BarEstimate.from_json(obj["bar"], f"{where}.bar")
        timings = obj.get("timings_ms", {})
        windows = obj.get("windows", {})
        if not isinstance(timings, dict) or not isinstance(windows, dict):
            raise PerceptionError(f"{where}: timings_ms and windows must be objects")
        return cls(
            float(stamp),
            ball,
            bar,
            {str(k): float(v) for k, v in timings.items()},
            {str(k): tuple(int(x) for x in w) for k, w in windows.items()},  # type: ignore[misc]
        )


def _erode(mask: NDArray[np.bool_], px: int) -> NDArray[np.bool_]:
    if px <= 0:
        return mask
    k = np.ones((2 * px + 1, 2 * px + 1), np.uint8)
    return cv2.erode(mask.astype(np.uint8), k).astype(bool)


def _touches_border(mask: NDArray[np.bool_]) -> bool:
    return bool(mask[0].any() or mask[-1].any() or mask[:, 0].any() or mask[:, -1].any())


class Perception:
    """Ball and bar estimates from the head stereo pair.

    Args:
        rig: The rectified stereo rig (intrinsics of both cameras, baseline).
        params: Settings of the pipeline.
        ball: The ball to perceive, if any.
        bar: The bar to perceive, if any.
        extrinsic_sigma: Uncertainty of the camera pose (of the extrinsic in use), added to the estimates'.
    """

    def __init__(
        self,
        rig: StereoRig,
        params: PerceptionParams = PerceptionParams(),
        ball: BallTarget | None = None,
        bar: BarTarget | None = None,
        extrinsic_sigma: ExtrinsicSigma = ExtrinsicSigma(),
    ) -> None:
        if ball is None and bar is None:
            raise PerceptionError("perception needs a ball or a bar to look for")
        self.rig = rig
        self.params = params
        self.ball, self.bar = ball, bar
        self.extrinsic_sigma = extrinsic_sigma
        self.matcher = StereoMatcher(rig, params.sgbm)
        self._trackers = {
            name: CamShiftTracker(t.colour, params.tracker)
            for name, t in (("ball", ball), ("bar", bar))
            if t is not None
        }
        self._prior_ball: NDArray[np.float64] | None = None
        self._prior_bar: Bar | None = None

    def set_prior(self, ball: NDArray[np.float64] | None = None, bar: Bar | None = None) -> None:
        """Where the targets are expected (world frame), until they are seen: for ``not_in_view`` and re-acquisition."""
        if ball is not None:
            self._prior_ball = np.asarray(ball, dtype=float)
        if bar is not None:
            self._prior_bar = bar

    def reset(self) -> None:
        """Forget the trackers' windows and the priors."""
        for t in self._trackers.values():
            t.reset()
        self._prior_ball, self._prior_bar = None, None

    # ----------------------------------------------------------- predictions
    def _prior_points(self, name: str) -> NDArray[np.float64] | None:
        if name == "ball" and self._prior_ball is not None:
            return self._prior_ball[None, :]
        if name == "bar" and self._prior_bar is not None:
            b = self._prior_bar
            s = np.linspace(0.0, 1.0, 41)[:, None]
            return np.column_stack(
                [(1 - s) * np.array([[b.x0, b.y0]]) + s * np.array([[b.x1, b.y1]]), np.full(len(s), b.radius)]
            )
        return None

    def _predicted_pixels(
        self, name: str, T_world_cam: pin.SE3
    ) -> tuple[NDArray[np.float64], NDArray[np.bool_]] | None:
        P = self._prior_points(name)
        if P is None:
            return None
        Pc = (P - T_world_cam.translation) @ T_world_cam.rotation  # R^T (p - t), row-wise
        return self.rig.camera.project(Pc), self.rig.camera.in_view(Pc)

    def _missing_status(self, name: str, T_world_cam: pin.SE3) -> Status:
        pred = self._predicted_pixels(name, T_world_cam)
        if pred is not None and not pred[1].any():
            return Status.NOT_IN_VIEW
        return Status.LOST

    # ------------------------------------------------------------------ frame
    def process(self, images: StereoImages, T_world_cam: pin.SE3) -> PerceptionResult:
        """Estimates of the configured targets in one stereo frame.

        Args:
            images: The rectified stereo pair (the rig's size).
            T_world_cam: World pose of the left optical frame when the images were taken.

        Raises:
            PerceptionError: the images do not match the rig.
        """
        t0 = time.perf_counter()
        cam = self.rig.camera
        if images.size != (cam.width, cam.height):
            raise PerceptionError(
                f"stereo images are {images.size[0]}x{images.size[1]} px, the rig's camera {cam.width}x{cam.height}"
            )
        hsv = to_hsv(images.left)
        tracks: dict[str, Track] = {}
        for name, tracker in self._trackers.items():
            pred = self._predicted_pixels(name, T_world_cam)
            hint = None
            if pred is not None and pred[1].any():
                hint = tuple(float(v) for v in np.nanmean(pred[0][pred[1]], axis=0))
            tracks[name] = tracker.update(hsv, hint)  # type: ignore[arg-type]
        t1 = time.perf_counter()
        found = {n: tr for n, tr in tracks.items() if tr.found and tr.window is not None}
        disparity = None
        if found:
            m = self.params.region_margin
            xs0 = min(tr.window[0] for tr in found.values()) - m  # type: ignore[index]
            ys0 = min(tr.window[1] for tr in found.values()) - m  # type: ignore[index]
            xs1 = max(tr.window[0] + tr.window[2] for tr in found.values()) + m  # type: ignore[index]
            ys1 = max(tr.window[1] + tr.window[3] for tr in found.values()) + m  # type: ignore[index]
            disparity = self.matcher.disparity(images, (xs0, ys0, xs1 - xs0, ys1 - ys0))
        t2 = time.perf_counter()
        timings = {"track": 0.0, "stereo": 0.0, "points": 0.0, "filter": 0.0, "fit": 0.0}
        timings["track"], timings["stereo"] = 1e3 * (t1 - t0), 1e3 * (t2 - t1)
        ball_est = bar_est = None
        stamp = images.stamp
        for name in self._trackers:
            tr = tracks[name]
            est: BallEstimate | BarEstimate
            if name not in found or disparity is None:
                est = self._unseen(name, stamp, self._missing_status(name, T_world_cam))
            elif name == "ball" and _touches_border(tr.mask):
                est = self._unseen(name, stamp, Status.NOT_IN_VIEW)
            else:
                est = self._measure(name, tr, disparity, T_world_cam, stamp, timings)
            if name == "ball":
                ball_est = est
            else:
                bar_est = est
        timings["total"] = 1e3 * (time.perf_counter() - t0)
        windows = {n: tr.window for n, tr in found.items() if tr.window is not None}
        return PerceptionResult(stamp, ball_est, bar_est, timings, windows)  # type: ignore[arg-type]

    def _unseen(self, name: str, stamp: float, status: Status) -> BallEstimate | BarEstimate:
        return BallEstimate(status, stamp) if name == "ball" else BarEstimate(status, stamp)

    def _measure(
        self,
        name: str,
        track: Track,
        disparity: NDArray[np.float32],
        T_world_cam: pin.SE3,
        stamp: float,
        timings: dict[str, float],
    ) -> BallEstimate | BarEstimate:
        p = self.params
        ta = time.perf_counter()
        mask = _erode(track.mask, p.erode_ball if name == "ball" else p.erode_bar)
        if name == "bar" and p.bar_border > 0.0:
            b = int(math.ceil(p.bar_border * mask.shape[0]))
            mask = mask.copy()
            mask[:b], mask[-b:], mask[:, :b], mask[:, -b:] = False, False, False, False
        P, _ = self.matcher.points(disparity, mask)
        if name == "bar" and len(P):
            assert self.bar is not None
            z = P @ T_world_cam.rotation[2] + T_world_cam.translation[2]
            P = P[(z >= -p.bar_height_gate) & (z <= 2.0 * self.bar.radius + p.bar_height_gate)]
        tb = time.perf_counter()
        if len(P) >= p.min_points:
            P = P[subsample(P, p.outliers.max_points)]
            P = P[statistical_inliers(P, p.outliers)]
        tc = time.perf_counter()
        timings["points"] += 1e3 * (tb - ta)
        timings["filter"] += 1e3 * (tc - tb)
        if len(P) < p.min_points:
            return self._unseen(name, stamp, Status.LOST)
        sigma = self.extrinsic_sigma
        est: BallEstimate | BarEstimate
        if name == "ball":
            assert self.ball is not None
            est = estimate_ball(P, T_world_cam, self.ball.radius, self.rig, p.uncertainty, stamp, p.ball_method, sigma)
        else:
            assert self.bar is not None
            Pw = P @ T_world_cam.rotation.T + T_world_cam.translation
            est = estimate_bar(Pw, T_world_cam, self.bar.radius, self.rig, p.uncertainty, stamp, sigma, p.bar_fit)
        timings["fit"] += 1e3 * (time.perf_counter() - tc)
        if not _finite(est):
            return self._unseen(name, stamp, Status.LOST)
        if isinstance(est, BallEstimate):
            self._prior_ball = est.centre
        else:
            self._prior_bar = est.apply_to(self._prior_bar if self._prior_bar is not None else _bar_of(est))
        return est


def _bar_of(est: BarEstimate) -> Bar:
    """The visible part of a seen bar as a :class:`Bar` (a prior for the next frames)."""
    assert est.point is not None and est.extent is not None and est.height is not None
    a, b = est.point + est.extent[0] * est.direction, est.point + est.extent[1] * est.direction
    return Bar(float(a[0]), float(a[1]), float(b[0]), float(b[1]), max(est.height, 1e-3))


def _finite(est: BallEstimate | BarEstimate) -> bool:
    if isinstance(est, BallEstimate):
        return est.centre is not None and bool(np.all(np.isfinite(est.centre)))
    return (
        est.point is not None
        and est.yaw is not None
        and bool(np.all(np.isfinite(est.point)))
        and math.isfinite(est.yaw)
    )
