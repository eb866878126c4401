"""Pinhole camera and rectified stereo rig (OpenCV pixel convention).

A camera frame is an *optical* frame: z forward along the optical axis, x right,
y down [m]. A pixel ``(u, v)`` (column, row) has its centre at integer
coordinates, ``(0, 0)`` being the centre of the top-left pixel. A point
``P = (X, Y, Z)`` in the camera frame projects to::

    u = fx X / Z + cx,    v = fy Y / Z + cy          (no distortion)

A rectified stereo pair has two such cameras with the same intrinsics, the right
one displaced by the baseline ``B`` [m] along the left camera's x axis. A point
of disparity ``d = u_left - u_right`` [px] lies at depth ``Z = fx B / d``.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.perception.errors import PerceptionError


@dataclass(frozen=True)
class PinholeCamera:
    """Intrinsics of an undistorted pinhole camera.

    Attributes:
        width, height: Image size [px].
        fx, fy: Focal lengths [px].
        cx, cy: Principal point [px], OpenCV convention (pixel centres at integers).
    """

    width: int
    height: int
    fx: float
    fy: float
    cx: float
    cy: float

    def __post_init__(self) -> None:
        if self.width < 1 or self.height < 1:
            raise PerceptionError(f"camera size {self.width}x{self.height} must be at least 1x1 px")
        if not (np.isfinite(self.fx) and np.isfinite(self.fy) and self.fx > 0.0 and self.fy > 0.0):
            raise PerceptionError(f"camera focal lengths fx={self.fx}, fy={self.fy} must be finite and > 0 [px]")
        if not (np.isfinite(self.cx) and np.isfinite(self.cy)):
            raise PerceptionError(f"camera principal point ({self.cx}, {self.cy}) must be finite [px]")

    @property
    def K(self) -> NDArray[np.float64]:
        """The 3x3 intrinsic matrix ``[[fx, 0, cx], [0, fy, cy], [0, 0, 1]]``."""
        return np.array([[self.fx, 0.0, self.cx], [0.0, self.fy, self.cy], [0.0, 0.0, 1.0]])

    @property
    def shape(self) -> tuple[int, int]:
        """``(height, width)`` of its images, as numpy shapes them."""
        return self.height, self.width

    def project(self, P: NDArray[np.float64]) -> NDArray[np.float64]:
        """Pixels ``(N, 2)`` of camera-frame points ``P`` ``(N, 3)`` [m]; ``u = fx X/Z + cx``, ``v = fy Y/Z + cy``.

        Points at ``Z <= 0`` (behind the camera) give NaN.
        """
        P = np.atleast_2d(np.asarray(P, dtype=float))
        Z = np.where(P[:, 2] > 0.0, P[:, 2], np.nan)
        return np.column_stack([self.fx * P[:, 0] / Z + self.cx, self.fy * P[:, 1] / Z + self.cy])

    def rays(self, uv: NDArray[np.float64]) -> NDArray[np.float64]:
        """Directions ``(N, 3)`` with ``Z = 1`` of pixels ``uv`` ``(N, 2)``: ``((u - cx)/fx, (v - cy)/fy, 1)``."""
        uv = np.atleast_2d(np.asarray(uv, dtype=float))
        return np.column_stack([(uv[:, 0] - self.cx) / self.fx, (uv[:, 1] - self.cy) / self.fy, np.ones(len(uv))])

    def in_view(self, P: NDArray[np.float64], margin: float = 0.0) -> NDArray[np.bool_]:
        """Which camera-frame points ``(N, 3)`` project inside the image, ``margin`` [px] away from its border."""
        uv = self.project(P)
        with np.errstate(invalid="ignore"):
            return (
                (uv[:, 0] >= -0.5 + margin)
                & (uv[:, 0] <= self.width - 0.5 - margin)
                & (uv[:, 1] >= -0.5 + margin)
                & (uv[:, 1] <= self.height - 0.5 - margin)
            )


@dataclass(frozen=True)
class StereoRig:
    """A rectified stereo pair: both cameras ``camera``, the right one at ``+baseline`` along the left's x.

    Attributes:
        camera: Intrinsics of both (rectified) cameras.
        baseline: Distance between the optical centres [m].
    """

    camera: PinholeCamera
    baseline: float

    def __post_init__(self) -> None:
        if not (np.isfinite(self.baseline) and self.baseline > 0.0):
            raise PerceptionError(f"stereo baseline {self.baseline} must be finite and > 0 [m]")

    @property
    def Q(self) -> NDArray[np.float64]:
        """The 4x4 reprojection matrix of ``cv2.reprojectImageTo3D``: ``(u, v, d, 1) -> (X, Y, Z, W)``.

        ``Q = [[1, 0, 0, -cx], [0, fx/fy, 0, -cy fx/fy], [0, 0, 0, fx], [0, 0, 1/B, 0]]`` scaled so that
        ``Z = fx B / d``, ``X = (u - cx) Z / fx``, ``Y = (v - cy) Z / fy``.
        """
        c = self.camera
        return np.array(
            [
                [1.0, 0.0, 0.0, -c.cx],
                [0.0, c.fx / c.fy, 0.0, -c.cy * c.fx / c.fy],
                [0.0, 0.0, 0.0, c.fx],
                [0.0, 0.0, 1.0 / self.baseline, 0.0],
            ]
        )

    def depth(self, disparity: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Depth ``Z = fx B / d`` [m] of disparities ``d`` [px]."""
        return self.camera.fx * self.baseline / np.asarray(disparity, dtype=float)

    def disparity(self, Z: NDArray[np.float64] | float) -> NDArray[np.float64]:
        """Disparity ``d = fx B / Z`` [px] of depths ``Z`` [m]."""
        return self.camera.fx * self.baseline / np.asarray(Z, dtype=float)

    def depth_sigma(self, Z: NDArray[np.float64] | float, disparity_sigma: float) -> NDArray[np.float64]:
        """Depth standard deviation ``σ_Z = Z² σ_d / (fx B)`` [m] for a disparity error ``σ_d`` [px]."""
        Z = np.asarray(Z, dtype=float)
        return Z * Z * disparity_sigma / (self.camera.fx * self.baseline)
