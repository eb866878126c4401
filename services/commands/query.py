"""``stepopt query SCENE.json``: ask the planner service for a plan; the plan JSON goes to stdout.

Exit codes: 0 plan on stdout; 2 invalid request (JSON error on stderr naming the field);
1 infeasible; 3 timeout, no service alive, or the service could not answer.
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path
from typing import Any

from services.client import PlannerClient, ServiceError
from services.protocol import ErrorCode
from services.zenoh_session import DEFAULT_ENDPOINT, ZenohConfig

EXIT_OK, EXIT_INFEASIBLE, EXIT_INVALID, EXIT_UNREACHABLE = 0, 1, 2, 3


def _exit_code(code: str) -> int:
    if code == ErrorCode.INVALID_REQUEST:
        return EXIT_INVALID
    if code == ErrorCode.INFEASIBLE:
        return EXIT_INFEASIBLE
    return EXIT_UNREACHABLE  # timeout, unavailable, overloaded, internal: the service could not answer


def build_query_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stepopt query", description="Ask the planner service for a plan.")
    p.add_argument("scene", metavar="SCENE.json", help="scene file, format v1 ('-' for stdin)")
    p.add_argument("--timeout", type=float, default=5.0, metavar="S",
                   help="wait at most S seconds for the service and its reply (default 5)")
    p.add_argument("--robot", metavar="NAME", help="robot key prefix stepopt/NAME/...")
    p.add_argument("--connect", metavar="EP", action="append",
                   help=f"endpoint of the service or router (default {DEFAULT_ENDPOINT})")
    p.add_argument("--mode", choices=("peer", "client"), default="peer", help="Zenoh mode (default peer)")
    p.add_argument("--committed", metavar="STEPS.json", help="JSON list of committed footsteps")
    return p


def _read_json(path: str) -> Any:
    text = sys.stdin.read() if path == "-" else Path(path).read_text(encoding="utf-8")
    return json.loads(text, parse_constant=lambda c: (_ for _ in ()).throw(ValueError(f"{c} is not valid JSON")))


def main(argv: list[str] | None = None) -> int:
    """``stepopt query``: print the plan JSON on stdout (exit 0), or an error JSON on stderr:
    exit 2 invalid request, 1 infeasible, 3 timeout / unreachable / service failure."""
    args = build_query_parser().parse_args(argv)

    def fail(code: str, message: str, field: str = "") -> int:
        print(json.dumps(ServiceError(code, message, field).to_json()), file=sys.stderr)
        return _exit_code(code)

    try:
        scene = _read_json(args.scene)
        committed = _read_json(args.committed) if args.committed else None
    except OSError as e:
        return fail(ErrorCode.INVALID_REQUEST, f"cannot read {e.filename}: {e.strerror}", "file")
    except ValueError as e:
        return fail(ErrorCode.INVALID_REQUEST, f"invalid JSON: {e}", "file")
    if not isinstance(scene, dict):
        return fail(ErrorCode.INVALID_REQUEST, "the scene file must hold a JSON object", "scene")
    if committed is not None and not isinstance(committed, list):
        return fail(ErrorCode.INVALID_REQUEST, "the committed file must hold a JSON list", "committed")
    try:
        config = ZenohConfig(mode=args.mode, connect=tuple(args.connect or (DEFAULT_ENDPOINT,)))
        client = PlannerClient(config, robot=args.robot)
    except (ValueError, ConnectionError) as e:
        return fail(ErrorCode.UNAVAILABLE, str(e))
    try:
        plan = client.plan(scene, committed=committed, timeout=args.timeout)
    except ServiceError as e:
        print(json.dumps(e.to_json()), file=sys.stderr)
        return _exit_code(e.code)
    finally:
        client.close()
    print(json.dumps(plan, indent=2))
    return EXIT_OK




if __name__ == "__main__":
    sys.exit(main())
