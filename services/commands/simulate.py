"""``stepopt simulate SCENE.json [--json SUMMARY] [--script EVENTS] [--inprocess]``.

Runs the whole loop headless and prints the summary JSON on stdout
(:class:`stepopt.loop.summary.Summary`; ``--json`` also writes it to a file):

- default: the planner service is started as a child process listening on a
  free loopback port, and the controller + PyBullet loop
  (``services/controller.py``) talks to it over Zenoh;
- ``--inprocess``: the planner is called in this process (no network).

Perception (``services/perception.py``): with ``--perception stereo`` (the default) a scene
with a bar or a ball is seen with the robot's head cameras, in a perception service started
as a child process (in this process with ``--inprocess``); ``--perception truth`` tells the
loop the ground truth. ``--calibration auto|nominal|FILE``, ``--mount-error MM DEG``.

Exit codes: 0 the run completed (``fell`` in the summary says how it went),
2 invalid scene or events (JSON error on stderr naming the field), 1 no first
plan (infeasible), 3 the planner service could not be started or reached.
"""

from __future__ import annotations

import argparse
import sys
from typing import Any

from services.commands.output import run_and_report


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stepopt simulate", description="Walk a scene in PyBullet and summarise.")
    p.add_argument("scene", metavar="SCENE.json", help="scene, format v1")
    p.add_argument("--json", metavar="SUMMARY.json", help="also write the summary to this file")
    p.add_argument("--script", metavar="EVENTS.json", help="scripted scene changes over time")
    p.add_argument("--inprocess", action="store_true", help="plan in this process instead of the Zenoh service")
    p.add_argument("--gui", action="store_true", help="PyBullet GUI (needs a display)")
    p.add_argument("--max-time", type=float, default=None, metavar="S", help="stop after S simulated seconds")
    p.add_argument("--timeout", type=float, default=30.0, metavar="S",
                   help="wait at most S seconds for the planner service and each plan (default 30)")
    from services.perception import add_perception_arguments

    add_perception_arguments(p)
    return p


def _run_inprocess(args: argparse.Namespace, config: Any) -> dict[str, Any]:
    from services.perception import perception_for
    from stepopt.loop import InProcessPlanner
    from stepopt.loop.events import load_events
    from stepopt.scene import load_scene
    from stepopt.sim.runner import Simulation

    scene = load_scene(args.scene)
    events = load_events(args.script, scene) if args.script else ()
    with perception_for(args, scene, config, child=False) as (cfg, _):
        return Simulation(scene, InProcessPlanner(cfg.loop.planner), events, cfg, gui=args.gui).run().to_json()


def _run_with_service(args: argparse.Namespace, config: Any) -> dict[str, Any]:
    from services.controller import run
    from services.launch import ChildService
    from services.perception import perception_for
    from services.zenoh_session import ZenohConfig
    from stepopt.loop.events import load_events
    from stepopt.scene import load_scene

    scene = load_scene(args.scene)  # fail on a bad scene before starting anything
    if args.script:
        load_events(args.script, scene)
    with (perception_for(args, scene, config, child=True) as (cfg, endpoints),
          ChildService("planner", "planner", ["--log-level", "WARNING"], ready_timeout=args.timeout) as planner):
        return run(args.scene, args.script, cfg, ZenohConfig(connect=(planner.endpoint, *endpoints)),
                   timeout=args.timeout, gui=args.gui)


def simulate_main(argv: list[str] | None = None) -> int:
    """Entry point of ``stepopt simulate``; returns the exit code."""
    args = build_parser().parse_args(argv)
    from stepopt.sim.runner import SimConfig

    config = SimConfig() if args.max_time is None else SimConfig(max_time=args.max_time)
    return run_and_report(
        lambda: _run_inprocess(args, config) if args.inprocess else _run_with_service(args, config), args.json)


if __name__ == "__main__":
    sys.exit(simulate_main())
