"""The first plan of a fresh process: ``python -m stepopt.bench.fresh [SCENE.json]``.

Prints one JSON line: ``import_ms`` (from the start of this module to the planner's modules
imported), ``load_ms`` (the planner made: the compiled NLP library loaded from the disk cache),
``plan_ms`` (the first cold plan), ``built`` (NLPs built by that plan) and ``total_ms`` (this
module's start to the plan). ``stepopt bench cold --fresh`` runs it in new processes and adds
the interpreter's own start-up.
"""

from __future__ import annotations

import time

T0 = time.perf_counter()


def main() -> None:
    import json
    import sys
    from pathlib import Path

    from stepopt.planner import FootstepPlanner, PlannerConfig
    from stepopt.scene import load_scene

    t1 = time.perf_counter()
    root = Path(__file__).resolve().parents[2]
    scene = load_scene(sys.argv[1] if len(sys.argv) > 1 else root / "models" / "scenes" / "example.json")
    planner = FootstepPlanner(PlannerConfig(compile="sync"))
    planner.solvers.library(planner.terms)
    t2 = time.perf_counter()
    plan = planner.plan(scene)
    t3 = time.perf_counter()
    print(
        json.dumps(
            {
                "import_ms": 1e3 * (t1 - T0),
                "load_ms": 1e3 * (t2 - t1),
                "plan_ms": 1e3 * (t3 - t2),
                "total_ms": 1e3 * (t3 - T0),
                "built": plan.stats.built,
                "steps": len(plan.footsteps),
            }
        )
    )


if __name__ == "__main__":
    main()
