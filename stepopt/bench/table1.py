"""The paper's Table I protocol: CPU time of one warm-started replanning when the goal moves by d.

Scene: start stance at the origin, a goal 2 to 3 m ahead, three holes on the
way and one in the goal region. The step count is fixed, as in the paper, to the
fewest steps that reach the farthest corner of the goal region plus three (:func:`fixed_steps`; room for
detours around the holes), so every replanning re-solves the same NLP. For each
goal modification ``d`` [m] in {0.01, 0.02, 0.05, 0.1, 0.2, 0.5}, ``tests`` times: move the goal by exactly
``d`` in a seeded random direction from the previous goal (redraw the
direction when the new goal would leave the region ``x ∈ [1.5, 3], |y| ≤ 0.75``
or put the nominal goal stance on a hole) and replan warm with
:meth:`FootstepPlanner.plan` (timed whole: parameters, solve, exact
verification). In the same run, after each row's timed replans, each replanning
problem is solved again by cold-start IPOPT (same NLP, same initial point: the warm
seed, no multipliers) as the baseline, and the two costs are compared.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from stepopt.bench.machine import machine_note
from stepopt.errors import InfeasibleError, PlanningTimeout
from stepopt.geometry.exact import footprint_obstacle_distance
from stepopt.geometry.footprint import FootSize
from stepopt.nlp.formulation import Formulation
from stepopt.planner import FootstepPlanner, PlannerConfig
from stepopt.planner.attempt import initial_point
from stepopt.scene import Scene, StanceGoal, parse_scene

PAPER = {
    0.01: (10.7, 16, 8),
    0.02: (11.4, 38, 7),
    0.05: (11.0, 12, 9),
    0.1: (15.5, 48, 9),
    0.2: (20.0, 23, 11),
    0.5: (33.6, 117, 15),
}  # mean, max, min [ms]

SCENE = {
    "version": 1,
    "start": {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}},
    "goal": {"x": 2.5, "y": 0.0, "theta": 0.0},
    "obstacles": [
        {"type": "circle_hole", "x": 0.9, "y": 0.45, "radius": 0.12},
        {"type": "circle_hole", "x": 1.1, "y": -0.5, "radius": 0.1},
        {"type": "polygon_hole", "vertices": [[0.55, -0.12], [0.7, -0.12], [0.7, 0.0], [0.55, 0.0]]},
        {"type": "circle_hole", "x": 2.3, "y": 0.6, "radius": 0.1},
    ],
}


SCENE_OTHER = {
    "version": 1,
    "start": {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}},
    "goal": {"x": 2.3, "y": -0.2, "theta": 0.0},
    "obstacles": [
        {"type": "circle_hole", "x": 0.7, "y": -0.35, "radius": 0.1},
        {"type": "polygon_hole", "vertices": [[1.0, 0.25], [1.2, 0.25], [1.2, 0.45], [1.0, 0.45]]},
        {"type": "circle_hole", "x": 1.35, "y": -0.1, "radius": 0.08},
        {"type": "circle_hole", "x": 2.7, "y": 0.45, "radius": 0.12},
    ],
}
"""Another scene with four holes (Table I "as a user meets it": through the service, automatic step count)."""

EXTRA_STEPS = 3  # margin over the far corner's step count, for detours around the holes
FAR_SLACK = 0.25
"""The far corner's plan reaches it within this fraction of the goal tolerances: the protocol's own, fixed (it was
the planner's ``fresh_plan_slack`` when the protocol was set; the planner's 0.5 ends 15 steps there, 4.5 mm short)."""


@dataclass(frozen=True)
class Region:
    """Where the goal may go [m]."""

    x_min: float = 1.5
    x_max: float = 3.0
    y_abs: float = 0.75


def stance_clear(scene: Scene, goal: np.ndarray, width: float) -> bool:
    """True when the nominal goal stance (soles ±width/2 beside the goal) touches no obstacle."""
    c, s = math.cos(goal[2]), math.sin(goal[2])
    for sgn in (1.0, -1.0):
        pose = np.array([goal[0] - sgn * 0.5 * width * s, goal[1] + sgn * 0.5 * width * c, goal[2]])
        for o in scene.obstacles:
            if footprint_obstacle_distance(pose, scene.foot, o) < 0.03:
                return False
    return True


def fixed_steps(planner: FootstepPlanner, scene: Scene, region: Region) -> int:
    """The protocol's step count: as in the paper it stays fixed while the goal moves, so that every goal of the
    region is reachable with it: the fewest steps that reach the region's farthest corner within :data:`FAR_SLACK`
    of the tolerances, plus :data:`EXTRA_STEPS` (19 with the default sole). Leaves ``planner`` without a warm start.
    """
    cfg = planner.config
    corner = scene.with_goal(StanceGoal(region.x_max, region.y_abs, 0.0))
    far = planner.plan(corner)
    while not (
        far.goal_error_xy <= FAR_SLACK * cfg.goal_tolerance_xy
        and far.goal_error_theta <= FAR_SLACK * cfg.goal_tolerance_theta
    ):
        planner.reset()
        far = planner.plan(corner, min_steps=len(far.footsteps) + 1)
    planner.reset()
    return len(far.footsteps) + EXTRA_STEPS


def goal_sequence(
    scene: Scene, d: float, tests: int, rng: np.random.Generator, start: np.ndarray, region: Region, width: float
) -> list[np.ndarray]:
    """``tests`` goals, each exactly ``d`` from the previous one, in the region and off the holes."""
    out, g = [], start.copy()
    for _ in range(tests):
        for _attempt in range(1000):
            a = rng.uniform(-math.pi, math.pi)
            cand = np.array([g[0] + d * math.cos(a), g[1] + d * math.sin(a), g[2]])
            if (
                region.x_min <= cand[0] <= region.x_max
                and abs(cand[1]) <= region.y_abs
                and stance_clear(scene, cand, width)
            ):
                break
        else:
            raise RuntimeError("no admissible goal direction found")
        out.append(cand)
        g = cand
    return out


def _stats(ms: list[float]) -> dict:
    a = np.array(ms)
    return {
        "min_ms": float(a.min()),
        "mean_ms": float(a.mean()),
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
    }


def run_table1(
    tests: int = 180,
    seed: int = 1,
    progress: Callable[[str], None] | None = None,
    config: PlannerConfig | None = None,
    foot: FootSize | None = None,
) -> dict:
    """Run the protocol; returns ``{"machine", "rows": [...], "compile_s", "cold_plan_ms"}``.

    Args:
        progress: Called with a line of progress every 30 tests, and with each row's line
            (:func:`format_row`) as soon as the row is done.
        foot: The sole (default: the scene's 0.24 × 0.14 m; a robot's sole).
    """
    config = config or PlannerConfig(compile="sync")
    scene = parse_scene(SCENE, default_foot=foot)
    region = Region()
    planner = FootstepPlanner(config)
    t0 = time.perf_counter()
    planner.prepare()  # the compiled library (from the disk cache once built) and every capacity
    first = planner.plan(scene, min_steps=fixed_steps(planner, scene, region))
    prep_s = time.perf_counter() - t0
    rng = np.random.default_rng(seed)
    rows = []
    for d in sorted(PAPER):
        planner.plan(scene)  # back to the initial goal, warm
        goals = goal_sequence(scene, d, tests, rng, scene.goal.pose, region, config.bounds.width_nominal)  # type: ignore[union-attr]
        times, solve_ms, iters, base_ms, dcost, excess = [], [], [], [], [], []
        baseline: list[tuple[Formulation, float]] = []
        ok = verified = warm = 0
        failures: list[str] = []
        for i, g in enumerate(goals):
            sc = scene.with_goal(StanceGoal(float(g[0]), float(g[1]), float(g[2])))
            t = time.perf_counter()
            try:
                plan = planner.plan(sc)
            except (InfeasibleError, PlanningTimeout) as exc:
                times.append(1e3 * (time.perf_counter() - t))
                failures.append(f"goal {np.round(g, 3).tolist()}: {exc}")
                continue
            times.append(1e3 * (time.perf_counter() - t))
            ok += 1
            verified += plan.stats.verified
            warm += plan.stats.warm
            solve_ms.append(plan.stats.solve_ms)
            iters.append(plan.stats.iterations)
            w = planner.warm_start
            if plan.stats.warm and w is not None:
                baseline.append((w.formulation, plan.stats.cost))
            if progress is not None and (i + 1) % 30 == 0:
                progress(f"  d={d:<5} {i + 1:4d}/{tests} tests, mean {np.mean(times):.2f} ms")
        # Baseline pass, after the timed replans so it does not disturb their caches.
        for f, cost in baseline:
            solvers, _ = planner.solvers.get(planner.terms, f.cap)
            ref = solvers.ipopt.solve(solvers.layout.pack(f), initial_point(f))
            base_ms.append(ref.solve_ms)
            if ref.success:
                dcost.append(abs(ref.f - cost))
                excess.append(cost - ref.f)
        row = {
            "goal_modification_m": d,
            "tests": tests,
            **_stats(times),
            "solve_mean_ms": float(np.mean(solve_ms)) if solve_ms else None,
            "iterations_mean": float(np.mean(iters)) if iters else None,
            "success_rate": ok / tests,
            "verified_rate": verified / tests,
            "warm_rate": warm / tests,
            "baseline_mean_ms": float(np.mean(base_ms)) if base_ms else None,
            "max_cost_difference": float(np.max(dcost)) if dcost else None,
            "max_cost_excess": float(np.max(excess)) if excess else None,
            "baseline_feasible": len(excess),
            "paper_mean_ms": PAPER[d][0],
            "paper_max_ms": PAPER[d][1],
            "failures": failures[:5],
        }
        row["speedup"] = (row["baseline_mean_ms"] / row["mean_ms"]) if row["baseline_mean_ms"] else None
        rows.append(row)
        if progress is not None:
            progress(format_row(row))
    return {
        "machine": machine_note(),
        "tests": tests,
        "seed": seed,
        "n_steps": len(first.footsteps),
        "first_plan_s": prep_s,
        "solver": config.solver,
        "compile": config.compile,
        "rows": rows,
    }


COLUMNS = (
    f"{'d [m]':>6} {'min':>6} {'mean':>6} {'p50':>6} {'p99':>6} {'max':>6} {'iter':>5} {'succ':>5} "
    f"{'verif':>5} {'warm':>5} {'IPOPT':>7} {'speedup':>7} {'Δcost':>8} | {'paper mean':>10} {'max':>5}"
)
"""The column header of :func:`format_row`."""


def format_row(r: dict) -> str:
    """One row of the table as text (the columns of :func:`format_table`)."""
    return (
        f"{r['goal_modification_m']:>6} {r['min_ms']:6.2f} {r['mean_ms']:6.2f} {r['p50_ms']:6.2f} "
        f"{r['p99_ms']:6.2f} {r['max_ms']:6.2f} {r['iterations_mean'] or 0:5.1f} {r['success_rate']:5.0%} "
        f"{r['verified_rate']:5.0%} {r['warm_rate']:5.0%} {r['baseline_mean_ms'] or float('nan'):7.2f} "
        f"{r['speedup'] or float('nan'):6.1f}x {r.get('max_cost_excess') or 0:8.1e} | "
        f"{r['paper_mean_ms']:10.1f} {r['paper_max_ms']:5.0f}"
    )


def format_table(result: dict) -> str:
    """The table as text, beside the paper's numbers."""
    m = result["machine"]
    lines = [
        f"Table I protocol: {result['tests']} tests per row, {result['n_steps']} steps, seed {result['seed']}, "
        f"solver {result['solver']} (compile={result['compile']})",
        f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, CasADi {m['casadi']}",
        COLUMNS,
    ]
    lines += [format_row(r) for r in result["rows"]]
    lines.append(
        "times [ms] are whole FootstepPlanner.plan calls (parameters, solve, exact verification); "
        "IPOPT = cold-start IPOPT on the same problem; Δcost = max over the replans of our cost minus "
        "IPOPT's (≤ 0: ours is lower)"
    )
    return "\n".join(lines)


