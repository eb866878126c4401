"""``stepopt query SCENE.json``: ask the planner service for a plan; the plan JSON goes to stdout.

Warm replanning from the shell: the service keeps one warm start per client id, and each
``stepopt query`` is a new Zenoh session (a new default id), so name the client with
``--client-id``; hand in the steps being executed with ``--committed`` (a JSON list of
footsteps, or a previous plan with ``--commit N`` for its first N steps), for example:

    stepopt query scene.json --client-id me > plan.json            # cold
    stepopt query moved.json --client-id me --committed plan.json --commit 2   # warm, 2 steps kept
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from services.commands.output import Exit, Parser, epilog
from services.zenoh_session import DEFAULT_ENDPOINT

EXIT_OK, EXIT_INFEASIBLE, EXIT_INVALID, EXIT_UNREACHABLE = Exit.OK, Exit.INFEASIBLE, Exit.INVALID, Exit.UNAVAILABLE


def _exit_code(code: str) -> int:
    from services.protocol import ErrorCode

    if code == ErrorCode.INVALID_REQUEST:
        return EXIT_INVALID
    if code == ErrorCode.INFEASIBLE:
        return EXIT_INFEASIBLE
    return EXIT_UNREACHABLE  # timeout, unavailable, overloaded, internal: the service could not answer


def add_prefix_option(p: argparse.ArgumentParser, many: bool = False) -> None:
    """``--prefix NAME`` (Zenoh keys ``stepopt/NAME/...``) and its deprecated alias ``--robot``."""
    what = (
        "serve keys stepopt/NAME/...; repeat for several robots (default: unprefixed stepopt/...)"
        if many
        else "Zenoh key prefix: talk to stepopt/NAME/... (default: unprefixed stepopt/...)"
    )
    p.add_argument(
        "--prefix",
        "--key-prefix",
        metavar="NAME",
        dest="prefix",
        action="append" if many else "store",
        help=what + "; not a robot model (that is --robot-config)",
    )
    p.add_argument(
        "--robot",
        metavar="NAME",
        dest="prefix_deprecated",
        action="append" if many else "store",
        help="deprecated alias of --prefix",
    )


def prefix_of(args: argparse.Namespace) -> Any:
    """The ``--prefix`` value, taking the deprecated ``--robot`` with a warning on stderr."""
    old = getattr(args, "prefix_deprecated", None)
    if old:
        print(
            json.dumps(
                {
                    "warning": {
                        "code": "deprecated",
                        "message": "--robot NAME is deprecated (it is a Zenoh "
                        "key prefix, not a robot model): use --prefix NAME",
                    }
                }
            ),
            file=sys.stderr,
        )
        if args.prefix is None:
            return old
        return [*args.prefix, *old] if isinstance(args.prefix, list) else args.prefix
    return args.prefix


def build_query_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="stepopt query",
        description="Ask a running planner service (stepopt serve planner) for a plan; "
        "the plan JSON (format v1 + request_id, service) goes to stdout.",
        epilog=epilog(
            Exit.INFEASIBLE,
            Exit.INVALID,
            Exit.UNAVAILABLE,
            extra="\n".join((__doc__ or "").split("\n\n", 1)[1].splitlines()),
        ),
    )
    p.add_argument("scene", metavar="SCENE.json", help="scene file, format v1, docs/scene.md ('-' for stdin)")
    p.add_argument(
        "--timeout",
        type=float,
        default=5.0,
        metavar="S",
        help="wait at most S seconds for the service and its reply (default 5)",
    )
    p.add_argument(
        "--client-id",
        metavar="ID",
        help="name of this client's warm-start state on the service: repeated queries with the same ID "
        "replan warm (default: a new id per call, so every call is cold)",
    )
    p.add_argument(
        "--committed",
        metavar="STEPS.json",
        help="steps being executed, held fixed: a JSON list of footsteps {side, x, y, theta}, or a "
        "previous plan (its footsteps; with --commit N)",
    )
    p.add_argument(
        "--commit",
        type=int,
        metavar="N",
        help="with --committed PLAN.json: hold its first N steps (default: all of a list)",
    )
    add_prefix_option(p)
    p.add_argument(
        "--connect",
        metavar="EP",
        action="append",
        help=f"endpoint of the service or router (default {DEFAULT_ENDPOINT}); repeat for several",
    )
    p.add_argument("--mode", choices=("peer", "client"), default="peer", help="Zenoh mode (default peer)")
    return p


def _read_json(path: str) -> Any:
    text = sys.stdin.read() if path == "-" else Path(path).read_text(encoding="utf-8")
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"{c} is not valid JSON")))


def committed_steps(obj: Any, commit: int | None) -> list[Any]:
    """The committed steps of ``--committed``: a list of footsteps, or a plan's first ``commit`` footsteps.

    Raises:
        ValueError: neither a list nor a plan, or a plan without ``--commit``.
    """
    if isinstance(obj, dict) and isinstance(obj.get("footsteps"), list):
        if commit is None:
            raise ValueError("the committed file is a plan: say how many of its steps are held with --commit N")
        steps = obj["footsteps"]
    elif isinstance(obj, list):
        steps = obj
    else:
        raise ValueError("the committed file must hold a JSON list of footsteps or a plan")
    if commit is not None:
        if not 0 <= commit <= len(steps):
            raise ValueError(f"--commit {commit}: the file has {len(steps)} steps")
        steps = steps[:commit]
    return [{k: s[k] for k in ("side", "x", "y", "theta") if k in s} if isinstance(s, dict) else s for s in steps]


def main(argv: list[str] | None = None) -> int:
    """``stepopt query``: print the plan JSON on stdout (exit 0), or an error JSON on stderr:
    exit 2 invalid request, 1 infeasible, 3 timeout / unreachable / service failure."""
    from services.client import PlannerClient, ServiceError
    from services.protocol import ErrorCode
    from services.zenoh_session import ZenohConfig

    args = build_query_parser().parse_args(argv)
    prefix = prefix_of(args)

    def fail(code: str, message: str, field: str = "") -> int:
        print(json.dumps(ServiceError(code, message, field).to_json()), file=sys.stderr)
        return _exit_code(code)

    try:
        scene = _read_json(args.scene)
        committed = committed_steps(_read_json(args.committed), args.commit) if args.committed else None
    except OSError as e:
        return fail(ErrorCode.INVALID_REQUEST, f"cannot read {e.filename}: {e.strerror}", "file")
    except ValueError as e:
        field = "committed" if "committed" in str(e) or "--commit" in str(e) else "file"
        return fail(ErrorCode.INVALID_REQUEST, str(e) if field == "committed" else f"invalid JSON: {e}", field)
    if args.commit is not None and not args.committed:
        return fail(ErrorCode.INVALID_REQUEST, "--commit N needs --committed PLAN.json", "--commit")
    if not isinstance(scene, dict):
        return fail(ErrorCode.INVALID_REQUEST, "the scene file must hold a JSON object", "scene")
    try:
        config = ZenohConfig(mode=args.mode, connect=tuple(args.connect or (DEFAULT_ENDPOINT,)))
        client = PlannerClient(config, robot=prefix, client_id=args.client_id)
    except (ValueError, ConnectionError) as e:
        return fail(ErrorCode.UNAVAILABLE, str(e))
    try:
        plan = client.plan(scene, committed=committed, timeout=args.timeout)
    except ServiceError as e:
        if e.code == ErrorCode.INFEASIBLE:
            e = ServiceError(e.code, _explain(e.message, scene), e.field, e.request_id)
        print(json.dumps(e.to_json()), file=sys.stderr)
        return _exit_code(e.code)
    finally:
        client.close()
    print(json.dumps(plan, indent=2))
    return EXIT_OK


def _explain(message: str, scene: dict[str, Any]) -> str:
    """The infeasible reason, naming the obstacle the goal lies in (checked here on the scene sent)."""
    from services.commands.common import explain_infeasible
    from stepopt.errors import SceneError
    from stepopt.scene import parse_scene

    try:
        return explain_infeasible(message, parse_scene(scene))
    except SceneError:
        return message


if __name__ == "__main__":
    sys.exit(main())
