"""CAMShift tracking of a coloured object on a hue–saturation back-projection (Bradski 1998).

The target's colour model is a box in OpenCV's HSV space (hue 0-180,
saturation and value 0-255) given by the configuration, never learnt from a
ground-truth mask: a 2-D hue x saturation histogram is 255 on the bins inside
the box and 0 elsewhere. ``cv2.calcBackProject`` maps each pixel to its bin's
value, pixels darker than ``value_min`` are zeroed (their hue is unreliable),
and ``cv2.CamShift`` moves and resizes the search window onto the mode of the
back-projection.

Hue *and* saturation matter: the scene's bar (hue 14, saturation 225) and a
brown table (hue 15, saturation 140) have the same hue, and a hue-only model
lights the table. Rendering keeps hue and saturation exact under shading (only
the value changes), so a tight box works in simulation; real cameras need a
wider one.

**Lost / re-acquire rule.** The back-projection's 8-connected components are
the candidate pieces of the target. CAMShift moves the previous frame's window;
if the moved window holds at least ``min_pixels`` target pixels the target is
*tracked*, and the components it touches are its seed. Otherwise the target is
re-*acquired* in the same frame: the component with at least ``min_pixels``
pixels nearest to a predicted pixel (if given), or else the largest, is the
seed. With no such component the track is *lost* and the window dropped.

**Completion.** A banded bar falls apart into one component per band, so the
seed grows by single linkage: a component joins when the gap between its
bounding box and a member's is at most ``link_factor`` times the larger of the
two boxes' long sides (bands are as long as the gaps between them). The
target's pixels are the members' pixels, its window their bounding box.
"""

from __future__ import annotations

import enum
from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
from numpy.typing import NDArray

from stepopt.perception.errors import PerceptionError

HUE_RANGE = 180
"""OpenCV's 8-bit hue scale: 0-180."""


@dataclass(frozen=True)
class ColourModel:
    """A target colour: a box in hue x saturation, plus a brightness floor.

    Attributes:
        hue: Centre hue, OpenCV scale [0, 180).
        hue_tolerance: Half width of the hue interval (it wraps round 0/180).
        saturation_min, saturation_max: Saturation interval [0, 255].
        value_min: Darker pixels are ignored [0, 255].
        hue_bins, saturation_bins: Histogram resolution.
    """

    hue: float
    hue_tolerance: float = 6.0
    saturation_min: int = 150
    saturation_max: int = 255
    value_min: int = 30
    hue_bins: int = 180
    saturation_bins: int = 64

    def __post_init__(self) -> None:
        if not 0.0 <= self.hue < HUE_RANGE:
            raise PerceptionError(f"colour model hue {self.hue} must lie in [0, 180) (OpenCV scale)")
        if not 0.0 < self.hue_tolerance < HUE_RANGE / 2:
            raise PerceptionError(f"colour model hue_tolerance {self.hue_tolerance} must lie in (0, 90)")
        if not 0 <= self.saturation_min <= self.saturation_max <= 255:
            raise PerceptionError(
                f"colour model saturation [{self.saturation_min}, {self.saturation_max}] "
                "must be an interval inside [0, 255]"
            )
        if not 0 <= self.value_min <= 255:
            raise PerceptionError(f"colour model value_min {self.value_min} must lie in [0, 255]")
        if self.hue_bins < 1 or self.saturation_bins < 1:
            raise PerceptionError("colour model needs at least one hue and one saturation bin")

    @classmethod
    def from_rgb(
        cls, rgb: tuple[float, ...], hue_tolerance: float = 6.0, saturation_tolerance: int = 40, value_min: int = 30
    ) -> ColourModel:
        """The model of a nominal colour ``rgb`` (floats in [0, 1]): its hue ± tolerance, saturation ± tolerance."""
        px = np.array([[[round(255 * c) for c in rgb[:3]]]], dtype=np.uint8)
        h, s, _ = (int(x) for x in cv2.cvtColor(px, cv2.COLOR_RGB2HSV)[0, 0])
        return cls(
            hue=float(h),
            hue_tolerance=hue_tolerance,
            saturation_min=max(s - saturation_tolerance, 0),
            saturation_max=min(s + saturation_tolerance, 255),
            value_min=value_min,
        )

    def histogram(self) -> NDArray[np.float32]:
        """The ``(hue_bins, saturation_bins)`` histogram: 255 on bins whose centre is in the box, 0 elsewhere."""
        hc = (np.arange(self.hue_bins) + 0.5) * HUE_RANGE / self.hue_bins
        sc = (np.arange(self.saturation_bins) + 0.5) * 256.0 / self.saturation_bins
        dh = np.abs((hc - self.hue + HUE_RANGE / 2) % HUE_RANGE - HUE_RANGE / 2)
        h_in = dh <= self.hue_tolerance
        s_in = (sc >= self.saturation_min) & (sc <= self.saturation_max + 1)
        return np.where(h_in[:, None] & s_in[None, :], 255.0, 0.0).astype(np.float32)


