"""Stereo depth: semi-global block matching (``cv2.StereoSGBM``) on a rectified pair, then 3-D points.

The left image is the reference. SGBM runs on grey images and returns the
disparity ``d = u_left - u_right`` in 1/16 px (CV_16S); invalid pixels are
negative. A pixel ``(u, v)`` of disparity ``d`` back-projects (``Q`` of
:class:`~stepopt.perception.camera_model.StereoRig`, ``cv2.perspectiveTransform``)
to the camera-frame point::

    Z = fx B / d,   X = (u - cx) Z / fx,   Y = (v - cy) Z / fy        [m]

Matching only the rows and columns the targets need saves time: for a region
``[x0, x1) x [y0, y1)`` of the left image, SGBM runs on columns
``[x0 - D - w, x1 + w)`` of rows ``[y0 - w, y1 + w)`` (``D`` the number of
disparities, ``w`` the block margin), which gives the same disparities inside
the region as the full frame except at SGBM's path-aggregation horizon.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from stepopt.perception.camera_model import StereoRig
from stepopt.perception.errors import PerceptionError
from stepopt.perception.images import StereoImages

_MODES = {
    "sgbm": cv2.STEREO_SGBM_MODE_SGBM,
    "3way": cv2.STEREO_SGBM_MODE_SGBM_3WAY,
    "hh": cv2.STEREO_SGBM_MODE_HH,
    "hh4": cv2.STEREO_SGBM_MODE_HH4,
}


@dataclass(frozen=True)
class SgbmParams:
    """Settings of ``cv2.StereoSGBM_create`` (grey input).

    Attributes:
        min_depth: Nearest depth to match [m]; sets ``numDisparities = 16 ceil(fx B / min_depth / 16)``.
        block_size: Matched block size [px] (odd).
        p1, p2: Smoothness penalties per grey channel, times ``block_size²`` (OpenCV's 8 and 32).
        disp12_max_diff: Left-right consistency tolerance [px].
        uniqueness_ratio: Margin of the best match over the second best [%].
        speckle_window: Largest speckle region filtered out [px].
        speckle_range: Largest disparity variation inside a connected region [px] (OpenCV multiplies it by 16).
        pre_filter_cap: Truncation of the pre-filtered image.
        mode: ``"3way"`` (fast), ``"sgbm"`` (5 paths), ``"hh"`` or ``"hh4"`` (8 or 4 paths, full).
        roi_margin: Extra rows and columns matched around a region [px].
    """

    min_depth: float = 0.5
    block_size: int = 5
    p1: int = 8
    p2: int = 32
    disp12_max_diff: int = 1
    uniqueness_ratio: int = 10
    speckle_window: int = 100
    speckle_range: int = 2
    pre_filter_cap: int = 63
    mode: str = "3way"
    roi_margin: int = 8

    def __post_init__(self) -> None:
        if not (math.isfinite(self.min_depth) and self.min_depth > 0.0):
            raise PerceptionError(f"sgbm.min_depth {self.min_depth} must be > 0 [m]")
        if self.block_size < 1 or self.block_size % 2 == 0:
            raise PerceptionError(f"sgbm.block_size {self.block_size} must be an odd number >= 1")
        if self.mode not in _MODES:
            raise PerceptionError(f"sgbm.mode {self.mode!r} must be one of {sorted(_MODES)}")
        if self.roi_margin < 0:
            raise PerceptionError(f"sgbm.roi_margin {self.roi_margin} must be >= 0")

    def num_disparities(self, rig: StereoRig) -> int:
        """``16 ceil(fx B / min_depth / 16)`` [px]."""
        return 16 * int(math.ceil(rig.camera.fx * rig.baseline / self.min_depth / 16.0))


class StereoMatcher:
    """SGBM disparities and 3-D points of a rectified stereo rig.

    Args:
        rig: The rectified rig (intrinsics, baseline).
        params: SGBM settings.
    """

    def __init__(self, rig: StereoRig, params: SgbmParams = SgbmParams()) -> None:
        self.rig = rig
        self.params = params
        self.num_disparities = params.num_disparities(rig)
        bs = params.block_size
        self._sgbm = cv2.StereoSGBM.create(
            minDisparity=0,
            numDisparities=self.num_disparities,
            blockSize=bs,
            P1=params.p1 * bs * bs,
            P2=params.p2 * bs * bs,
            disp12MaxDiff=params.disp12_max_diff,
            preFilterCap=params.pre_filter_cap,
            uniquenessRatio=params.uniqueness_ratio,
            speckleWindowSize=params.speckle_window,
            speckleRange=params.speckle_range,
            mode=_MODES[params.mode],
        )

    def _check(self, images: StereoImages) -> None:
        cam = self.rig.camera
        if images.size != (cam.width, cam.height):
            raise PerceptionError(
                f"stereo images are {images.size[0]}x{images.size[1]} px, the rig's camera {cam.width}x{cam.height}"
            )

    def disparity(self, images: StereoImages, region: tuple[int, int, int, int] | None = None) -> NDArray[np.float32]:
        """Disparity of the left image [px], ``(H, W)`` float32, NaN where SGBM gives none.

        Args:
            images: The rectified pair.
            region: ``(x, y, w, h)`` [px] of the left image that is needed; outside it the result is NaN
                (``None``: the whole frame).
        """
        self._check(images)
        H, W = images.left.shape[:2]
        out = np.full((H, W), np.nan, dtype=np.float32)
        if region is None:
            x0, y0, x1, y1 = 0, 0, W, H
        else:
            x, y, w, h = region
            x0, y0, x1, y1 = max(x, 0), max(y, 0), min(x + w, W), min(y + h, H)
            if x1 <= x0 or y1 <= y0:
                return out
        m = self.params.roi_margin + self.params.block_size // 2
        cx0, cy0 = max(x0 - self.num_disparities - m, 0), max(y0 - m, 0)
        cx1, cy1 = min(x1 + m, W), min(y1 + m, H)
        # SGBM needs a crop wider than its disparity range (a narrower one, e.g. a window at the left
        # border, made OpenCV 5.1 allocate 2^64 bytes): widen it to the right, within the image.
        need = self.num_disparities + self.params.block_size + 1
        if cx1 - cx0 < need:
            cx1 = min(cx0 + need, W)
            if cx1 - cx0 < need:
                return out
        gl = cv2.cvtColor(images.left[cy0:cy1, cx0:cx1], cv2.COLOR_RGB2GRAY)
        gr = cv2.cvtColor(images.right[cy0:cy1, cx0:cx1], cv2.COLOR_RGB2GRAY)
        raw = self._sgbm.compute(gl, gr)
        d = raw.astype(np.float32) / 16.0
        d[raw <= 0] = np.nan
        # A column closer than numDisparities to the crop's left edge cannot see its whole range.
        if cx0 > 0:
            d[:, : min(self.num_disparities, d.shape[1])] = np.nan
        out[y0:y1, x0:x1] = d[y0 - cy0 : y1 - cy0, x0 - cx0 : x1 - cx0]
        return out

    def points(
        self, disparity: NDArray[np.float32], mask: NDArray[np.bool_]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Camera-frame points ``(N, 3)`` [m] and their pixels ``(N, 2)`` of the ``mask`` pixels with a disparity.

        ``(X, Y, Z, W) = Q (u, v, d, 1)`` by ``cv2.perspectiveTransform``.
        """
        if disparity.shape != mask.shape:
            raise PerceptionError(f"disparity {disparity.shape} and mask {mask.shape} differ in shape")
        v, u = np.nonzero(mask & np.isfinite(disparity))
        if len(u) == 0:
            return np.zeros((0, 3)), np.zeros((0, 2))
        uvd = np.column_stack([u, v, disparity[v, u]]).astype(np.float64).reshape(-1, 1, 3)
        # float64 in, float64 out; OpenCV's stubs type the result as MatLike.
        P = cast(NDArray[np.float64], cv2.perspectiveTransform(uvd, self.rig.Q)).reshape(-1, 3)
        return P, np.column_stack([u, v]).astype(np.float64)
