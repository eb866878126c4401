"""Whole-walk trajectories as arrays, for plots, tests and offline analysis."""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from stepopt.footsteps.step import Footstep
from stepopt.walking.gait import GaitParams, SwingArc
from stepopt.walking.generator import PatternGenerator, WalkingSample
from stepopt.walking.schedule import SupportPhase
from stepopt.walking.stance import Stance

PHASE_CODES: dict[SupportPhase, int] = {SupportPhase.DOUBLE: 0, SupportPhase.LEFT: 1, SupportPhase.RIGHT: 2}
"""Integer code of each support phase in :attr:`WalkTrajectory.phase`."""


@dataclass(frozen=True)
class WalkTrajectory:
    """Sampled walk, K samples at ``dt``.

    Attributes:
        t: Times (K,) [s].
        com, com_vel, com_acc: CoM (K, 3) [m, m/s, m/s^2].
        zmp_ref, zmp: Reference and cart-table ZMP (K, 2) [m].
        left, right: Sole poses (K, 4) ``(x, y, z, yaw)`` [m, rad].
        left_vel, right_vel: Sole velocities (K, 4) ``(ẋ, ẏ, ż, θ̇)`` [m/s, rad/s].
        phase: Support phase codes (K,), see :data:`PHASE_CODES`.
        step_index: Latest started step (K,), -1 before the first lift-off.
        start: Start stance.
        footsteps: Steps of the final plan (committed ones included).
        lift_off: Lift-off times of those steps [s].
    """

    t: np.ndarray
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    zmp_ref: np.ndarray
    zmp: np.ndarray
    left: np.ndarray
    right: np.ndarray
    left_vel: np.ndarray
    right_vel: np.ndarray
    phase: np.ndarray
    step_index: np.ndarray
    start: Stance
    footsteps: tuple[Footstep, ...]
    lift_off: np.ndarray

    @classmethod
    def from_samples(cls, samples: Sequence[WalkingSample], pg: PatternGenerator) -> WalkTrajectory:
        """Stack samples recorded from ``pg`` (its current plan names the footsteps)."""
        return cls(
            t=np.array([s.t for s in samples]),
            com=np.array([s.com for s in samples]),
            com_vel=np.array([s.com_vel for s in samples]),
            com_acc=np.array([s.com_acc for s in samples]),
            zmp_ref=np.array([s.zmp_ref for s in samples]),
            zmp=np.array([s.zmp for s in samples]),
            left=np.array([s.left.as_array() for s in samples]),
            right=np.array([s.right.as_array() for s in samples]),
            left_vel=np.array([s.left.velocity_array() for s in samples]),
            right_vel=np.array([s.right.velocity_array() for s in samples]),
            phase=np.array([PHASE_CODES[s.phase] for s in samples]),
            step_index=np.array([s.step_index for s in samples]),
            start=pg.schedule.start,
            footsteps=pg.footsteps,
            lift_off=pg.schedule.lift_off.copy(),
        )


def run(pg: PatternGenerator, until: float | None = None) -> list[WalkingSample]:
    """Step ``pg`` until ``until`` [s] (default: until it is finished); return the samples.

    The first sample is the current state before any step.
    """
    samples = [pg.sample()]
    while (pg.t < until - 1e-9) if until is not None else not pg.finished:
        samples.append(pg.step())
    return samples


def generate_walk(
    start: Stance | Mapping,
    footsteps: Iterable[Footstep | Mapping] | Mapping,
    params: GaitParams = GaitParams(),
    arcs: Sequence[SwingArc | None] | None = None,
) -> WalkTrajectory:
    """Whole trajectory of a walk from ``start`` through ``footsteps`` until the CoM has settled.

    Runs :class:`PatternGenerator` from t = 0 to ``end_time + preview_horizon``; ``arcs`` are the
    steps' swing-arc overrides (``None``: the gait's default arc).
    """
    pg = PatternGenerator(start, footsteps, params, arcs)
    return WalkTrajectory.from_samples(run(pg), pg)
