"""Compile a layout's solvers in another process: ``python -m stepopt.planner.compile_worker``.

CasADi's code generation keeps Python's GIL for its whole run (0.4–0.9 s for a
20-step layout), so generating code in a background *thread* still stalls the
planner's thread for that long. The background compilation of
:class:`~stepopt.planner.solve.NlpSolvers` therefore runs here instead: stdin holds
the pickled ``(layout, foot, config)``, this process rebuilds the same NLP and
solvers (the build is deterministic), generates their C code, compiles it
(:func:`~stepopt.planner.compiled.build_library`, cached on disk) and prints
``{"sqp": path, "ipopt": path}`` as one JSON line on stdout.
"""

from __future__ import annotations

import json
import pickle
import sys


def main() -> int:
    from stepopt.planner.compiled import build_library, generate_source
    from stepopt.planner.nlp import build_nlp
    from stepopt.planner.solve import NlpSolvers

    layout, foot, config = pickle.loads(sys.stdin.buffer.read())
    solvers = NlpSolvers(build_nlp(layout, foot, config), config)
    try:
        paths = {name: str(build_library(generate_source(solvers.solver(name)))) for name in ("sqp", "ipopt")}
    except (RuntimeError, OSError) as exc:
        print(json.dumps({"error": str(exc)}))
        return 1
    print(json.dumps(paths))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