@dataclass(frozen=True)
class Replan:
    """One replan as a client sees it: wall time [ms], the plan's own time [ms] (e.g. ``service.plan_ms``),
    whether it was warm and verified, and its solver iterations; ``None`` fields when it failed."""

    ms: float
    plan_ms: float | None
    warm: bool
    verified: bool
    iterations: int | None
    error: str | None = None


def run_table1_through(
    replan: Callable[[Scene], Replan],
    scene: Scene,
    tests: int = 180,
    seed: int = 1,
    progress: Callable[[str], None] | None = None,
    width: float = 0.19,
) -> dict:
    """The protocol through any planner front end (a service client): the same goal moves, the step
    count chosen by the planner (no ``min_steps``), each replan timed by ``replan``; no IPOPT baseline.

    Args:
        replan: Plans a scene (warm state kept by the front end, e.g. one ``client_id``).
        scene: The scene (its goal is the first goal).
        width: Nominal stance width [m] for the goal admissibility test.
    """
    region = Region()
    rng = np.random.default_rng(seed)
    first = replan(scene)
    if first.error:
        raise InfeasibleError(f"the first plan failed: {first.error}")
    rows = []
    for d in sorted(PAPER):
        replan(scene)
        goals = goal_sequence(scene, d, tests, rng, scene.goal.pose, region, width)  # type: ignore[union-attr]
        out = [replan(scene.with_goal(StanceGoal(float(g[0]), float(g[1]), float(g[2])))) for g in goals]
        ok = [r for r in out if r.error is None]
        plan_ms = [r.plan_ms for r in ok if r.plan_ms is not None]
        row = {
            "goal_modification_m": d,
            "tests": tests,
            **_stats([r.ms for r in out]),
            "plan_ms": _stats(plan_ms) if plan_ms else None,
            "iterations_mean": float(np.mean([r.iterations for r in ok if r.iterations is not None])) if ok else None,
            "success_rate": len(ok) / tests,
            "verified_rate": sum(r.verified for r in ok) / tests,
            "warm_rate": sum(r.warm for r in ok) / tests,
            "paper_mean_ms": PAPER[d][0],
            "paper_max_ms": PAPER[d][1],
            "failures": [r.error for r in out if r.error][:5],
        }
        rows.append(row)
        if progress is not None:
            pm = row["plan_ms"] or {}
            progress(
                f"{d:>6} round trip mean {row['mean_ms']:6.2f} max {row['max_ms']:6.2f} ms | planner mean "
                f"{pm.get('mean_ms', float('nan')):6.2f} max {pm.get('max_ms', float('nan')):6.2f} ms | "
                f"success {row['success_rate']:.0%} warm {row['warm_rate']:.0%}"
            )
    return {"machine": machine_note(), "tests": tests, "seed": seed, "first_steps": None, "rows": rows}
