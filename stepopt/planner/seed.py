"""Seed: the initial sequence of one solve (the second stage of the pipeline).

- :func:`cold_seed`: footsteps laid along a collision-free stance path (the prior
  motion plan: the optimisation is local, so the seed decides which way round the
  obstacles the plan goes), committed steps first, pushed off the bars they cross;
- :func:`warm_seed`: the previous solution, the committed steps put in, optionally
  stretched by the goal's displacement (elastic band), and the steps beside a crossed bar
  pinned where the bar now is (Algorithm 1) (:func:`pins_of`; :func:`blocked_pins`: those an obstacle
  now covers).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.crossing import Anchor, assign_sides, pin_targets
from stepopt.footsteps.initial import StanceTrajectory, elastic_band, lay_footsteps, relay_footsteps, trajectory
from stepopt.footsteps.path import stance_path
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.se2 import midpose
from stepopt.planner.config import PlannerConfig
from stepopt.planner.formulate import Request, unwrap_goal
from stepopt.planner.verify import TOL, obstacle_clearance, obstacle_margins

BAR_CLEARANCE = 0.02
"""[m] Extra room between a laid sole and a bar it must not touch (on top of the bar margin)."""


@dataclass(frozen=True)
class Seed:
    """The initial sequence of a solve.

    Attributes:
        poses: Poses (n×3) of the active steps [m, rad], committed first.
        goal: The goal stance, heading unwrapped near the plan's.
        bar_sides: Per crossed bar, the side ``±1`` of every step (n,).
        strides: Per crossed bar, the step that strides over it.
        pins: Steps pinned to a world pose (Algorithm 1).
        x: A full initial point ``(q, p)`` for the active steps (6n), or ``None`` (from ``poses``).
    """

    poses: NDArray[np.float64]
    goal: NDArray[np.float64]
    bar_sides: tuple[NDArray[np.float64], ...] = ()
    strides: tuple[int, ...] = ()
    pins: Mapping[int, NDArray[np.float64]] = field(default_factory=dict)

    @property
    def n(self) -> int:
        return len(self.poses)


@dataclass(frozen=True)
class StancePrior:
    """The stance path of a cold plan and its step estimate (computed once per request)."""

    trajectory: StanceTrajectory
    estimate: int
    goal: NDArray[np.float64]


def stance_prior(req: Request, config: PlannerConfig) -> StancePrior:
    """A collision-free stance path from the stance the committed steps leave to the goal."""
    goal = unwrap_goal(req.goal, float(req.stance[2]))
    path = stance_path(req.stance[:2], goal, [req.scene.obstacles[i] for i in req.kept])
    traj, n_est = trajectory(path, float(req.stance[2]), float(goal[2]), config.bounds)
    return StancePrior(traj, n_est, goal)


def cold_seed(req: Request, config: PlannerConfig, prior: StancePrior, n: int) -> Seed:
    """``n`` steps (committed ones included) laid along the prior, pushed off the crossed bars."""
    laid = lay_footsteps(prior.trajectory, n - req.k, req.next_side(), config.bounds.width_nominal)
    return _after_committed(req, config, prior.goal, laid)


def _after_committed(req: Request, config: PlannerConfig, goal: NDArray[np.float64], laid: NDArray[np.float64]) -> Seed:
    """The committed steps then the laid ones, pushed off the crossed bars (each step's side of them)."""
    poses = np.vstack([req.committed_poses, laid.reshape(-1, 3)])
    sides, strides, poses = assign_sides(
        req.crossed, poses, req.k, 0.5 * req.scene.foot.length, config.margins.bar + BAR_CLEARANCE
    )
    return Seed(poses, goal, tuple(sides), tuple(strides))


def relaid_seed(
    req: Request, config: PlannerConfig, goal: NDArray[np.float64], plan: NDArray[np.float64], n: int
) -> Seed:
    """``n`` steps (committed ones included) laid along the stances of a verified plan ``plan`` (its
    poses, m×3, committed first): the stance after step ``j`` is ``midpose(p_j, p_{j-1})``, from the
    stance the committed steps leave. A plan of more steps re-laid with fewer is a better seed than the
    prior path (it went round the obstacles the NLP's way); pushed off the crossed bars like
    :func:`cold_seed`, towards ``goal`` (heading unwrapped)."""
    P = np.asarray(plan, dtype=float)
    prev = np.vstack([req.support[None, :], P[:-1]])
    stances = [req.stance] + [midpose(P[j], prev[j]) for j in range(req.k, len(P))]
    laid = relay_footsteps(np.array(stances), n - req.k, req.next_side(), config.bounds.width_nominal)
    return _after_committed(req, config, goal, laid)


def warm_seed(
    req: Request,
    config: PlannerConfig,
    poses: NDArray[np.float64],
    final_pose: NDArray[np.float64],
    bar_sides: Sequence[NDArray[np.float64]],
    strides: Sequence[int],
    anchors: Sequence[Anchor],
    push: bool = False,
) -> tuple[Seed, NDArray[np.float64]]:
    """The previous solution as the seed of a replan.

    Args:
        req: The request.
        config: Planner parameters (``deform_warm_start``: elastic band).
        poses: The previous plan's poses (n×3), committed steps first.
        final_pose: Its final stance ``(x, y, θ)`` (the goal heading is unwrapped near it).
        bar_sides: Its bar sides, one array per crossed bar.
        strides: Its stride steps.
        anchors: Algorithm 1's anchors of the crossed bars.
        push: The obstacles changed: push the uncommitted footprints that now touch one out of it first
            (:func:`push_off_obstacles`).

    Returns:
        The seed and the initial point ``(q, p)`` (6n) of the active steps.
    """
    P = np.array(poses, dtype=float).reshape(-1, 3)
    k = req.k
    if push:
        P = push_off_obstacles(P, k, req, config.margins.obstacle + PUSH_CLEARANCE, config.margins.bar + PUSH_CLEARANCE)
    if k:
        P[:k] = req.committed_poses
    goal = unwrap_goal(req.goal, float(final_pose[2]))
    pins = pins_of(req, anchors)
    if config.deform_warm_start:
        x = elastic_band(P, k, req.support, goal[:2] - final_pose[:2], float(goal[2] - final_pose[2]))
    else:
        x = np.concatenate([relative_parameters(req.support, P), P.reshape(-1)])
    n = len(P)
    poses_now = x[3 * n :].reshape(n, 3)
    for i, target in pins.items():
        poses_now[i] = target
    x = np.concatenate([relative_parameters(req.support, poses_now), poses_now.reshape(-1)])
    return Seed(poses_now, goal, tuple(bar_sides), tuple(strides), pins), x


def pins_of(req: Request, anchors: Sequence[Anchor]) -> dict[int, NDArray[np.float64]]:
    """World targets of the steps Algorithm 1 pins beside the crossed bars, where the bars now are (the
    steps not started)."""
    pins: dict[int, NDArray[np.float64]] = {}
    for a in anchors:
        bar = req.scene.obstacles[a.obstacle]
        if isinstance(bar, Bar):
            pins.update(pin_targets(a, bar, req.k))
    return pins


def blocked_pins(pins: Mapping[int, NDArray[np.float64]], req: Request, config: PlannerConfig) -> list[int]:
    """The pinned steps whose target footprint breaks an obstacle margin (exact geometry): an obstacle
    appeared on, or moved onto, the spot beside the bar.

    A pinned pose is fixed in the NLP and its obstacle rows are constants, so a warm solve converges with
    the footprint in the obstacle and fails the exact check, with and without multipliers.
    """
    if not pins or not req.scene.obstacles:
        return []
    index = sorted(pins)
    polys = footprint_polygons(np.array([pins[i] for i in index]), req.scene.foot)
    dobs, _ = obstacle_clearance(polys, req.scene, config)
    short = dobs < obstacle_margins(req.scene, config)[None, :] - TOL
    return [i for i, row in zip(index, short, strict=True) if row.any()]


PUSH_CLEARANCE = 0.01
"""[m] Beyond the margin, how far a warm seed's footprint is pushed off an obstacle that moved onto it."""


def push_off_obstacles(
    poses: NDArray[np.float64], k: int, req: Request, margin: float, bar_margin: float, rounds: int = 2
) -> NDArray[np.float64]:
    """The footprints ``poses`` (n×3) with every uncommitted one (``i ≥ k``) that is closer than its margin to
    a kept obstacle moved straight away from it: along the direction from the obstacle's nearest core point
    to the sole centre (from the core's centroid when the centre is inside it), by the missing distance.

    A warm start after an obstacle moved, appeared or grew onto the plan then starts (nearly) feasible,
    which the SQP converges from in a few iterations instead of climbing out of the obstacle.
    """
    from shapely import Point, distance, shortest_line

    from stepopt.geometry.exact import footprint_polygons
    from stepopt.geometry.obstacles import Bar

    P = np.array(poses, dtype=float)
    obstacles = [req.scene.obstacles[i] for i in req.kept]
    if k >= len(P) or not obstacles:
        return P
    foot = req.scene.foot
    cores = [o.ground_shape() for o in obstacles]
    radii = np.array([o.ground_radius for o in obstacles])
    margins = np.array([bar_margin if isinstance(o, Bar) else margin for o in obstacles])
    for _ in range(rounds):
        soles = footprint_polygons(P[k:], foot)
        d = distance(soles[:, None], np.array(cores, dtype=object)[None, :]) - radii[None, :]
        short = margins[None, :] - d
        if not np.any(short > 0):
            break
        for i, j in zip(*np.nonzero(short > 0), strict=True):
            c = P[k + i, :2]
            line = shortest_line(cores[j], Point(c))
            a, b = np.asarray(line.coords[0]), np.asarray(line.coords[1])
            v = b - a
            if np.linalg.norm(v) < 1e-9:  # the centre is inside the core: away from its centroid
                v = c - np.asarray(cores[j].centroid.coords[0])
            norm = float(np.linalg.norm(v))
            if norm < 1e-9:
                continue
            P[k + i, :2] += (short[i, j] + 1e-3) * v / norm
    return P
