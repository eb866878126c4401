"""The footstep planner (stepopt.planner) on real scenes, real CasADi/IPOPT solves.

What a user of the planner relies on: every plan is verified and reaches the goal, a replan after a
small goal change is warm and cheaper than a cold solve of the same problem, steps already being
executed never move, and a bar across the way is stepped over by two steps that follow the bar
when it moves (the paper's Algorithm 1).
"""

from __future__ import annotations

import math
import threading
import time
from dataclasses import replace
from pathlib import Path

import jsonschema
import numpy as np
import pytest
from shapely.geometry import LineString, Polygon

from services.protocol.schemas import load_schema
from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.obstacles import Bar, CircleHole, PolygonHole
from stepopt.planner import FootstepPlanner, PlannerConfig, SolverCache
from stepopt.planner.attempt import initial_point
from stepopt.planner.plan import Plan
from stepopt.scene import HandGoal, Scene, StanceGoal, load_scene, parse_scene

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "models/scenes/example.json"
BAR_SCENE = ROOT / "models/scenes/suite_bar_across.json"


def sole(f: Footstep, length: float = 0.24, width: float = 0.14) -> Polygon:
    a, b = length / 2, width / 2
    c, s = math.cos(f.theta), math.sin(f.theta)
    return Polygon([(f.x + c * u - s * v, f.y + s * u + c * v) for u, v in ((a, b), (-a, b), (-a, -b), (a, -b))])


def final_stance(plan: Plan) -> np.ndarray:
    a, b = plan.footsteps[-2], plan.footsteps[-1]
    return np.array([(a.x + b.x) / 2, (a.y + b.y) / 2, a.theta + 0.5 * math.remainder(b.theta - a.theta, math.tau)])


def moved(scene: Scene, dx: float, dy: float, dth: float = 0.0) -> Scene:
    g = scene.goal.pose  # type: ignore[union-attr]
    return scene.with_goal(StanceGoal(g[0] + dx, g[1] + dy, g[2] + dth))


def assert_reaches(plan: Plan, scene: Scene, xy: float = 0.02, theta: float = 0.05) -> None:
    st, g = final_stance(plan), scene.goal.pose  # type: ignore[union-attr]
    assert np.hypot(*(st[:2] - g[:2])) <= xy
    assert abs(math.remainder(st[2] - g[2], math.tau)) <= theta


@pytest.fixture(scope="module")
def planner() -> FootstepPlanner:
    """One planner for the module: its NLPs are built once; tests that need a cold start reset it."""
    return FootstepPlanner()


@pytest.fixture(scope="module")
def example() -> Scene:
    return load_scene(EXAMPLE)


@pytest.fixture
def cold(planner: FootstepPlanner, example: Scene) -> Plan:
    """A cold plan of the example scene (the warm start is forgotten first)."""
    planner.reset()
    return planner.plan(example)


def test_cold_plan_is_verified_and_reaches_the_goal(cold: Plan, example: Scene) -> None:
    assert cold.stats.verified and not cold.stats.warm
    assert_reaches(cold, example)


def test_plan_json_matches_the_plan_schema(cold: Plan) -> None:
    schema = load_schema("plan.schema.json")
    jsonschema.Draft202012Validator.check_schema(schema)
    jsonschema.validate(cold.to_json(), schema)


def test_warm_replan_takes_fewer_iterations_than_a_cold_solve(
    planner: FootstepPlanner, cold: Plan, example: Scene
) -> None:
    """Goal moved by 5 cm: the replan is warm, and re-solving the same problem cold with IPOPT
    (same NLP, same parameters, no multipliers) needs more iterations to reach the same optimum."""
    warm = planner.plan(moved(example, 0.04, -0.03))
    assert warm.stats.warm and warm.stats.verified
    w = planner.warm_start
    assert w is not None and w.plan is warm
    solvers, _ = planner.solvers.get(planner.terms, w.formulation.cap)
    base = solvers.ipopt.solve(solvers.layout.pack(w.formulation), initial_point(w.formulation))
    assert base.success and not base.warm
    assert warm.stats.iterations < base.iterations
    assert warm.stats.cost <= base.f + 1e-6


