"""Statistical outlier removal of a point cloud (PCL's ``StatisticalOutlierRemoval``, with SciPy's cKDTree).

For each point, ``m_i`` is its mean distance to its ``k`` nearest neighbours. A
point is an inlier when ``m_i <= mean(m) + std_mul · std(m)`` over the cloud.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.spatial import cKDTree

from stepopt.perception.errors import PerceptionError


@dataclass(frozen=True)
class OutlierParams:
    """Settings of the statistical outlier removal.

    Attributes:
        k: Neighbours per point (PCL's ``setMeanK``).
        std_mul: Threshold in standard deviations (PCL's ``setStddevMulThresh``).
        max_points: Clouds larger than this are subsampled (every n-th point) before filtering.
    """

    k: int = 16
    std_mul: float = 2.0
    max_points: int = 4000

    def __post_init__(self) -> None:
        if self.k < 1 or self.std_mul <= 0.0 or self.max_points < 2:
            raise PerceptionError(f"outlier filter parameters {self} must be positive (max_points >= 2)")


def subsample(P: NDArray[np.float64], max_points: int) -> NDArray[np.intp]:
    """Indices of every ``ceil(N / max_points)``-th point (all of them when ``N <= max_points``)."""
    step = max(int(np.ceil(len(P) / max_points)), 1)
    return np.arange(0, len(P), step)


def statistical_inliers(P: NDArray[np.float64], params: OutlierParams = OutlierParams()) -> NDArray[np.bool_]:
    """Inlier mask ``(N,)`` of the points ``P`` ``(N, 3)`` [m] (module docstring).

    A cloud of at most ``k`` points is returned whole (there is no neighbourhood statistic to compare).
    """
    P = np.asarray(P, dtype=float)
    if P.ndim != 2 or P.shape[1] != 3:
        raise PerceptionError(f"outlier filter needs an (N, 3) point array, got {P.shape}")
    n = len(P)
    if n <= params.k:
        return np.ones(n, dtype=bool)
    d, _ = cKDTree(P).query(P, k=params.k + 1)
    m = d[:, 1:].mean(axis=1)
    return m <= m.mean() + params.std_mul * m.std()
