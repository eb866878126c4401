"""Exact verification of a footstep plan (rectangles and shapes, not the NLP's smooth bounds).

A plan passes when:

1. sides alternate, starting with the foot that is not the start support;
2. every step ``q_i = p_{i-1}⁻¹ ⊕ p_i`` lies in its box bounds and, when coupled, satisfies
   the coupled reach (tolerance 1e-6);
3. footprints on the ground together (consecutive ones; every pair with
   ``self_collision = "all"``) are at least ``margins.feet`` apart;
4. every footprint is at least its margin away from every obstacle's exact ground region.

Whether the goal is reached is reported separately (:func:`goal_error`).
"""

from __future__ import annotations

from collections.abc import Set as AbstractSet
from dataclasses import dataclass, field

import numpy as np
import shapely
from numpy.typing import NDArray

from stepopt.footsteps.bounds import StepBounds
from stepopt.footsteps.step import Footstep, other_side
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.se2 import wrap_angle
from stepopt.planner.config import PlannerConfig
from stepopt.scene import Scene

TOL = 1e-6


@dataclass
class Verification:
    """Result of :func:`verify_plan`: ``ok`` and the list of violations (human-readable)."""

    ok: bool
    violations: list[str] = field(default_factory=list)
    min_feet_distance: float = float("inf")
    min_obstacle_distance: float = float("inf")


def goal_error(footsteps: list[Footstep], scene: Scene) -> tuple[float, float]:
    """Distance [m] and heading error [rad] of the final stance to a stance goal.

    The final stance is the midpoint of the last two footprints and their mean heading
    (with the start feet standing in when fewer than two steps are planned).
    """
    feet = [scene.left, scene.right] + [f.pose for f in footsteps]
    a, b = feet[-1], feet[-2]
    mid = 0.5 * (a[:2] + b[:2])
    th = b[2] + 0.5 * wrap_angle(a[2] - b[2])
    g = scene.goal.pose  # type: ignore[union-attr]
    return float(np.linalg.norm(mid - g[:2])), abs(wrap_angle(th - g[2]))


def verify_plan(
    footsteps: list[Footstep], scene: Scene, config: PlannerConfig, crossing_steps: AbstractSet[int] = frozenset()
) -> Verification:
    """Check a plan against the exact geometry; see the module docstring for the rules.

    Args:
        crossing_steps: Indices of steps allowed the longer crossing bound ``dx_max_crossing``.
    """
    bounds: StepBounds = config.bounds
    foot: FootSize = scene.foot
    v: list[str] = []
    if not footsteps:
        return Verification(True)
    first = footsteps[0].side
    support = scene.start_pose(other_side(first))
    poses = [support] + [f.pose for f in footsteps]
    side = first
    for i, f in enumerate(footsteps):
        if f.side != side:
            v.append(f"step {i}: side {f.side}, expected {side} (feet alternate)")
        side = other_side(side)
    G = np.array(poses)
    c, s = np.cos(G[:-1, 2]), np.sin(G[:-1, 2])
    d = G[1:, :2] - G[:-1, :2]
    Q = np.column_stack(
        [
            c * d[:, 0] + s * d[:, 1],
            -s * d[:, 0] + c * d[:, 1],
            np.arctan2(np.sin(G[1:, 2] - G[:-1, 2]), np.cos(G[1:, 2] - G[:-1, 2])),
        ]
    )
    boxes = {(sd, cr): bounds.box(sd, crossing=cr) for sd in ("left", "right") for cr in (False, True)}
    LO = np.array([boxes[(f.side, i in crossing_steps)][0] for i, f in enumerate(footsteps)])
    HI = np.array([boxes[(f.side, i in crossing_steps)][1] for i, f in enumerate(footsteps)])
    for n in np.nonzero(np.any((Q < LO - TOL) | (Q > HI + TOL), axis=1))[0]:
        v.append(
            f"step {n}: relative step {np.round(Q[n], 4).tolist()} outside bounds "
            f"[{np.round(LO[n], 3).tolist()}, {np.round(HI[n], 3).tolist()}]"
        )
    if bounds.coupled:
        for i, f in enumerate(footsteps):
            c = bounds.coupling(f.side, Q[i], crossing=i in crossing_steps)
            if c > 1.0 + TOL:
                v.append(
                    f"step {i}: relative step {np.round(Q[i], 4).tolist()} is too long and too wide "
                    f"at once (coupled reach {c:.3f} > 1)"
                )
            t = bounds.turn_coupling_value(Q[i], crossing=i in crossing_steps)
            if t > bounds.turn_coupling + TOL:
                v.append(
                    f"step {i}: relative step {np.round(Q[i], 4).tolist()} turns too much for its "
                    f"length ({t:.3f} > {bounds.turn_coupling})"
                )
    ground = G
    polys = footprint_polygons(ground, foot)
    if config.self_collision == "all":
        ii, jj = np.triu_indices(len(ground), 1)
    else:
        ii = np.arange(len(ground) - 1)
        jj = ii + 1
    dfeet = shapely.distance(polys[ii], polys[jj])
    dmin = float(dfeet.min())
    for m, n, d in zip(ii, jj, dfeet):
        if d < config.margins.feet - TOL:
            v.append(f"footprints {m - 1} and {n - 1} are {d:.4f} m apart (< {config.margins.feet} m)")
    dobs, bad = obstacle_clearance(polys[1:], scene, config)
    v.extend(bad)
    return Verification(not v, v, dmin, float(dobs.min()) if dobs.size else float("inf"))


def obstacle_margins(scene: Scene, config: PlannerConfig) -> NDArray[np.float64]:
    """The clearance [m] every footprint keeps from each of the scene's obstacles (bars: ``margins.bar``)."""
    return np.array([config.margins.bar if isinstance(o, Bar) else config.margins.obstacle for o in scene.obstacles])


def obstacle_clearance(
    polys: NDArray[np.object_], scene: Scene, config: PlannerConfig
) -> tuple[NDArray[np.float64], list[str]]:
    """Exact distances (steps × obstacles) [m] of footprints (shapely polygons, step ``i`` at ``polys[i]``) to
    the scene's obstacles, and the violations of their margins (rule 4)."""
    if not scene.obstacles or not len(polys):
        return np.zeros((len(polys), len(scene.obstacles))), []
    cores = np.array([o.ground_shape() for o in scene.obstacles], dtype=object)
    radii = np.array([o.ground_radius for o in scene.obstacles])
    margins = obstacle_margins(scene, config)
    dobs = shapely.distance(polys[:, None], cores[None, :]) - radii[None, :]
    bad = [
        f"step {i} is {dobs[i, k]:.4f} m from obstacles[{k}] ({scene.obstacles[k].kind}; margin {margins[k]} m)"
        for i, k in zip(*np.nonzero(dobs < margins[None, :] - TOL))
    ]
    return dobs, bad


def committed_clearance(committed: list[Footstep], scene: Scene, config: PlannerConfig) -> list[str]:
    """Violations of the obstacle margins by committed steps (rule 4): a step being executed cannot be
    moved, so no plan that keeps it passes the exact check; the planner says so at once."""
    if not committed or not scene.obstacles:
        return []
    polys = footprint_polygons(np.array([c.pose for c in committed]), scene.foot)
    return [f"committed {b}" for b in obstacle_clearance(polys, scene, config)[1]]
