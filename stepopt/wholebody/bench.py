"""Whole-body replanning benchmark (issue 3): the paper's Table I columns, posture free.

Protocol, for ``tests`` random base grasps (right hand, target at 1 to 3 m in any direction,
0.3 to 1.1 m high, start stance at the origin; seeded):

1. plan the base grasp cold (:meth:`WholeBodyPlanner.plan`: step-count search, verified);
2. for each distance ``d`` [m] in :data:`DISTANCES`: restore the base plan's warm start, move
   the target by exactly ``d`` in a random horizontal direction and replan warm, timing the
   whole :meth:`~WholeBodyPlanner.plan` call (parameters, warm start, IPOPT, the exact
   verification of footprints, posture and URDF collision shapes);
3. right after, the baseline: the same NLP, parameters and initial point solved by cold-start
   IPOPT (default options, no multipliers, same compiled derivatives).

Per row: mean, p50, p99, max of the replanning time [ms], IPOPT iterations, success (the warm
solve gave a verified plan), verified (a verified plan came back at all, possibly from the
cold fallback), the baseline's mean, median and iterations, and where the warm time goes: NLP
function evaluations (FK, derivatives, Hessian), IPOPT with its linear algebra, and the
rest of the call (verification, Python). IPOPT's own timing statistics split the solver time
of a sample of warm replans further into linear algebra (MUMPS), function evaluations and the
rest of IPOPT. Also: the cold 2 m walk-and-grasp plan (:data:`WALK_SCENE`).
"""

from __future__ import annotations

import contextlib
import io
import math
import os
import re
import sys
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, replace
from pathlib import Path

import casadi as ca
import numpy as np

