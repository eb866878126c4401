"""Trap scenes end to end through the footstep planner: the global lattice search rescues a U-shaped trap the
local NLP alone cannot leave, and an enclosed goal is answered ``infeasible`` with the search's proof, by the
library and by ``stepopt plan`` (exit 1)."""

from __future__ import annotations

import json
import math
from dataclasses import replace
from pathlib import Path

import pytest

from services import cli
from stepopt.bench.traps import make_trap
from stepopt.config import ConfigError
from stepopt.errors import InfeasibleError
from stepopt.planner import FootstepPlanner, PlannerConfig
from stepopt.planner.plan import Plan
from stepopt.scene import Scene, StanceGoal, load_scene

ROOT = Path(__file__).resolve().parents[1]
CONFIG = PlannerConfig(cold_timeout_ms=10000.0)  # a generous budget: what is tested is the homotopy, not the time


def goal_reached(plan: Plan, scene: Scene, config: PlannerConfig = CONFIG) -> bool:
    """Within the planner's promise: 1 cm and 0.02 rad of the stance goal."""
    assert isinstance(scene.goal, StanceGoal)
    return plan.goal_error_xy <= config.goal_tolerance_xy and plan.goal_error_theta <= config.goal_tolerance_theta


@pytest.fixture(scope="module")
def u_trap() -> Scene:
    """A U-shaped wall of holes opening away from the start, in which the stance-path seed's NLP stays stuck
    (seed 42: the NLP-only planner ends 1.07 m short after 40 steps). Seeds 15 and 57, used before, the NLP
    alone now plans: the laid seed ends at the goal heading it is given, and the ascent skips counts."""
    return make_trap("u_wall", 42).parsed()


def test_the_global_search_gets_a_u_trap_the_local_nlp_cannot(u_trap: Scene) -> None:
    plan = FootstepPlanner(CONFIG).plan(u_trap)
    assert plan.stats.verified and goal_reached(plan, u_trap)
    with pytest.raises(InfeasibleError, match="not reachable"):
        FootstepPlanner(replace(CONFIG, global_search=False)).plan(u_trap)


def test_the_global_search_runs_with_the_configured_inflation(u_trap: Scene) -> None:
    """``global_epsilon`` reaches the search the planner runs; a value below 1 is refused naming it."""
    planner = FootstepPlanner(replace(CONFIG, global_epsilon=3.0))
    planner.plan(u_trap)
    assert planner._global.last is not None  # the search ran (the stance-path seeds fail here)
    assert planner._global.search.params.epsilon == 3.0
    with pytest.raises(ConfigError, match="global_epsilon"):
        PlannerConfig.from_dict({"global_epsilon": 0.5})


def test_an_enclosed_goal_is_infeasible_with_the_search_s_proof() -> None:
    scene = load_scene(ROOT / "models/scenes/trap_enclosed_000.json")
    with pytest.raises(InfeasibleError, match="no footstep sequence reaches it"):
        FootstepPlanner(CONFIG).plan(scene)


def test_stepopt_plan_answers_an_enclosed_goal_with_exit_1(capsys: pytest.CaptureFixture[str]) -> None:
    code = cli.main(["plan", str(ROOT / "models/scenes/trap_enclosed_000.json")])
    err = json.loads(capsys.readouterr().err.strip().splitlines()[-1])["error"]
    assert code == 1 and err["code"] == "infeasible"
    assert "no footstep sequence reaches it" in err["message"], err["message"]


@pytest.mark.parametrize("name", ["trap_gap_wall_000", "trap_zigzag_000", "trap_bar_holes_000", "trap_u_wall_000"])
def test_each_repository_trap_is_planned_and_verified(name: str) -> None:
    scene = load_scene(ROOT / f"models/scenes/{name}.json")
    plan = FootstepPlanner(CONFIG).plan(scene)
    assert plan.stats.verified and goal_reached(plan, scene)
    assert all(math.isfinite(f.x) for f in plan.footsteps)


def test_a_search_plan_longer_than_the_nlp_holds_is_re_laid() -> None:
    """trap_u_wall_008: the stance-path seeds fail and the greedy lattice plan has 42 steps, more than the
    largest capacity (40): its path is re-laid with 40 steps and solved, instead of refusing the scene."""
    scene = make_trap("u_wall", 8).parsed()
    planner = FootstepPlanner(CONFIG)
    runs = planner.global_seeder.runs
    plan = planner.plan(scene)
    assert planner.global_seeder.runs == runs + 1
    assert planner.global_seeder.last is not None and len(planner.global_seeder.last.footsteps) > 40
    assert plan.stats.verified and goal_reached(plan, scene)
    assert len(plan.footsteps) <= 40


def test_prepare_builds_the_search_tables_once_per_process() -> None:
    """``prepare()`` builds the global search's lattice and tables (not the first plan that needs them),
    and every planner of the process shares them."""
    config = replace(CONFIG, global_epsilon=2.75)  # a search no other test made
    planner = FootstepPlanner(config)
    search = planner.global_seeder.search
    assert not search._tables
    planner.prepare()
    assert len(search._tables) == 2  # without and with bars
    assert FootstepPlanner(config).global_seeder.search is search
