"""Seed: the initial sequence of one solve (the second stage of the pipeline).

- :func:`cold_seed`: footsteps laid along a collision-free stance path (the prior
  motion plan: the optimisation is local, so the seed decides which way round the
  obstacles the plan goes), committed steps first, pushed off the bars they cross;
- :func:`warm_seed`: the previous solution, the committed steps put in, optionally
  stretched by the goal's displacement (elastic band), and the steps beside a crossed bar
  pinned where the bar now is (Algorithm 1).
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.crossing import Anchor, assign_sides, pin_targets
from stepopt.footsteps.initial import StanceTrajectory, elastic_band, lay_footsteps, trajectory
from stepopt.footsteps.path import stance_path
from stepopt.geometry.obstacles import Bar
from stepopt.planner.config import PlannerConfig
from stepopt.planner.formulate import Request, unwrap_goal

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
    poses = np.vstack([req.committed_poses, laid.reshape(-1, 3)])
    sides, strides, poses = assign_sides(req.crossed, poses, req.k, 0.5 * req.scene.foot.length,
                                         config.margins.bar + BAR_CLEARANCE)
    return Seed(poses, prior.goal, tuple(sides), tuple(strides))


def warm_seed(req: Request, config: PlannerConfig, poses: NDArray[np.float64], final_pose: NDArray[np.float64],
              bar_sides: Sequence[NDArray[np.float64]], strides: Sequence[int],
              anchors: Sequence[Anchor]) -> tuple[Seed, NDArray[np.float64]]:
    """The previous solution as the seed of a replan.

    Args:
        req: The request.
        config: Planner parameters (``deform_warm_start``: elastic band).
        poses: The previous plan's poses (n×3), committed steps first.
        final_pose: Its final stance ``(x, y, θ)`` (the goal heading is unwrapped near it).
        bar_sides: Its bar sides, one array per crossed bar.
        strides: Its stride steps.
        anchors: Algorithm 1's anchors of the crossed bars.

    Returns:
        The seed and the initial point ``(q, p)`` (6n) of the active steps.
    """
    P = np.array(poses, dtype=float).reshape(-1, 3)
    k = req.k
    if k:
        P[:k] = req.committed_poses
    goal = unwrap_goal(req.goal, float(final_pose[2]))
    pins: dict[int, NDArray[np.float64]] = {}
    for a in anchors:
        bar = req.scene.obstacles[a.obstacle]
        if isinstance(bar, Bar):
            pins.update(pin_targets(a, bar, k))
    if config.deform_warm_start:
        x = elastic_band(P, k, req.support, goal[:2] - final_pose[:2], float(goal[2] - final_pose[2]))
    else:
        x = np.concatenate([relative_parameters(req.support, P), P.reshape(-1)])
    n = len(P)
    poses_now = x[3 * n:].reshape(n, 3)
    for i, target in pins.items():
        poses_now[i] = target
    x = np.concatenate([relative_parameters(req.support, poses_now), poses_now.reshape(-1)])
    return Seed(poses_now, goal, tuple(bar_sides), tuple(strides), pins), x