def to_hsv(rgb: NDArray[np.uint8]) -> NDArray[np.uint8]:
    """OpenCV HSV (hue 0-180) of an ``(H, W, 3)`` uint8 RGB image."""
    if not isinstance(rgb, np.ndarray) or rgb.ndim != 3 or rgb.shape[2] != 3 or rgb.dtype != np.uint8:
        raise PerceptionError(f"tracking needs an (H, W, 3) uint8 RGB image, got {getattr(rgb, 'shape', None)}")
    # OpenCV's stubs type every returned image as MatLike (any dtype); cvtColor keeps uint8.
    return cast(NDArray[np.uint8], cv2.cvtColor(rgb, cv2.COLOR_RGB2HSV))


def back_project(
    hsv: NDArray[np.uint8], colour: ColourModel, histogram: NDArray[np.float32] | None = None
) -> NDArray[np.uint8]:
    """Back-projection of ``colour`` on an HSV image: ``(H, W)`` uint8, 255 on the target's colour, else 0."""
    hist = colour.histogram() if histogram is None else histogram
    # MatLike in OpenCV's stubs; the back-projection of a uint8 image is uint8.
    bp = cast(NDArray[np.uint8], cv2.calcBackProject([hsv], [0, 1], hist, [0, HUE_RANGE, 0, 256], 1))
    dark = hsv[:, :, 2] < colour.value_min
    bp[dark] = 0
    return bp


class TrackStatus(enum.Enum):
    """What the tracker made of a frame."""

    TRACKED = "tracked"  # CAMShift kept the target
    ACQUIRED = "acquired"  # (re-)acquired from the back-projection's components
    LOST = "lost"  # no candidate in the image


@dataclass(frozen=True)
class TrackerParams:
    """CAMShift settings and the lost / re-acquire rule.

    Attributes:
        min_pixels: A window (or a candidate component) needs at least this many target pixels.
        max_iterations: CAMShift's iteration limit per frame.
        epsilon: CAMShift's convergence threshold [px].
        link_factor: Completion links components whose boxes are at most this many long sides apart.
        link_min: ... and always those at most this far apart [px].
    """

    min_pixels: int = 20
    max_iterations: int = 10
    epsilon: float = 1.0
    link_factor: float = 1.2
    link_min: float = 3.0

    def __post_init__(self) -> None:
        if (
            self.min_pixels < 1
            or self.max_iterations < 1
            or self.epsilon <= 0.0
            or self.link_factor < 0.0
            or self.link_min < 0.0
        ):
            raise PerceptionError(f"tracker parameters {self} must be positive")


@dataclass(frozen=True)
class Track:
    """The target in one frame.

    Attributes:
        status: :class:`TrackStatus`.
        window: Search window ``(x, y, w, h)`` [px] (``None`` when lost).
        box: CAMShift's rotated rectangle ``((cx, cy), (w, h), angle_deg)`` (``None`` unless tracked).
        mask: ``(H, W)`` bool, the target's pixels (the completed components).
        pixels: Number of pixels in ``mask``.
    """

    status: TrackStatus
    window: tuple[int, int, int, int] | None
    box: tuple[tuple[float, float], tuple[float, float], float] | None
    mask: NDArray[np.bool_]
    pixels: int

    @property
    def found(self) -> bool:
        """Tracked or acquired."""
        return self.status is not TrackStatus.LOST


