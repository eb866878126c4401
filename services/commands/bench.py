"""``stepopt bench table1|wholebody``: the paper's Table I protocol, footsteps or whole body."""

from __future__ import annotations

import argparse
import json
import sys

from services.commands.output import error


def add_parser(sub: argparse._SubParsersAction) -> None:
    pb = sub.add_parser("bench", help="benchmarks")
    pb.add_argument("name", choices=["table1", "wholebody"])
    pb.add_argument("--json", metavar="FILE")
    pb.add_argument("--tests", type=int, default=180)
    pb.add_argument("--seed", type=int, default=1)
    pb.add_argument("--quiet", action="store_true")
    pb.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    if args.tests < 1:
        return error({"error": {"code": "usage", "message": "--tests must be >= 1"}}, 2)
    progress = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
    if args.name == "wholebody":
        from stepopt.wholebody.bench import BenchConfig, format_table, run_wholebody_bench

        result = run_wholebody_bench(BenchConfig(tests=args.tests, seed=args.seed), progress=progress)
    else:
        from stepopt.bench.table1 import format_table, run_table1  # type: ignore[assignment]

        result = run_table1(tests=args.tests, seed=args.seed, progress=progress)
    print(format_table(result))
    if args.json:
        with open(args.json, "w") as f:
            json.dump(result, f, indent=2, default=float)
    return 0
