"""Whole-body replanning benchmark (issue 3; the protocol of the paper's Table I, posture free).

For each distance ``d`` [m], ``tests`` times: plan cold for a base hand goal (a random grasp
1 to 3 m away), move the target by ``d`` in a random horizontal direction, and time

- warm: :meth:`WholeBodyPlanner.plan` re-solving the same NLP from the previous primal and
  dual solution (SQP, IPOPT fallback), including the Pinocchio verification;
- cold: the same NLP and parameters solved by IPOPT from the laid initial guess.

Reports the mean, median, p99 and max of the solver time [ms] per ``d``, warm and cold,
and the largest verified reach error [m].
"""

from __future__ import annotations

import math
import time

import numpy as np

from stepopt.bench.machine import machine_note
from stepopt.errors import InfeasibleError
from stepopt.scene import Scene, parse_scene
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.planner import WholeBodyPlanner

DISTANCES: tuple[float, ...] = (0.01, 0.02, 0.05, 0.1, 0.2, 0.5)


def _scene(point: np.ndarray) -> Scene:
    return parse_scene({"start": {"left": {"x": 0, "y": 0.095, "theta": 0},
                                  "right": {"x": 0, "y": -0.095, "theta": 0}},
                        "goal": {"hand": [float(v) for v in point], "side": "right"}})


def _summary(v: list[float]) -> dict[str, float]:
    a = np.asarray(v, float)
    if a.size == 0:
        return {"mean": math.nan, "median": math.nan, "p99": math.nan, "max": math.nan}
    return {"mean": float(a.mean()), "median": float(np.median(a)), "p99": float(np.percentile(a, 99)),
            "max": float(a.max())}


def run_wholebody_bench(tests: int = 180, distances: tuple[float, ...] = DISTANCES, seed: int = 0,
                        config: WholeBodyConfig | None = None) -> dict:
    """Run the benchmark; returns ``{"rows": [...], "cold_plan_ms": {...}, "machine": ...}``.

    Each row: ``d``, ``warm`` and ``cold`` summaries of the solver time [ms], warm total time
    (with verification) [ms], warm success rate (verified and reached without a cold
    fallback), and the largest reach error [m].
    """
    rng = np.random.default_rng(seed)
    planner = WholeBodyPlanner(config or WholeBodyConfig())
    rows = []
    cold_plan_ms: list[float] = []
    for d in distances:
        warm_ms, warm_total, cold_ms, errors = [], [], [], []
        warm_ok = 0
        for _ in range(tests):
            r, phi = rng.uniform(1.0, 3.0), rng.uniform(-math.pi, math.pi)
            base = np.array([r * math.cos(phi), r * math.sin(phi), rng.uniform(0.3, 1.1)])
            planner.reset()
            try:
                t0 = time.perf_counter()
                planner.plan(_scene(base))
                cold_plan_ms.append(1e3 * (time.perf_counter() - t0))
            except InfeasibleError:
                continue
            a = rng.uniform(-math.pi, math.pi)
            moved = base + d * np.array([math.cos(a), math.sin(a), 0.0])
            try:
                plan = planner.plan(_scene(moved))
            except InfeasibleError:
                continue
            st = plan.stats
            if st.warm:
                warm_ok += 1
                warm_ms.append(st.solve_ms)
                warm_total.append(st.total_ms)
            errors.append(plan.goal_error_xy)
            if st.warm:
                cold_ms.append(planner.resolve_last_cold().solve_ms)
        rows.append({"d": d, "tests": tests, "warm": _summary(warm_ms), "warm_total": _summary(warm_total),
                     "cold": _summary(cold_ms), "warm_rate": warm_ok / max(tests, 1),
                     "max_reach_error": float(max(errors, default=math.nan))})
    return {"rows": rows, "cold_plan_ms": _summary(cold_plan_ms), "machine": machine_note()}


def format_table(result: dict) -> str:
    """The benchmark as a Markdown table (times in ms)."""
    lines = ["| d (m) | warm mean | warm median | warm p99 | warm max | cold mean | cold median | warm ok | max err (mm) |",
             "|---|---|---|---|---|---|---|---|---|"]
    for r in result["rows"]:
        w, c = r["warm"], r["cold"]
        lines.append(f"| {r['d']} | {w['mean']:.1f} | {w['median']:.1f} | {w['p99']:.1f} | {w['max']:.1f} | "
                     f"{c['mean']:.1f} | {c['median']:.1f} | {r['warm_rate']:.2f} | {1e3 * r['max_reach_error']:.2f} |")
    cp = result["cold_plan_ms"]
    lines.append(f"\ncold whole-body plan (step-count search, verified): median {cp['median']:.0f} ms, "
                 f"mean {cp['mean']:.0f} ms, max {cp['max']:.0f} ms")
    return "\n".join(lines)


if __name__ == "__main__":
    import sys

    print(format_table(run_wholebody_bench(int(sys.argv[1]) if len(sys.argv) > 1 else 180)))