def test_a_sequence_of_goal_changes_is_replanned_warm(planner: FootstepPlanner, cold: Plan, example: Scene) -> None:
    """Twelve goal moves of 1 to 10 cm, one after the other: every replan is warm, verified and
    reaches its goal."""
    rng = np.random.default_rng(4)
    scene = example
    for d in np.tile([0.01, 0.02, 0.05, 0.1], 3):
        ang = rng.uniform(-math.pi, math.pi)
        scene = moved(scene, d * math.cos(ang), d * math.sin(ang))
        plan = planner.plan(scene)
        assert plan.stats.warm and plan.stats.verified
        assert_reaches(plan, scene)


def test_committed_steps_stay_fixed(planner: FootstepPlanner, cold: Plan, example: Scene) -> None:
    """The robot is executing the first three steps; the goal moves: those steps do not move."""
    plan = planner.plan(moved(example, 0.12, -0.08, 0.1), committed=list(cold.footsteps[:3]))
    assert plan.committed == 3
    for a, b in zip(cold.footsteps[:3], plan.footsteps[:3]):
        assert a.side == b.side
        assert b.pose == pytest.approx(a.pose, abs=1e-9)


def test_replan_with_committed_steps_reaches_the_moved_goal(
    planner: FootstepPlanner, cold: Plan, example: Scene
) -> None:
    scene = moved(example, 0.12, -0.08, 0.1)
    plan = planner.plan(scene, committed=list(cold.footsteps[:3]))
    assert plan.stats.verified
    assert_reaches(plan, scene)
    assert plan.footsteps[3].side != plan.footsteps[2].side


def test_a_replan_needing_a_step_past_the_capacity_stays_warm() -> None:
    """A 12-step plan fills the smallest capacity class; the goal moves 0.2 m farther and needs 13 steps: the
    replan goes on warm in the next class from the same poses (before, it went to the cold ascent)."""
    planner = FootstepPlanner()
    start = {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}}
    scene = parse_scene({"version": 1, "start": start, "goal": {"x": 2.8, "y": 0.0, "theta": 0.0}, "obstacles": []})
    first = planner.plan(scene)
    assert len(first.footsteps) == planner.config.capacity.steps[0] == 12
    farther = scene.with_goal(StanceGoal(3.0, 0.0, 0.0))
    plan = planner.plan(farther)
    assert plan.stats.warm and plan.stats.verified and len(plan.footsteps) == 13
    assert_reaches(plan, farther)


def test_ipopt_stops_at_its_deadline(planner: FootstepPlanner, cold: Plan) -> None:
    """IPOPT (the cold fallback) keeps the call's budget: given a deadline, it stops there
    (``User_Requested_Stop``, not a success); without one, the same solve converges. Before, it ignored
    the deadline, and fresh plans of a blocked goal took 2.2 s on a 2 s budget."""
    w = planner.warm_start
    assert w is not None
    f = w.formulation
    solvers, _ = planner.solvers.get(planner.terms, f.cap)
    packed = solvers.layout.pack(f)
    late = solvers.ipopt.solve(packed, initial_point(f), deadline=time.perf_counter())
    assert late.status == "User_Requested_Stop" and not late.success and late.iterations <= 1
    full = solvers.ipopt.solve(packed, initial_point(f))
    assert full.success and full.iterations > 1


def test_committed_steps_must_alternate(planner: FootstepPlanner, cold: Plan, example: Scene) -> None:
    bad = [cold.footsteps[0], replace(cold.footsteps[1], side=cold.footsteps[0].side)]
    with pytest.raises(SceneError) as err:
        planner.plan(example, committed=bad)
    assert err.value.field == "committed[1].side"


@pytest.mark.parametrize("warm", [True, False])
def test_a_hole_under_a_committed_step_is_refused_at_once(
    planner: FootstepPlanner, cold: Plan, example: Scene, warm: bool
) -> None:
    """Perception reports a hole where a committed step lands: no plan can keep that step, and the answer
    says so (naming the step and the obstacle) instead of searching the budget away."""
    committed = list(cold.footsteps[:2])
    s = committed[1]
    scene = example.with_obstacles((*example.obstacles, CircleHole(s.x + 0.05, s.y, 0.06)))
    if not warm:
        planner.reset()
    with pytest.raises(InfeasibleError) as err:
        planner.plan(scene, committed=committed)
    k = len(example.obstacles)
    assert "committed step 1 is -" in err.value.reason and f"obstacles[{k}]" in err.value.reason
    assert "cannot be moved" in err.value.reason
    planner.plan(example)  # the planner goes on (and the warm start of the other tests is back)


