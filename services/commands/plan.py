"""``stepopt plan SCENE.json``: plan one scene file in this process; the plan JSON goes to stdout.

Footsteps for a stance goal, the whole body for a hand goal (as the service does).
Exit codes: 0 plan on stdout; 2 invalid scene (JSON error on stderr naming the field);
1 infeasible, with the reason.
"""

from __future__ import annotations

import argparse
import json

from services.commands.output import error
from stepopt.errors import InfeasibleError, SceneError
from stepopt.planner import PlannerConfig


def load_planner_config(path: str | None) -> PlannerConfig:
    """The planner parameters of a TOML file, or the defaults.

    Raises:
        SceneError: the file cannot be read or names unknown options (field ``config...``).
    """
    if path is None:
        return PlannerConfig()
    try:
        return PlannerConfig.from_toml(path)
    except OSError as exc:
        raise SceneError("config", f"cannot read {path}: {exc.strerror}") from None
    except (TypeError, ValueError) as exc:
        if isinstance(exc, SceneError):
            raise
        raise SceneError("config", str(exc)) from None


def add_parser(sub: argparse._SubParsersAction) -> None:
    pp = sub.add_parser("plan", help="plan a scene file; the plan JSON goes to stdout")
    pp.add_argument("scene")
    pp.add_argument("--plot", metavar="FILE.png", help="draw footprints, obstacles and goal")
    pp.add_argument("--config", metavar="PLANNER.toml", help="planner parameters (see docs/scene.md)")
    pp.add_argument("--compact", action="store_true", help="one-line JSON")
    pp.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from stepopt.planning import GoalPlanner
    from stepopt.scene import load_scene

    try:
        scene = load_scene(args.scene)
        plan = GoalPlanner(load_planner_config(args.config)).plan(scene)
    except SceneError as exc:
        return error(exc.to_json(), 2)
    except InfeasibleError as exc:
        return error(exc.to_json(), 1)
    if args.plot:
        from stepopt.plot import plot_plan

        plot_plan(scene, list(plan.footsteps), args.plot)
    print(json.dumps(plan.to_json(), indent=None if args.compact else 2))
    return 0
