"""Whole-body replanning benchmark (issue 3, issue 13): the paper's Table I columns, posture free.

Protocol, for ``tests`` random base grasps (right hand, target at 1 to 3 m in any direction,
0.3 to 1.1 m high, start stance at the origin; seeded):

1. plan the base grasp cold (:meth:`WholeBodyPlanner.plan`: step-count search, verified);
2. for each distance ``d`` [m] in :data:`DISTANCES`: restore the base plan's warm start (the public
   :attr:`WholeBodyPlanner.warm_start` record), move the target by exactly ``d`` in a random
   horizontal direction and replan warm, timing the whole :meth:`~WholeBodyPlanner.plan` call
   (request, formulation, shifted warm start, the real-time SQP, the exact verification of
   footprints, posture and URDF collision shapes, the plan);
3. for the first ``timing_samples`` replans of a row, the baseline: the same NLP, parameters and
   initial point solved by cold-start IPOPT (no multipliers, IPOPT's cold options, on CasADi's
   virtual machine: the inlined NLP is not compiled).

Per row: mean, p50, p99, max of the replanning time [ms] (and its CPU time), SQP iterations,
success (the warm solve gave a verified plan), verified (a verified plan came back at all,
possibly from the cold fallback), ``built`` (NLPs built during the replans: 0 once prepared),
the baseline's mean, median and iterations, and where the warm time goes: block evaluations
(compiled step and body functions and their scattering), QPs (DAQP), the rest of the solver
(condensation, convexification, line search) and the rest of the call (verification, Python).
Also: the cold 2 m walk-and-grasp plan (:data:`WALK_SCENE`).
"""

from __future__ import annotations

import math
import os
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.bench.machine import machine_note
from stepopt.errors import InfeasibleError, PlanningTimeout
from stepopt.scene import Scene, load_scene, parse_scene
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.planner import WholeBodyPlanner
from stepopt.wholebody.sqp import WholeBodyResult

DISTANCES: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5)
PAPER_MEAN_MS: dict[float, float] = {0.01: 10.7, 0.02: 11.4, 0.05: 11.0, 0.1: 15.5, 0.2: 20.0, 0.5: 33.6}
WALK_SCENE = Path(__file__).resolve().parents[2] / "models" / "scenes" / "grasp_table_front.json"
"""The 2 m walk-and-grasp: a ball on a table 2.1 m ahead."""


@dataclass(frozen=True)
class BenchConfig:
    """Benchmark parameters.

    Attributes:
        tests: Base grasps (each gives one replan per distance).
        distances: Target displacements [m].
        seed: Random seed of targets and directions.
        compile: The planner's ``footsteps.compile`` (``"sync"``: the step and body blocks compiled to C
            before the first plan, cached on disk).
        timing_samples: Replans per row that also get the cold-start IPOPT baseline.
        walk_repeats: Cold plans of the walk-and-grasp scene (after a first one by a fresh planner).
    """

    tests: int = 180
    distances: tuple[float, ...] = DISTANCES
    seed: int = 1
    compile: str = "sync"
    timing_samples: int = 20
    walk_repeats: int = 10


def _scene(point: np.ndarray) -> Scene:
    return parse_scene(
        {
            "start": {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}},
            "goal": {"hand": [float(v) for v in point], "side": "right"},
        }
    )


def _summary(v: list[float]) -> dict[str, float]:
    a = np.asarray(v, float)
    if a.size == 0:
        return {"mean": math.nan, "p50": math.nan, "p99": math.nan, "max": math.nan}
    return {
        "mean": float(a.mean()),
        "p50": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
    }


def _mean(v: list[float]) -> float:
    return float(np.mean(v)) if v else math.nan


def _walk_and_grasp(config: WholeBodyConfig, repeats: int) -> dict[str, Any]:
    """Cold plans of :data:`WALK_SCENE`: a fresh planner on the prepared libraries, then repeats."""
    scene = load_scene(WALK_SCENE)
    planner = WholeBodyPlanner(config)
    t0 = time.perf_counter()
    plan = planner.plan(scene)
    first = 1e3 * (time.perf_counter() - t0)
    times = []
    for _ in range(repeats):
        planner.reset()
        t0 = time.perf_counter()
        planner.plan(scene)
        times.append(1e3 * (time.perf_counter() - t0))
    return {
        "scene": WALK_SCENE.name,
        "steps": len(plan.footsteps),
        "first_ms": first,
        "first_built": plan.stats.built,
        **_summary(times),
        "repeats": repeats,
    }