# ------------------------------------------------------------------------------ Algorithm 1
@pytest.fixture(scope="module")
def bar_planner() -> FootstepPlanner:
    return FootstepPlanner()


@pytest.fixture(scope="module")
def bar_scene() -> Scene:
    return load_scene(BAR_SCENE)


@pytest.fixture
def bar_plan(bar_planner: FootstepPlanner, bar_scene: Scene) -> Plan:
    bar_planner.reset()
    return bar_planner.plan(bar_scene)


def _signed(bar: Bar, f: Footstep) -> float:
    """Signed distance [m] of a sole centre to the bar's line (left of x0,y0 → x1,y1 positive)."""
    d = np.array([bar.x1 - bar.x0, bar.y1 - bar.y0]) / bar.length
    return float(-d[1] * (f.x - bar.x0) + d[0] * (f.y - bar.y0))


def test_bar_is_crossed_with_one_step_on_each_side(bar_plan: Plan, bar_scene: Scene) -> None:
    """One crossing of obstacle 0 by consecutive steps; before it every step is on the start side,
    from it on the goal side, and no sole touches the bar."""
    bar = bar_scene.obstacles[0]
    assert isinstance(bar, Bar)
    assert bar_plan.stats.verified
    assert len(bar_plan.crossings) == 1 and bar_plan.crossings[0].obstacle == 0
    i, j = bar_plan.crossings[0].steps
    assert j == i + 1
    side = np.sign([_signed(bar, f) for f in bar_plan.footsteps])
    start_side = np.sign(_signed(bar, Footstep("left", *bar_scene.left)))
    assert np.all(side[:j] == start_side) and np.all(side[j:] == -start_side)
    axis = LineString([(bar.x0, bar.y0), (bar.x1, bar.y1)])
    assert all(sole(f).distance(axis) > bar.radius for f in bar_plan.footsteps)


def test_moved_bar_carries_the_crossing_steps(bar_planner: FootstepPlanner, bar_plan: Plan, bar_scene: Scene) -> None:
    """Algorithm 1: the bar moves by (0.1, 0.05) m: the two crossing steps move by exactly that
    (x = x0 + y - y0), the rest is re-solved warm and the plan is verified."""
    bar = bar_scene.obstacles[0]
    assert isinstance(bar, Bar)
    shift = np.array([0.1, 0.05, 0.0])
    scene2 = bar_scene.with_obstacles((Bar(bar.x0 + 0.1, bar.y0 + 0.05, bar.x1 + 0.1, bar.y1 + 0.05, bar.radius),))
    plan2 = bar_planner.plan(scene2)
    assert plan2.stats.warm and plan2.stats.verified
    assert plan2.crossings == bar_plan.crossings
    for k in bar_plan.crossings[0].steps:
        assert plan2.footsteps[k].pose - bar_plan.footsteps[k].pose == pytest.approx(shift, abs=1e-6)
    assert_reaches(plan2, scene2)


def test_a_hole_on_a_pinned_crossing_step_goes_to_the_cold_ascent(
    bar_planner: FootstepPlanner, bar_plan: Plan, bar_scene: Scene, monkeypatch: pytest.MonkeyPatch
) -> None:
    """A hole appears under a step Algorithm 1 pins beside the bar: no solve of the call keeps that pin (a
    pinned pose cannot move off the hole, so such a solve can only fail the exact check), and the replan
    lays the crossing afresh and is verified."""
    j = bar_plan.crossings[0].steps[1]
    s = bar_plan.footsteps[j]
    scene2 = bar_scene.with_obstacles((*bar_scene.obstacles, CircleHole(s.x, s.y, 0.05)))
    pinned: list[set[int]] = []
    solve = bar_planner._solve

    def recorded(req, f, call, *args, **kw):  # type: ignore[no-untyped-def]
        pinned.append(set(f.pins))
        return solve(req, f, call, *args, **kw)

    monkeypatch.setattr(bar_planner, "_solve", recorded)
    plan2 = bar_planner.plan(scene2)
    assert plan2.stats.verified and not plan2.stats.warm
    assert pinned and all(j not in p for p in pinned)
    assert_reaches(plan2, scene2)


