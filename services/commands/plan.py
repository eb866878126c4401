"""``stepopt plan SCENE.json``: plan one scene file in this process; the plan JSON goes to stdout.

Footsteps for a stance goal, the whole body for a hand goal (as the service does). The plan
is printed first; ``--plot`` draws it afterwards, so a plot that cannot be written (exit 4)
never loses the plan.
"""

from __future__ import annotations

import argparse
import json
from typing import TYPE_CHECKING

from services.commands.common import (
    CONFIG_HELP,
    add_robot_option,
    explain_infeasible,
    load_robot_option,
    planning_configs,
    read_scene,
)
from services.commands.output import CommandError, Exit, epilog
from stepopt.errors import InfeasibleError

if TYPE_CHECKING:
    from stepopt.planner import PlannerConfig

SCENE_HELP = (
    "scene file (JSON, format v1): start stance, goal (a stance {x, y, theta} or a hand target "
    "{hand: [x, y, z]}), obstacles (circle_hole, polygon_hole, bar, box), optional foot size; "
    "see docs/scene.md. It is checked against stepopt/schemas/scene.schema.json"
)


def load_planner_config(path: str | None) -> PlannerConfig:
    """The footstep planner parameters of a TOML file, or the defaults.

    Raises:
        ConfigError: the file cannot be read or names unknown options (field ``config...``).
    """
    return planning_configs(path, None)[0]


def add_parser(sub: argparse._SubParsersAction) -> None:
    pp = sub.add_parser(
        "plan",
        help="plan a scene file; the plan JSON goes to stdout",
        description="Plan a scene in this process and print the plan (format v1, docs/scene.md) as JSON on stdout.",
        epilog=epilog(
            Exit.INFEASIBLE,
            Exit.INVALID,
            Exit.OUTPUT,
            extra=(
                "examples:\n"
                "  stepopt plan models/scenes/example.json --plot plan.png\n"
                "  stepopt plan scene.json --robot-config kid.robot.toml --config kid.planner.toml"
            ),
        ),
    )
    pp.add_argument("scene", metavar="SCENE.json", help=SCENE_HELP)
    pp.add_argument(
        "--plot",
        metavar="FILE.png",
        help="after printing the plan, draw it (footprints in order, obstacles with their margins, "
        "goal; hand goals: target, predicted hand and CoM, final posture) to FILE (.png, .svg, .pdf)",
    )
    pp.add_argument("--config", metavar="PLANNER.toml", help=CONFIG_HELP)
    add_robot_option(pp)
    pp.add_argument("--compact", action="store_true", help="one-line JSON instead of indented")
    pp.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from stepopt.planning import GoalPlanner

    robot = load_robot_option(args.robot_config)
    footsteps, wholebody = planning_configs(args.config, robot)
    scene = read_scene(args.scene, robot)
    try:
        plan = GoalPlanner(footsteps, wholebody=wholebody).plan(scene)
    except InfeasibleError as exc:
        raise InfeasibleError(explain_infeasible(exc.reason, scene)) from None
    print(json.dumps(plan.to_json(), indent=None if args.compact else 2), flush=True)
    if args.plot:
        from stepopt.plot import plot_plan

        if plan.wholebody is not None and robot is None:
            from stepopt.robot import load_robot

            robot = load_robot()
        try:
            plot_plan(
                scene, list(plan.footsteps), args.plot, margins=footsteps.margins, wholebody=plan.wholebody, robot=robot
            )
        except (OSError, ValueError) as exc:
            reason = exc.strerror if isinstance(exc, OSError) and exc.strerror else str(exc)
            raise CommandError(
                Exit.OUTPUT,
                "output",
                f"the plan is printed above, but the plot cannot be written to {args.plot}: {reason}",
                "--plot",
            ) from None
    return Exit.OK
