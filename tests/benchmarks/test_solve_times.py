"""Solve times of the footstep planner (pytest-benchmark), at a small size for CI.

Timings are reported (median, max over the rounds; pytest-benchmark records the machine), not
asserted as absolute limits. What is asserted is what a user relies on: every plan is verified,
replans are warm, and in the same run a warm replan is faster than the cold plan.
Full protocol: ``stepopt bench table1`` (docs/benchmarks.md).
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stepopt.planner import FootstepPlanner
from stepopt.planner.plan import Plan
from stepopt.scene import Scene, StanceGoal, load_scene

ROOT = Path(__file__).resolve().parents[2]
ROUNDS = 20


@pytest.fixture(scope="module")
def scene() -> Scene:
    """The example scene: a 2 m walk with a turn and three holes."""
    return load_scene(ROOT / "models/scenes/example.json")


def test_cold_plan(benchmark, scene: Scene) -> None:
    """Cold plan (stance path, step-count search, solves, verification); NLPs already built."""
    planner = FootstepPlanner()
    planner.plan(scene)  # build the NLPs of the sizes the search visits

    def cold() -> Plan:
        planner.reset()
        return planner.plan(scene)

    plans: list[Plan] = []
    benchmark.pedantic(lambda: plans.append(cold()), rounds=ROUNDS, iterations=1)
    assert all(p.stats.verified and not p.stats.warm for p in plans)
    benchmark.extra_info["total_ms_median"] = float(np.median([p.stats.total_ms for p in plans]))


def test_warm_replan(benchmark, scene: Scene) -> None:
    """Warm replan after the goal moves by 5 cm in a new direction each round; in the same run, faster than a
    cold plan of the same scene on the same (prepared) planner."""
    planner = FootstepPlanner()
    planner.plan(scene)
    cold = []
    for _ in range(5):  # the reference, measured here: this test stands alone
        planner.reset()
        cold.append(planner.plan(scene).stats.total_ms)
    rng = np.random.default_rng(1)
    g0 = scene.goal.pose  # type: ignore[union-attr]
    goals = [
        scene.with_goal(StanceGoal(g0[0] + 0.05 * math.cos(a), g0[1] + 0.05 * math.sin(a), g0[2]))
        for a in rng.uniform(-math.pi, math.pi, ROUNDS + 1)
    ]
    planner.plan(goals[-1])  # compile/warm-up the warm path once
    it = iter(goals[:-1])
    plans: list[Plan] = []
    benchmark.pedantic(lambda: plans.append(planner.plan(next(it))), rounds=ROUNDS, iterations=1)
    assert all(p.stats.verified and p.stats.warm for p in plans)
    warm = [p.stats.total_ms for p in plans]
    benchmark.extra_info.update(
        {"total_ms_median": float(np.median(warm)), "iterations_max": max(p.stats.iterations for p in plans)}
    )
    benchmark.extra_info["cold_total_ms_median"] = float(np.median(cold))
    # a ratio in the same run, not an absolute limit: a warm replan is about a tenth of a cold plan here
    assert np.median(warm) < 0.5 * np.median(cold)