from stepopt.bench.machine import machine_note
from stepopt.errors import InfeasibleError
from stepopt.scene import Scene, load_scene, parse_scene
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.planner import WholeBodyPlanner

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
        compile: The planner's ``footsteps.compile`` (``"sync"``: warm solves on compiled C).
        timing_samples: Warm replans per row re-solved with IPOPT's timing statistics.
        walk_repeats: Cold plans of the walk-and-grasp scene (after a first one that also builds the NLPs).
    """

    tests: int = 180
    distances: tuple[float, ...] = DISTANCES
    seed: int = 1
    compile: str = "sync"
    timing_samples: int = 20
    walk_repeats: int = 10


def _scene(point: np.ndarray) -> Scene:
    return parse_scene({"start": {"left": {"x": 0, "y": 0.095, "theta": 0},
                                  "right": {"x": 0, "y": -0.095, "theta": 0}},
                        "goal": {"hand": [float(v) for v in point], "side": "right"}})


def _summary(v: list[float]) -> dict[str, float]:
    a = np.asarray(v, float)
    if a.size == 0:
        return {"mean": math.nan, "p50": math.nan, "p99": math.nan, "max": math.nan}
    return {"mean": float(a.mean()), "p50": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


_TIMING = {"overall": r"OverallAlgorithm\.+:\s+([0-9.]+)", "linear_algebra": r"PDSystemSolverTotal\.+:\s+([0-9.]+)",
           "evaluations": r"Function Evaluations\.+:\s+([0-9.]+)"}


def ipopt_timing_split(solver_fn: ca.Function, args: dict) -> dict[str, float]:
    """CPU seconds of one IPOPT run by part (IPOPT's ``print_timing_statistics``).

    Returns ``{"overall", "linear_algebra" (PD system: MUMPS), "evaluations"}`` [s]; IPOPT
    prints them on the C stdout, which is captured through a temporary file descriptor.
    """
    # CasADi's Python module routes IPOPT's printing to sys.stdout; native code may write to fd 1.
    buf = io.StringIO()
    sys.stdout.flush()
    saved = os.dup(1)
    with tempfile.TemporaryFile(mode="w+b") as tmp:
        os.dup2(tmp.fileno(), 1)
        try:
            with contextlib.redirect_stdout(buf):
                solver_fn(**args)
        finally:
            os.dup2(saved, 1)
            os.close(saved)
        tmp.seek(0)
        text = buf.getvalue() + tmp.read().decode(errors="replace")
    out = {}
    for key, pat in _TIMING.items():
        m = re.search(pat, text)
        out[key] = float(m.group(1)) if m else math.nan
    return out


def _timing_solver(planner: WholeBodyPlanner) -> tuple[ca.Function, dict]:
    """A copy of the last warm solver printing IPOPT's timing statistics, and its arguments."""
    solvers, P, lbx, ubx, x0 = planner.last_problem  # type: ignore[misc]
    ps = solvers.weighted()
    opts = {k: (dict(v) if isinstance(v, dict) else v) for k, v in ps.warm_options.items()}
    opts["ipopt"].update({"print_level": 3, "print_timing_statistics": "yes"})
    src = str(ps.library) if ps.library is not None else ps.problem.as_dict()
    return ca.nlpsol("timing", "ipopt", src, opts), dict(x0=x0, p=P, lbx=lbx, ubx=ubx, lbg=ps.problem.lbg,
                                                         ubg=ps.problem.ubg)


def _walk_and_grasp(config: WholeBodyConfig, repeats: int) -> dict:
    """Cold plans of :data:`WALK_SCENE`: a fresh planner (NLP construction included), then repeats."""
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
    return {"scene": WALK_SCENE.name, "steps": len(plan.footsteps), "first_ms": first, **_summary(times),
            "repeats": repeats}


def run_wholebody_bench(bench: BenchConfig | None = None, config: WholeBodyConfig | None = None,
                        progress: Callable[[str], None] | None = None) -> dict:
    """Run the benchmark (see the module docstring); returns rows and machine notes."""
    b = bench or BenchConfig()
    if b.tests < 1:
        raise ValueError(f"tests must be >= 1, got {b.tests}")
    cfg = config or WholeBodyConfig()
    cfg = replace(cfg, footsteps=replace(cfg.footsteps, compile=b.compile))  # type: ignore[arg-type]
    rng = np.random.default_rng(b.seed)
    planner = WholeBodyPlanner(cfg)
    acc = {d: {"ms": [], "cpu": [], "solve": [], "eval": [], "it": [], "ok": 0, "verified": 0, "err": [],
               "cold": [], "cold_it": [], "cold_ok": 0, "split": [], "fallbacks": []} for d in b.distances}
    base_ms: list[float] = []
    infeasible_bases = 0
    warmup_s = 0.0
    t_start = time.perf_counter()
    for t in range(b.tests):
        r, phi = rng.uniform(1.0, 3.0), rng.uniform(-math.pi, math.pi)
        base = np.array([r * math.cos(phi), r * math.sin(phi), rng.uniform(0.3, 1.1)])
        dirs = rng.uniform(-math.pi, math.pi, len(b.distances))
        planner.reset()
        try:
            t0 = time.perf_counter()
            planner.plan(_scene(base))
            base_ms.append(1e3 * (time.perf_counter() - t0))
        except InfeasibleError:
            infeasible_bases += 1
            continue
        warm0 = planner.warm_start
        # Untimed replan to the same target: builds (and with compile="sync" compiles, once per
        # layout and machine, cached on disk) the warm solver outside the timed replans.
        t0 = time.perf_counter()
        try:
            planner.plan(_scene(base))
        except InfeasibleError:
            pass
        warmup_s += time.perf_counter() - t0
        for d, a in zip(b.distances, dirs):
            row = acc[d]
            planner.warm_start = warm0
            moved = base + d * np.array([math.cos(a), math.sin(a), 0.0])
            t0, c0 = time.perf_counter(), time.process_time()
            try:
                plan = planner.plan(_scene(moved))
            except InfeasibleError:
                row["ms"].append(1e3 * (time.perf_counter() - t0))
                row["cpu"].append(1e3 * (time.process_time() - c0))
                continue
            row["ms"].append(1e3 * (time.perf_counter() - t0))
            row["cpu"].append(1e3 * (time.process_time() - c0))
            st = plan.stats
            row["verified"] += int(st.verified)
            row["err"].append(float(plan.wholebody.posture_check["hand_error"]))  # type: ignore[union-attr]
            if not st.warm:
                row["fallbacks"].append(planner.last_warm_failure or "?")
                continue
            row["ok"] += 1
            row["solve"].append(st.solve_ms)
            row["it"].append(st.iterations)
            if len(row["split"]) < b.timing_samples:
                fn, args = _timing_solver(planner)
                args.update(lam_x0=warm0.lam_x, lam_g0=warm0.lam_g)  # type: ignore[union-attr]
                row["split"].append(ipopt_timing_split(fn, args))
            row["eval"].append(sum(lv.eval_ms for lv in plan.wholebody.levels))  # type: ignore[union-attr]
            cold = planner.resolve_last_cold()
            row["cold"].append(cold.solve_ms)
            row["cold_it"].append(cold.iterations)
            row["cold_ok"] += int(cold.success)
        if progress is not None and (t + 1) % 10 == 0:
            progress(f"{t + 1}/{b.tests} base grasps, {time.perf_counter() - t_start:.0f} s")
    rows = []
    n_ok = b.tests - infeasible_bases
    for d in b.distances:
        a = acc[d]
        split = a["split"]
        overall = sum(s["overall"] for s in split)
        row = {"d": d, "replans": len(a["ms"]), **{f"{k}_ms": v for k, v in _summary(a["ms"]).items()},
               "cpu_mean_ms": float(np.mean(a["cpu"])) if a["cpu"] else math.nan,
               "cpu_p50_ms": float(np.median(a["cpu"])) if a["cpu"] else math.nan,
               "iterations_mean": float(np.mean(a["it"])) if a["it"] else math.nan,
               "success_rate": a["ok"] / max(n_ok, 1), "verified_rate": a["verified"] / max(n_ok, 1),
               "solve_mean_ms": float(np.mean(a["solve"])) if a["solve"] else math.nan,
               "eval_mean_ms": float(np.mean(a["eval"])) if a["eval"] else math.nan,
               "max_hand_error_m": float(max(a["err"], default=math.nan)),
               "fallbacks": a["fallbacks"],
               "baseline": {**_summary(a["cold"]),
                            "iterations_mean": float(np.mean(a["cold_it"])) if a["cold_it"] else math.nan,
                            "success_rate": a["cold_ok"] / max(len(a["cold"]), 1)},
               "ipopt_split": {"samples": len(split),
                               "linear_algebra": sum(s["linear_algebra"] for s in split) / overall if overall else math.nan,
                               "evaluations": sum(s["evaluations"] for s in split) / overall if overall else math.nan},
               "paper_mean_ms": PAPER_MEAN_MS.get(d)}
        row["baseline"]["speedup"] = (row["baseline"]["mean"] / row["solve_mean_ms"]) if a["solve"] else math.nan
        rows.append(row)
    walk = _walk_and_grasp(cfg, b.walk_repeats)
    return {"machine": {**machine_note(), "load_average": list(os.getloadavg())}, "tests": b.tests,
            "seed": b.seed, "compile": b.compile, "infeasible_bases": infeasible_bases,
            "base_plan_ms": _summary(base_ms), "rows": rows, "walk_and_grasp": walk,
            "warmup_s": warmup_s, "wall_s": time.perf_counter() - t_start}


def format_table(result: dict) -> str:
    """The benchmark as text: Table I columns, the cold baseline, where the time goes."""
    m = result["machine"]
    la = ", ".join(f"{v:.2f}" for v in m["load_average"])
    lines = [f"Whole-body replanning (posture free): {result['tests']} base grasps, seed {result['seed']}, "
             f"compile={result['compile']}, {result['infeasible_bases']} bases infeasible",
             f"machine: {m['cpu']}, {m['cores']} cores, Python {m['python']}, CasADi {m['casadi']}, "
             f"load average at the end {la}",
             f"{'d [m]':>6} {'mean':>6} {'p50':>6} {'p99':>6} {'max':>6} {'cpu':>5} {'iter':>5} {'succ':>5} {'verif':>5} "
             f"| {'solve':>6} {'eval':>5} {'LA%':>4} | {'cold mean':>9} {'p50':>6} {'iter':>5} {'succ':>5} {'x':>5} "
             f"| {'paper':>5}"]
    for r in result["rows"]:
        c, s = r["baseline"], r["ipopt_split"]
        lines.append(
            f"{r['d']:>6} {r['mean_ms']:6.1f} {r['p50_ms']:6.1f} {r['p99_ms']:6.1f} {r['max_ms']:6.1f} {r['cpu_mean_ms']:5.1f} "
            f"{r['iterations_mean']:5.1f} {r['success_rate']:5.0%} {r['verified_rate']:5.0%} "
            f"| {r['solve_mean_ms']:6.1f} {r['eval_mean_ms']:5.1f} {100 * s['linear_algebra']:4.0f} "
            f"| {c['mean']:9.1f} {c['p50']:6.1f} {c['iterations_mean']:5.1f} {c['success_rate']:5.0%} "
            f"{c['speedup']:4.1f}x | {r['paper_mean_ms'] or math.nan:5.1f}")
    lines.append("mean/p50/p99/max [ms]: wall time of whole WholeBodyPlanner.plan replans (parameters, IPOPT, exact "
                 "verification incl. coal); cpu: their mean CPU time of this process; solve: IPOPT alone; eval: NLP function evaluations inside it; "
                 "LA%: share of IPOPT CPU time in the linear algebra (MUMPS), from IPOPT's timing statistics; "
                 "cold: cold-start IPOPT on the same problem; x: cold/warm solve time")
    for r in result["rows"]:
        for why in r["fallbacks"]:
            lines.append(f"d = {r['d']} m: warm replan fell back to a cold plan: {why}")
    bp, w = result["base_plan_ms"], result["walk_and_grasp"]
    lines.append(f"cold base plans (step-count search, verified): p50 {bp['p50']:.0f} ms, mean {bp['mean']:.0f} ms, "
                 f"max {bp['max']:.0f} ms")
    lines.append(f"cold 2 m walk-and-grasp ({w['scene']}, {w['steps']} steps): p50 {w['p50']:.0f} ms over "
                 f"{w['repeats']} plans, first plan with NLP construction {w['first_ms']:.0f} ms")
    lines.append(f"wall time {result['wall_s']:.0f} s, of which {result['warmup_s']:.0f} s untimed warm-up replans "
                 f"(solver construction and C compilation of new layouts)")
    return "\n".join(lines)


if __name__ == "__main__":
    print(format_table(run_wholebody_bench(BenchConfig(tests=int(sys.argv[1]) if len(sys.argv) > 1 else 180),
                                           progress=lambda s: print(s, file=sys.stderr))))
