"""A collision-free path for the stance centre, the prior motion plan of the local optimizer.

The footstep NLP is local (the paper's conclusion): started on a straight line
through a hole it may get stuck. We first find a shortest path for the stance
centre on a grid, with obstacles inflated by about half a stance width, using
SciPy's Dijkstra (:func:`scipy.sparse.csgraph.dijkstra`), then shorten it by
line-of-sight. The footsteps are later laid along this path.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import shapely
from numpy.typing import NDArray
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import dijkstra
from shapely.geometry import LineString, Point
from shapely.geometry.base import BaseGeometry

from stepopt.geometry.obstacles import Obstacle


@dataclass(frozen=True)
class PathParams:
    """Grid search parameters.

    Attributes:
        resolution: Grid cell size [m].
        padding: Extra room around the start and goal bounding box [m].
        inflation: Obstacle inflation tried first, then halved once [m].
        max_cells: Refuse grids larger than this (the region would be too big).
    """

    resolution: float = 0.05
    padding: float = 1.5
    inflation: float = 0.22
    max_cells: int = 250_000


def inflated_region(obstacles: list[Obstacle], inflation: float) -> BaseGeometry | None:
    """Union of the obstacles' ground regions grown by ``inflation`` [m] (None if no obstacle)."""
    if not obstacles:
        return None
    shapes = [o.ground_shape().buffer(o.ground_radius + inflation, quad_segs=8) for o in obstacles]
    return shapely.union_all(shapes)


def stance_path(
    start: NDArray[np.float64],
    goal: NDArray[np.float64],
    obstacles: list[Obstacle],
    params: PathParams = PathParams(),
) -> NDArray[np.float64]:
    """Polyline (K×2) from ``start`` to ``goal`` [m] for the stance centre, avoiding ``obstacles``.

    Returns the straight segment when it is free or when no grid path exists
    (the optimizer then does what it can).
    """
    start, goal = np.asarray(start[:2], float), np.asarray(goal[:2], float)
    straight = np.array([start, goal])
    for inflation in (params.inflation, 0.5 * params.inflation):
        region = inflated_region(obstacles, inflation)
        if region is None or not region.intersects(LineString(straight)):
            return straight
        path = _grid_path(start, goal, region, params)
        if path is not None:
            return path
    return straight


def _grid_path(
    start: np.ndarray, goal: np.ndarray, region: BaseGeometry, params: PathParams
) -> NDArray[np.float64] | None:
    r = params.resolution
    lo = np.minimum(start, goal) - params.padding
    hi = np.maximum(start, goal) + params.padding
    nx, ny = np.ceil((hi - lo) / r).astype(int) + 1
    if nx * ny > params.max_cells:
        return None
    xs, ys = lo[0] + r * np.arange(nx), lo[1] + r * np.arange(ny)
    gx, gy = np.meshgrid(xs, ys, indexing="ij")
    blocked = shapely.contains_xy(region, gx.ravel(), gy.ravel()).reshape(nx, ny)
    idx = np.arange(nx * ny).reshape(nx, ny)
    si = tuple(np.clip(np.round((start - lo) / r).astype(int), 0, [nx - 1, ny - 1]))
    gi = tuple(np.clip(np.round((goal - lo) / r).astype(int), 0, [nx - 1, ny - 1]))
    blocked[si] = blocked[gi] = False  # start or goal may sit in the inflated zone
    rows, cols, w = [], [], []
    for dx, dy in ((1, 0), (0, 1), (1, 1), (1, -1)):
        a = idx[max(0, -dx) : nx - max(0, dx), max(0, -dy) : ny - max(0, dy)]
        b = idx[max(0, dx) : nx - max(0, -dx) or None, max(0, dy) : ny - max(0, -dy) or None]
        free = ~blocked.ravel()[a.ravel()] & ~blocked.ravel()[b.ravel()]
        rows.append(a.ravel()[free])
        cols.append(b.ravel()[free])
        w.append(np.full(free.sum(), r * np.hypot(dx, dy)))
    rows_a, cols_a, w_a = np.concatenate(rows), np.concatenate(cols), np.concatenate(w)
    graph = coo_matrix((w_a, (rows_a, cols_a)), shape=(nx * ny, nx * ny)).tocsr()
    dist, pred = dijkstra(graph, directed=False, indices=idx[si], return_predecessors=True)
    if not np.isfinite(dist[idx[gi]]):
        return None
    cells = [idx[gi]]
    while cells[-1] != idx[si]:
        cells.append(pred[cells[-1]])
    cells.reverse()
    pts = np.column_stack([xs[np.array(cells) // ny], ys[np.array(cells) % ny]])
    pts[0], pts[-1] = start, goal
    # Start or goal may lie in the inflated zone: do not let that zone block the shortcuts.
    free_ends = Point(start).buffer(params.inflation + 0.15).union(Point(goal).buffer(params.inflation + 0.15))
    return _shortcut(pts, region.difference(free_ends))


def _shortcut(pts: np.ndarray, region: BaseGeometry) -> np.ndarray:
    """Greedy line-of-sight simplification of a grid path."""
    out = [pts[0]]
    i = 0
    while i < len(pts) - 1:
        j = len(pts) - 1
        while j > i + 1 and LineString([pts[i], pts[j]]).intersects(region):
            j -= 1
        out.append(pts[j])
        i = j
    return np.array(out)
