"""Solve times of the whole-body planner (pytest-benchmark), small for CI.

Reported, not asserted as absolute limits. Asserted: every replan is warm and verified (URDF
collision shapes included), and in the same run a warm replan (the real-time SQP) takes fewer
iterations and less time than cold IPOPT on the same problem from the same point. Full protocol:
``stepopt bench wholebody`` (docs/wholebody.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np

from stepopt.planner.plan import Plan
from stepopt.scene import HandGoal, load_scene
from stepopt.wholebody import WholeBodyPlanner

ROOT = Path(__file__).resolve().parents[2]
ROUNDS = 10


def test_wholebody_warm_replan(benchmark) -> None:
    """The table grasp, the ball moved by 2 cm in a new direction each round, from the same plan."""
    scene = load_scene(ROOT / "models/scenes/grasp_table_front.json")
    planner = WholeBodyPlanner()
    planner.plan(scene)
    warm0 = planner.warm_start
    x, y, z = scene.goal.point  # type: ignore[union-attr]
    rng = np.random.default_rng(2)
    goals = [
        scene.with_goal(HandGoal((x + 0.02 * math.cos(a), y + 0.02 * math.sin(a), z), "right"))
        for a in rng.uniform(-math.pi, math.pi, ROUNDS)
    ]
    planner.plan(goals[0])  # build the warm solver once
    it = iter(goals)
    plans: list[Plan] = []
    cold_ms: list[float] = []
    cold_it: list[int] = []

    def replan() -> None:
        planner.warm_start = warm0
        plans.append(planner.plan(next(it)))

    benchmark.pedantic(replan, rounds=ROUNDS, iterations=1)
    assert all(p.stats.verified and p.stats.warm for p in plans)
    planner.warm_start = warm0
    for g in goals:
        planner.warm_start = warm0
        planner.plan(g)
        att = planner.last_attempt
        assert att is not None
        solver, _built = att.solvers.ipopt(att.body.reference)
        c = solver.solve(att.packed, att.x0)
        cold_ms.append(c.solve_ms)
        cold_it.append(c.iterations)
    solve = [p.stats.solve_ms for p in plans]
    benchmark.extra_info.update(
        {
            "solve_ms_median": float(np.median(solve)),
            "cold_solve_ms_median": float(np.median(cold_ms)),
            "iterations_max": max(p.stats.iterations for p in plans),
        }
    )
    assert max(p.stats.iterations for p in plans) < min(cold_it)
    assert np.median(solve) < np.median(cold_ms)  # a ratio in the same run, not an absolute limit