def run_wholebody_bench(
    bench: BenchConfig | None = None,
    config: WholeBodyConfig | None = None,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Run the benchmark (see the module docstring); returns rows and machine notes."""
    b = bench or BenchConfig()
    if b.tests < 1:
        raise ValueError(f"tests must be >= 1, got {b.tests}")
    cfg = config or WholeBodyConfig()
    cfg = replace(cfg, footsteps=replace(cfg.footsteps, compile=b.compile))  # type: ignore[arg-type]
    rng = np.random.default_rng(b.seed)
    planner = WholeBodyPlanner(cfg)
    t_start = time.perf_counter()
    prepared = planner.prepare(progress)  # compile (or load) the step and body blocks before timing anything
    prepare_s = time.perf_counter() - t_start
    load0 = list(os.getloadavg())
    keys = ("ms", "cpu", "solve", "eval", "qp", "it", "err", "cold", "cold_it", "built", "fallbacks")
    acc: dict[float, dict[str, Any]] = {
        d: {k: [] for k in keys} | {"ok": 0, "verified": 0, "cold_ok": 0} for d in b.distances
    }
    base_ms: list[float] = []
    infeasible_bases = 0
    for t in range(b.tests):
        r, phi = rng.uniform(1.0, 3.0), rng.uniform(-math.pi, math.pi)
        base = np.array([r * math.cos(phi), r * math.sin(phi), rng.uniform(0.3, 1.1)])
        dirs = rng.uniform(-math.pi, math.pi, len(b.distances))
        planner.reset()
        try:
            t0 = time.perf_counter()
            planner.plan(_scene(base))
            base_ms.append(1e3 * (time.perf_counter() - t0))
        except (InfeasibleError, PlanningTimeout):
            infeasible_bases += 1
            continue
        warm0 = planner.warm_start
        for d, a in zip(b.distances, dirs, strict=True):
            row = acc[d]
            planner.warm_start = warm0
            moved = base + d * np.array([math.cos(a), math.sin(a), 0.0])
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                plan = planner.plan(_scene(moved))
            except (InfeasibleError, PlanningTimeout):
                row["ms"].append(1e3 * (time.perf_counter() - t0))
                row["cpu"].append(1e3 * (time.process_time() - c0))
                continue
            row["ms"].append(1e3 * (time.perf_counter() - t0))
            row["cpu"].append(1e3 * (time.process_time() - c0))
            st = plan.stats
            row["built"].append(st.built)
            row["verified"] += int(st.verified)
            row["err"].append(float(plan.wholebody.posture_check["hand_error"]))  # type: ignore[union-attr]
            if not st.warm:
                row["fallbacks"].append(planner.last_warm_failure or "?")
                continue
            row["ok"] += 1
            att = planner.last_attempt
            assert att is not None
            res = att.result
            row["solve"].append(st.solve_ms)
            row["it"].append(st.iterations)
            if isinstance(res, WholeBodyResult):
                row["eval"].append(res.eval_ms)
                row["qp"].append(res.qp_ms)
            if len(row["cold"]) < b.timing_samples:
                solver, _built = att.solvers.ipopt(att.body.reference)
                cold = solver.solve(att.packed, att.x0)
                row["cold"].append(cold.solve_ms)
                row["cold_it"].append(cold.iterations)
                row["cold_ok"] += int(cold.success)
        if progress is not None and (t + 1) % 10 == 0:
            progress(f"{t + 1}/{b.tests} base grasps, {time.perf_counter() - t_start:.0f} s")
    rows = []
    n_ok = b.tests - infeasible_bases
    for d in b.distances:
        a = acc[d]
        solve, ev, qp = _mean(a["solve"]), _mean(a["eval"]), _mean(a["qp"])
        row = {
            "d": d,
            "replans": len(a["ms"]),
            **{f"{k}_ms": v for k, v in _summary(a["ms"]).items()},
            "cpu_mean_ms": _mean(a["cpu"]),
            "cpu_p50_ms": float(np.median(a["cpu"])) if a["cpu"] else math.nan,
            "iterations_mean": _mean(a["it"]),
            "success_rate": a["ok"] / max(n_ok, 1),
            "verified_rate": a["verified"] / max(n_ok, 1),
            "built": int(sum(a["built"])),
            "solve_mean_ms": solve,
            "eval_mean_ms": ev,
            "qp_mean_ms": qp,
            "split": {"evaluations": ev / solve if solve else math.nan, "qp": qp / solve if solve else math.nan},
            "max_hand_error_m": float(max(a["err"], default=math.nan)),
            "fallbacks": a["fallbacks"],
            "baseline": {
                **_summary(a["cold"]),
                "iterations_mean": _mean(a["cold_it"]),
                "samples": len(a["cold"]),
                "success_rate": a["cold_ok"] / max(len(a["cold"]), 1),
            },
            "paper_mean_ms": PAPER_MEAN_MS.get(d),
        }
        row["baseline"]["speedup"] = (row["baseline"]["mean"] / solve) if a["solve"] else math.nan
        rows.append(row)
    walk = _walk_and_grasp(cfg, b.walk_repeats)
    return {
        "machine": {**machine_note(), "load_average": list(os.getloadavg()), "load_average_start": load0},
        "tests": b.tests,
        "seed": b.seed,
        "compile": b.compile,
        "infeasible_bases": infeasible_bases,
        "prepared": prepared,
        "prepare_s": prepare_s,
        "base_plan_ms": _summary(base_ms),
        "rows": rows,
        "walk_and_grasp": walk,
        "wall_s": time.perf_counter() - t_start,
    }


def format_table(result: dict[str, Any]) -> str:
    """The benchmark as text: Table I columns, the cold baseline, where the time goes."""
    m = result["machine"]
    la = ", ".join(f"{v:.2f}" for v in m["load_average"])
    la0 = ", ".join(f"{v:.2f}" for v in m.get("load_average_start", []))
    lines = [
        f"Whole-body replanning (posture free): {result['tests']} base grasps, seed {result['seed']}, "
        f"compile={result['compile']}, {result['infeasible_bases']} bases infeasible",
        f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, CasADi {m['casadi']}, "
        f"load average at the start {la0}, at the end {la}",
        f"{'d [m]':>6} {'mean':>6} {'p50':>6} {'p99':>6} {'max':>6} {'cpu':>5} {'iter':>5} {'succ':>5} "
        f"{'verif':>5} {'built':>5} | {'solve':>6} {'eval':>5} {'qp':>5} | {'cold mean':>9} {'p50':>6} "
        f"{'iter':>5} {'succ':>5} {'x':>6} | {'paper':>5}",
    ]
    for r in result["rows"]:
        c = r["baseline"]
        lines.append(
            f"{r['d']:>6} {r['mean_ms']:6.1f} {r['p50_ms']:6.1f} {r['p99_ms']:6.1f} {r['max_ms']:6.1f} "
            f"{r['cpu_mean_ms']:5.1f} {r['iterations_mean']:5.1f} {r['success_rate']:5.0%} {r['verified_rate']:5.0%} "
            f"{r['built']:5d} | {r['solve_mean_ms']:6.1f} {r['eval_mean_ms']:5.1f} {r['qp_mean_ms']:5.1f} "
            f"| {c['mean']:9.1f} {c['p50']:6.1f} {c['iterations_mean']:5.1f} {c['success_rate']:5.0%} "
            f"{c['speedup']:5.1f}x | {r['paper_mean_ms'] or math.nan:5.1f}"
        )
    lines.append(
        "mean/p50/p99/max [ms]: wall time of whole WholeBodyPlanner.plan replans (request, formulation, "
        "real-time SQP, exact verification incl. coal); cpu: their mean CPU time; built: NLPs built "
        "during them; solve: the SQP alone; eval: its block evaluations (compiled C and scattering); "
        "qp: its QPs (DAQP); cold: cold-start IPOPT on the same problem (CasADi virtual machine, a sample "
        "of the row); x: cold/warm solve time"
    )
    for r in result["rows"]:
        for why in r["fallbacks"]:
            lines.append(f"d = {r['d']} m: warm replan fell back to a cold plan: {why}")
    bp, w = result["base_plan_ms"], result["walk_and_grasp"]
    lines.append(
        f"cold base plans (step-count search, verified): p50 {bp['p50']:.0f} ms, mean {bp['mean']:.0f} ms, "
        f"max {bp['max']:.0f} ms"
    )
    lines.append(
        f"cold 2 m walk-and-grasp ({w['scene']}, {w['steps']} steps): p50 {w['p50']:.0f} ms over "
        f"{w['repeats']} plans, first plan of a fresh planner {w['first_ms']:.0f} ms "
        f"(built {w['first_built']})"
    )
    lines.append(
        f"wall time {result['wall_s']:.0f} s, of which {result['prepare_s']:.0f} s preparing "
        f"({result['prepared']} built: the step and body blocks' C compilation, once per machine)"
    )
    return "\n".join(lines)


if __name__ == "__main__":
    print(
        format_table(
            run_wholebody_bench(
                BenchConfig(tests=int(sys.argv[1]) if len(sys.argv) > 1 else 180),
                progress=lambda s: print(s, file=sys.stderr),
            )
        )
    )