# --------------------------------------------------------------------------- refused requests
@pytest.mark.parametrize(
    "obstacle",
    [CircleHole(2.0, 0.3, 0.3), PolygonHole(((1.7, 0.0), (2.3, 0.0), (2.3, 0.6), (1.7, 0.6)))],
    ids=["circle", "polygon"],
)
def test_goal_inside_a_hole_is_infeasible(planner: FootstepPlanner, example: Scene, obstacle) -> None:
    scene = example.with_obstacles(example.obstacles + (obstacle,))
    with pytest.raises(InfeasibleError) as err:
        planner.plan(scene)
    assert f"obstacles[{len(example.obstacles)}]" in err.value.reason


def test_goal_kilometres_away_is_infeasible(planner: FootstepPlanner, example: Scene) -> None:
    with pytest.raises(InfeasibleError) as err:
        planner.plan(example.with_goal(StanceGoal(3000.0, 4000.0, 0.0)))
    assert "5000.0 m" in err.value.reason


def test_hand_goal_is_refused_by_the_footstep_planner(planner: FootstepPlanner, example: Scene) -> None:
    with pytest.raises(SceneError) as err:
        planner.plan(example.with_goal(HandGoal((2.0, 0.0, 0.8))))
    assert err.value.field == "goal"


# ---------------------------------------------------------------------------- all-pairs option
def test_all_pairs_self_collision_keeps_every_pair_of_footprints_apart() -> None:
    """``self_collision="all"`` (the paper's eq. 8): walking 2 m, no two footprints of the plan (nor
    the start support) come closer than the feet margin, not only consecutive ones.

    (Not a turn on the spot: there the final soles must overlap earlier footprints, which the
    all-pairs formulation forbids by construction.)"""
    cfg = PlannerConfig(self_collision="all")
    scene = load_scene(ROOT / "models/scenes/suite_straight.json")
    plan = FootstepPlanner(cfg).plan(scene)
    assert plan.stats.verified
    first = plan.footsteps[0].side
    other = "right" if first == "left" else "left"
    support = Footstep(other, *scene.start_pose(other))
    soles = [sole(f) for f in (support, *plan.footsteps)]
    dmin = min(soles[i].distance(soles[j]) for i in range(len(soles)) for j in range(i + 1, len(soles)))
    assert dmin >= cfg.margins.feet - 1e-6
    assert_reaches(plan, scene)


def test_planners_sharing_a_solver_cache_build_each_nlp_once(example: Scene) -> None:
    """A second planner on a shared cache plans cold without building, and finds the same plan."""
    cache = SolverCache(PlannerConfig())
    first = FootstepPlanner(solvers=cache).plan(example)
    built = len(cache)
    assert built >= 1
    second = FootstepPlanner(solvers=cache).plan(example)
    assert len(cache) == built  # nothing rebuilt for the second client
    np.testing.assert_allclose(
        [[s.x, s.y, s.theta] for s in second.footsteps], [[s.x, s.y, s.theta] for s in first.footsteps], atol=1e-9
    )


def test_concurrent_requests_for_a_new_layout_build_it_once(example: Scene) -> None:
    cache = SolverCache(PlannerConfig())
    planners = [FootstepPlanner(solvers=cache) for _ in range(3)]
    plans: list[Plan] = []
    threads = [threading.Thread(target=lambda p=p: plans.append(p.plan(example))) for p in planners]
    for t in threads:
        t.start()
    for t in threads:
        t.join(120)
    assert len(plans) == 3 and all(p.stats.verified for p in plans)
    solo = SolverCache(PlannerConfig())
    FootstepPlanner(solvers=solo).plan(example)
    assert len(cache) == len(solo)  # the same layouts, each built once


def test_a_solver_cache_of_another_config_is_refused() -> None:
    with pytest.raises(ValueError, match="another PlannerConfig"):
        FootstepPlanner(PlannerConfig(sqp_max_iter=3), SolverCache(PlannerConfig()))
