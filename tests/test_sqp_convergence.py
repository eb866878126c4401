"""The real-time SQPs report what they return: a ``converged`` solve has its rows met, ``f`` is the cost at ``x``.

The stop rules (a final step, the whole body's predicted-decrease rule) are tested at the point
before the step; the step itself may leave a row just outside ``tol_viol``. Such a solve was
reported ``converged`` yet refused, and the planner then retried (once 60 more iterations, a
95 ms whole-body replan). The tolerance is made tight here so that final steps that end outside
it are common: the property must hold for any tolerance.
"""

from __future__ import annotations

import math
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest

from stepopt.nlp.gnsqp import SqpSolver
from stepopt.planner import FootstepPlanner, PlannerConfig
from stepopt.planner.attempt import initial_point
from stepopt.scene import StanceGoal, load_scene
from stepopt.wholebody.bench import _scene
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.planner import WholeBodyPlanner
from stepopt.wholebody.sqp import WholeBodySqp

SCENES = Path(__file__).resolve().parents[1] / "models" / "scenes"
TIGHT = 1e-12
"""[m, rad] A row tolerance far tighter than the defaults (1e-7 footsteps, 1e-6 whole body): without the
rule, 1e-12 fails both tests, 1e-10 the whole body's."""


def test_footstep_sqp_converged_means_rows_met() -> None:
    planner = FootstepPlanner(PlannerConfig())
    planner.prepare()
    scene = load_scene(SCENES / "example.json")
    rng = np.random.default_rng(4)
    statuses = []
    for _ in range(12):
        g = np.array(scene.goal.pose) + rng.uniform([-0.3, -0.3, -0.4], [0.3, 0.3, 0.4])
        planner.reset()
        planner.plan(scene.with_goal(StanceGoal(*map(float, g))))
        w = planner.warm_start
        assert w is not None
        f = w.formulation
        solvers, _built = planner.solvers.get(planner.terms, f.cap)
        strict = SqpSolver(solvers.layout, replace(planner.config.sqp, tol_viol=TIGHT), solvers.rt.evaluator)
        res = strict.solve(solvers.layout.pack(f), initial_point(f))
        statuses.append(res.status)
        if res.status == "converged":
            assert res.success, "converged with a row outside tol_viol"
    assert statuses.count("converged") >= 6, statuses


def test_wholebody_sqp_converged_means_rows_met() -> None:
    cfg = WholeBodyConfig()
    cfg = replace(cfg, footsteps=replace(cfg.footsteps, compile="sync"))
    planner = WholeBodyPlanner(cfg)
    planner.prepare()
    rng = np.random.default_rng(1)
    statuses = []
    for _ in range(8):
        r, phi = rng.uniform(1.0, 3.0), rng.uniform(-math.pi, math.pi)
        planner.reset()
        planner.plan(_scene(np.array([r * math.cos(phi), r * math.sin(phi), rng.uniform(0.3, 1.1)])))
        att = planner.last_attempt
        assert att is not None
        rt = att.solvers.rt
        strict = WholeBodySqp(att.solvers.layout, replace(rt.options, tol_viol=TIGHT), rt.blocks)
        res = strict.solve(att.packed, att.x0)
        statuses.append(res.status)
        if res.status == "converged":
            assert res.success, "converged with a row outside tol_viol"
    assert statuses.count("converged") >= 4, statuses


def test_footstep_sqp_reports_the_cost_of_the_point_it_returns() -> None:
    """``f`` is the objective at the returned ``x``, also when the deadline stopped the solve mid-way."""
    planner = FootstepPlanner(PlannerConfig())
    planner.prepare()
    scene = load_scene(SCENES / "example.json")
    planner.plan(scene)
    w = planner.warm_start
    assert w is not None
    f = w.formulation
    solvers, _built = planner.solvers.get(planner.terms, f.cap)
    packed, x0 = solvers.layout.pack(f), initial_point(f)
    ev, red = solvers.rt.evaluator, solvers.rt._reduce(packed)
    for deadline in (None, 0.0):  # 0: past at once, the solve stops after its first iteration
        res = solvers.rt.solve(packed, x0, deadline=deadline)
        assert res.status == ("deadline" if deadline == 0.0 else "converged")
        f_at_x, _g = ev.values(red.m, res.x[red.sel], red.P)
        assert res.f == pytest.approx(f_at_x, rel=1e-12, abs=1e-15)


