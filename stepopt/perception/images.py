"""A stereo frame: the two rectified colour images of one instant."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.perception.errors import PerceptionError


@dataclass(frozen=True)
class StereoImages:
    """Left and right RGB images (``(H, W, 3)`` uint8, rectified) taken at ``stamp`` [s].

    Raises:
        PerceptionError: an image is not ``(H, W, 3)`` uint8, or the two differ in size.
    """

    left: NDArray[np.uint8]
    right: NDArray[np.uint8]
    stamp: float = 0.0

    def __post_init__(self) -> None:
        for name in ("left", "right"):
            im = getattr(self, name)
            if not isinstance(im, np.ndarray) or im.ndim != 3 or im.shape[2] != 3 or im.dtype != np.uint8:
                shape = getattr(im, "shape", None)
                dtype = getattr(im, "dtype", type(im).__name__)
                raise PerceptionError(f"stereo {name} image must be an (H, W, 3) uint8 RGB array, got {shape} {dtype}")
            if im.shape[0] < 1 or im.shape[1] < 1:
                raise PerceptionError(f"stereo {name} image is empty ({im.shape[1]}x{im.shape[0]} px)")
        if self.left.shape != self.right.shape:
            raise PerceptionError(
                f"stereo images differ in size: left {self.left.shape[:2]}, right {self.right.shape[:2]}"
            )

    @property
    def size(self) -> tuple[int, int]:
        """``(width, height)`` [px]."""
        return self.left.shape[1], self.left.shape[0]
