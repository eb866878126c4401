"""User terms (tests/user_terms.py, written outside the library as docs/terms.md shows): planned,
verified, warm-started, and a plan that breaks them fails their exact check."""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from stepopt.geometry.se2 import midpose
from stepopt.planner import FootstepPlanner, PlannerConfig, default_terms
from stepopt.planner.plan import Plan
from stepopt.scene import Scene, load_scene
from tests.user_terms import Corridor, FacePoint

ROOT = Path(__file__).resolve().parents[1]
CONFIG = PlannerConfig(compile="sync")


@pytest.fixture(scope="module")
def straight() -> Scene:
    return load_scene(ROOT / "models/scenes/suite_straight.json")


def final_heading_off(plan: Plan, scene: Scene, point: np.ndarray) -> float:
    feet = {"left": scene.left, "right": scene.right} | {f.side: f.pose for f in plan.footsteps}
    m = midpose(feet["left"], feet["right"])
    a = math.atan2(point[1] - m[1], point[0] - m[0]) - m[2]
    return abs(math.atan2(math.sin(a), math.cos(a)))


# Facing a point replaces the goal's heading: its weight is zero and its tolerance opened.
FACING = dataclasses.replace(
    CONFIG, goal_tolerance_theta=math.pi, weights=dataclasses.replace(CONFIG.weights, goal_theta=0.0)
)


def test_the_final_stance_faces_the_point(straight: Scene) -> None:
    g = straight.goal.pose  # type: ignore[union-attr]
    point = np.array([g[0] + 0.5, g[1] + 1.0])  # ahead and to the left of the goal
    term = FacePoint(point, max_angle=0.3)
    plain = FootstepPlanner(FACING).plan(straight)
    assert final_heading_off(plain, straight, point) > 0.8
    planner = FootstepPlanner(FACING, terms=default_terms(FACING) + [term])
    plan = planner.plan(straight)
    assert plan.stats.verified
    assert final_heading_off(plan, straight, point) <= 0.3 + 1e-6
    # the plain plan breaks the term: its exact check says so
    f = planner.warm_start.formulation  # type: ignore[union-attr]
    assert term.verify(f, list(plain.footsteps))
    assert not term.verify(f, list(plan.footsteps))


def test_moving_the_point_replans_warm_without_a_build(straight: Scene) -> None:
    g = straight.goal.pose  # type: ignore[union-attr]
    term = FacePoint(np.array([g[0] + 1.0, g[1] + 1.0]), max_angle=0.3)
    planner = FootstepPlanner(FACING, terms=default_terms(FACING) + [term])
    planner.plan(straight)
    term.point = np.array([g[0] + 1.0, g[1] + 0.5])
    plan = planner.plan(straight)
    assert plan.stats.warm and plan.stats.verified and plan.stats.built == 0
    assert final_heading_off(plan, straight, term.point) <= 0.3 + 1e-6


def test_footsteps_stay_inside_the_corridor() -> None:
    """A hole on the way: the plain plan swings wide left of it; a walkway whose left edge rises from the
    start line keeps the plan close to the straight line until the hole."""
    scene = load_scene(ROOT / "models/scenes/suite_hole_on_path.json")
    term = Corridor(np.array([[-0.3, -0.8], [2.4, -0.8], [2.4, 0.8], [1.3, 0.8], [-0.3, 0.0]]))
    plain = FootstepPlanner(CONFIG).plan(scene)
    planner = FootstepPlanner(CONFIG, terms=default_terms(CONFIG) + [term])
    plan = planner.plan(scene)
    assert plan.stats.verified
    f = planner.warm_start.formulation  # type: ignore[union-attr]
    assert not term.verify(f, list(plan.footsteps))
    assert term.verify(f, list(plain.footsteps)), "the plain plan leaves this corridor"


def test_a_corridor_that_excludes_the_goal_is_infeasible(straight: Scene) -> None:
    from stepopt.errors import InfeasibleError, PlanningTimeout

    term = Corridor(np.array([[-0.3, -0.3], [0.5, -0.3], [0.5, 0.3], [-0.3, 0.3]]))
    planner = FootstepPlanner(dataclasses.replace(CONFIG, cold_timeout_ms=500), terms=default_terms(CONFIG) + [term])
    with pytest.raises((InfeasibleError, PlanningTimeout)):
        planner.plan(straight)