def _table1_models(mirror_warm: bool, d: float = 0.2, replans: int = 180) -> tuple[list[int], set[str]]:
    """Iterations and QP models of warm replans of the Table I protocol at ``d`` (a budget none reaches)."""
    import stepopt.bench.table1 as T
    from stepopt.scene import parse_scene

    config = PlannerConfig(compile="sync", timeout_ms=2000.0)
    config = replace(config, sqp=replace(config.sqp, mirror_warm=mirror_warm))
    scene, region = parse_scene(T.SCENE), T.Region()
    planner = FootstepPlanner(config)
    planner.prepare()
    planner.plan(scene, min_steps=T.fixed_steps(planner, scene, region))
    w = planner.warm_start
    assert w is not None
    rt = planner.solvers.get(planner.terms, w.formulation.cap)[0].rt
    rt.trace = []
    goals = T.goal_sequence(scene, d, replans, np.random.default_rng(1), scene.goal.pose, region, 0.19)
    its = [planner.plan(scene.with_goal(StanceGoal(*map(float, g)))).stats.iterations for g in goals]
    models = {it.model.removesuffix("+soc") for it in rt.trace}
    rt.trace = None
    return its, models


def test_warm_solves_take_the_mirrored_hessian_where_the_augmented_model_fails() -> None:
    """``mirror_warm``: a warm replan whose condensed Hessian the augmented model cannot make positive definite
    takes ``V |Λ| Vᵀ`` instead of the shift; on this row the longest replan is then shorter (17 → 11 iterations;
    on the 0.5 m row it is the other way, 19 → 26: the option is kept for Table I's tails, docs/benchmarks.md)."""
    shifted_its, shifted = _table1_models(False)
    mirrored_its, mirrored = _table1_models(True)
    assert "shifted" in shifted and "mirrored" not in shifted
    assert "mirrored" in mirrored and "shifted" not in mirrored  # Table I's replans are all warm
    assert max(mirrored_its) < max(shifted_its)


def test_a_solve_stuck_at_an_infeasible_point_stops_early() -> None:
    """A cold seed laid through a cluttered scene (random scene 13, 23 steps): the Gauss–Newton iterates
    stop at a violation that no later iteration reduces (random scene 141, used before, converges since its
    laid seed ends at the goal heading). The solve now stops
    there (``infeasible``) instead of running on to the line search's failure: fewer iterations, and the
    same answer, no verified plan."""
    from stepopt.bench.cold import random_scenes
    from stepopt.planner.formulate import formulation, request_of
    from stepopt.planner.seed import cold_seed, stance_prior

    planner = FootstepPlanner(PlannerConfig())
    planner.prepare()
    cfg = planner.config
    req = request_of(random_scenes(14)[13], [], cfg)
    prior = stance_prior(req, cfg)
    n = prior.estimate
    seed = cold_seed(req, cfg, prior, n)
    cap = cfg.capacity.for_steps(n, len(req.crossed))
    f = formulation(req, cfg, cap, n, seed.poses, seed.goal, seed.bar_sides, seed.strides)
    solvers, _built = planner.solvers.get(planner.terms, cap)
    packed, x0 = solvers.layout.pack(f), initial_point(f)
    runs = {}
    for stuck in (cfg.sqp.stuck_iter, 0):
        sqp = SqpSolver(solvers.layout, replace(cfg.sqp, stuck_iter=stuck), solvers.rt.evaluator)
        sqp.trace = []
        runs[stuck] = (sqp.solve(packed, x0), sqp.trace)
    early, trace = runs[cfg.sqp.stuck_iter]
    late, _ = runs[0]
    assert early.status == "infeasible" and not early.success
    assert not late.success and late.iterations > early.iterations
    flat = [it.viol for it in trace[-cfg.sqp.stuck_iter - 1 :]]
    assert min(flat) > cfg.sqp.exact_viol and max(flat) <= (1 + cfg.sqp.stuck_ratio) * min(flat)
