"""The ``stepopt`` command line: one module per command in :mod:`services.commands`.

``stepopt plan SCENE.json [--plot FILE.png] [--config PLANNER.toml]``
    prints the plan JSON on stdout, exit 0; invalid scene: exit 2 with a JSON error
    on stderr naming the field; infeasible: exit 1 with the reason.
``stepopt bench table1|wholebody [--json FILE] [--tests 180]``
    the paper's Table I protocol.
``stepopt demo``
    plans the example scene, queries the planner service on loopback, walks in PyBullet.
``stepopt serve planner|router|controller|perception``, ``stepopt query``, ``stepopt simulate``
    the processes (see ``services/``).
``stepopt calibrate [--json RESULT.json] [--poses N]``
    hand-eye calibration of the simulated head camera (the extrinsic perception loads).
"""

from __future__ import annotations

import argparse
import importlib
import sys

from services.commands import bench, demo, plan
from services.commands.output import error
from stepopt.errors import StepoptError


def _delegate(module: str, func: str, argv: list[str]) -> int:
    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        return error({"error": {"code": "unavailable", "message": f"{module} is not available: {exc}"}}, 2)
    return int(getattr(mod, func)(argv) or 0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stepopt", description=(__doc__ or "").split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    plan.add_parser(sub)
    demo.add_parser(sub)
    bench.add_parser(sub)
    for name, text in (("serve", "run a process: serve planner|router|controller|perception [--help]"),
                       ("calibrate", "hand-eye calibration of the head camera: calibrate [--help]"),
                       ("query", "ask the planner service for a plan: query SCENE.json [--help]"),
                       ("simulate", "walk a scene in PyBullet: simulate SCENE.json [--help]")):
        sub.add_parser(name, help=text, add_help=False)
    return p


DELEGATED = {
    "query": ("services.commands.query", "main"),
    "simulate": ("services.commands.simulate", "simulate_main"),
    "calibrate": ("services.commands.calibrate", "calibrate_main"),
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "serve":
        if len(argv) < 2 or argv[1] not in ("planner", "router", "controller", "perception"):
            return error({"error": {"code": "usage",
                                    "message": "stepopt serve planner|router|controller|perception"}}, 2)
        return _delegate(f"services.{argv[1]}", "main", argv[2:])
    if argv and argv[0] in DELEGATED:
        mod, func = DELEGATED[argv[0]]
        return _delegate(mod, func, argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except StepoptError as exc:
        return error({"error": {"code": "error", "message": str(exc)}}, 1)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
