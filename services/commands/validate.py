"""``stepopt validate SCENE.json [EVENTS.json]``: check scene (and events) files without planning.

The scene is checked against the JSON Schema ``stepopt/schemas/scene.schema.json`` (with the
obstacle kinds registered) and by the parser (convex polygons, start soles apart); every
violation of the schema is listed, the first one is the error. An unknown key is named with
the nearest known one (``obstacles[0].raduis: unknown key 'raduis': did you mean 'radius'?``).
"""

from __future__ import annotations

import argparse
import json
import sys

from services.commands.output import Exit, epilog


def add_parser(sub: argparse._SubParsersAction) -> None:
    pv = sub.add_parser(
        "validate",
        help="check a scene file (JSON Schema and parser) without planning",
        description=(__doc__ or "").split("\n\n")[0],
        epilog=epilog(
            Exit.INVALID,
            extra=(
                "example:\n  stepopt validate models/scenes/sim_bar_moved.json "
                "--events models/scenes/sim_bar_moved.events.json"
            ),
        ),
    )
    pv.add_argument("scene", metavar="SCENE.json", help="scene file, format v1 (docs/scene.md)")
    pv.add_argument("--events", metavar="EVENTS.json", help="also check a scripted-events file against the scene")
    pv.add_argument("--all", action="store_true", help="list every schema violation on stderr, not only the first")
    pv.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from stepopt.scene import parse_scene, read_scene_json
    from stepopt.scene_schema import schema_errors

    obj = read_scene_json(args.scene)
    errors = schema_errors(obj)
    if errors:
        if args.all:
            for e in errors[1:]:
                print(
                    json.dumps({"warning": {"code": "invalid_scene", "field": e.field, "message": e.message}}),
                    file=sys.stderr,
                )
        raise errors[0]
    scene = parse_scene(obj)
    n_events = 0
    if args.events:
        from stepopt.loop.events import load_events

        n_events = len(load_events(args.events, scene))
    goal = "hand goal" if "hand" in obj["goal"] else "stance goal"
    extra = f", {n_events} events" if args.events else ""
    print(f"{args.scene}: valid scene (version 1, {goal}, {len(scene.obstacles)} obstacles{extra})")
    return Exit.OK