class CamShiftTracker:
    """Tracks one coloured target over frames (CAMShift on the colour model's back-projection).

    Args:
        colour: The target's colour model.
        params: CAMShift settings and the lost/re-acquire rule.
    """

    def __init__(self, colour: ColourModel, params: TrackerParams = TrackerParams()) -> None:
        self.colour = colour
        self.params = params
        self._hist = colour.histogram()
        self.window: tuple[int, int, int, int] | None = None

    def reset(self) -> None:
        """Forget the window (the next frame acquires the target afresh)."""
        self.window = None

    def _complete(self, seed: list[int], stats: NDArray[np.int32]) -> list[int]:
        """The seed's components grown by single linkage (module docstring)."""
        x, y = stats[:, cv2.CC_STAT_LEFT].astype(float), stats[:, cv2.CC_STAT_TOP].astype(float)
        w, h = stats[:, cv2.CC_STAT_WIDTH].astype(float), stats[:, cv2.CC_STAT_HEIGHT].astype(float)
        gx = np.maximum(0.0, np.maximum(x[:, None], x[None, :]) - np.minimum((x + w)[:, None], (x + w)[None, :]))
        gy = np.maximum(0.0, np.maximum(y[:, None], y[None, :]) - np.minimum((y + h)[:, None], (y + h)[None, :]))
        side = np.maximum(w, h)
        link = np.hypot(gx, gy) <= np.maximum(
            self.params.link_factor * np.maximum(side[:, None], side[None, :]), self.params.link_min
        )
        link[0, :] = link[:, 0] = False  # label 0 is the background
        members = set(seed)
        frontier = list(seed)
        while frontier:
            k = frontier.pop()
            for j in np.flatnonzero(link[k]):
                if int(j) not in members:
                    members.add(int(j))
                    frontier.append(int(j))
        return sorted(members)

    def update(self, hsv: NDArray[np.uint8], predicted: tuple[float, float] | None = None) -> Track:
        """Track the target in an HSV frame (:func:`to_hsv`).

        Args:
            hsv: ``(H, W, 3)`` uint8 HSV image.
            predicted: Where the target is expected [px] (picks among candidates on re-acquisition).
        """
        bp = back_project(hsv, self.colour, self._hist)
        target = bp > 0
        H, W = target.shape
        n, labels, stats, centroids = cv2.connectedComponentsWithStats(target.astype(np.uint8), connectivity=8)
        seed: list[int] = []
        status = TrackStatus.ACQUIRED
        box = None
        if self.window is not None:
            x, y, w, h = self.window
            x, y = min(max(x, 0), W - 1), min(max(y, 0), H - 1)
            w, h = max(min(w, W - x), 1), max(min(h, H - y), 1)
            criteria = (
                cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT,
                self.params.max_iterations,
                self.params.epsilon,
            )
            rbox, window = cv2.CamShift(bp, (x, y, w, h), criteria)
            x, y, w, h = (int(v) for v in window)
            inside = labels[y : y + h, x : x + w]
            if w * h > 0 and np.count_nonzero(inside) >= self.params.min_pixels:
                seed = [int(k) for k in np.unique(inside) if k != 0]
                status = TrackStatus.TRACKED
                box = ((float(rbox[0][0]), float(rbox[0][1])), (float(rbox[1][0]), float(rbox[1][1])), float(rbox[2]))
        if not seed:
            ok = [k for k in range(1, n) if stats[k, cv2.CC_STAT_AREA] >= self.params.min_pixels]
            if not ok:
                self.window = None
                return Track(TrackStatus.LOST, None, None, np.zeros_like(target), 0)
            if predicted is not None:
                seed = [min(ok, key=lambda k: float(np.hypot(*(centroids[k] - np.asarray(predicted)))))]
            else:
                seed = [max(ok, key=lambda k: int(stats[k, cv2.CC_STAT_AREA]))]
        members = self._complete(seed, cast(NDArray[np.int32], stats))  # int32 statistics; MatLike in the stubs
        is_member = np.zeros(n, dtype=bool)
        is_member[members] = True
        mask = is_member[labels]
        x0 = int(min(stats[k, cv2.CC_STAT_LEFT] for k in members))
        y0 = int(min(stats[k, cv2.CC_STAT_TOP] for k in members))
        x1 = int(max(stats[k, cv2.CC_STAT_LEFT] + stats[k, cv2.CC_STAT_WIDTH] for k in members))
        y1 = int(max(stats[k, cv2.CC_STAT_TOP] + stats[k, cv2.CC_STAT_HEIGHT] for k in members))
        self.window = (x0, y0, x1 - x0, y1 - y0)
        return Track(status, self.window, box, mask, int(np.count_nonzero(mask)))
