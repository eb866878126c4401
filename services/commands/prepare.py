"""``stepopt prepare``: build and compile what planning needs, once per machine, robot and config.

The footstep NLP's step blocks are compiled to C (a few seconds, with gcc) into the disk
cache (``$STEPOPT_CACHE``, default ``~/.cache/stepopt``); every later process (the planner
service, ``stepopt plan``, ``stepopt simulate``, the benchmarks) loads them in milliseconds
and builds nothing while a robot walks. Without ``prepare`` the first plan of a machine
compiles them (``compile = "sync"``) or the service compiles them in a child process before
it answers. ``--ipopt`` also builds the IPOPT references of every capacity (the cold
fallback and the benchmarks' baseline; a fraction of a second each, in memory only).
"""

from __future__ import annotations

import argparse
import time
from dataclasses import replace

from services.commands.common import CONFIG_HELP, planning_configs
from services.commands.output import Exit, add_output_options, emit, epilog
from services.commands.progress import Progress


def add_parser(sub: argparse._SubParsersAction) -> None:
    pp = sub.add_parser(
        "prepare",
        help="compile the planner's NLP into the disk cache (once per machine)",
        description=(__doc__ or "").split("\n\n", 1)[1],
        epilog=epilog(
            Exit.INVALID, extra=("examples:\n  stepopt prepare\n  stepopt prepare --config planner.toml --ipopt")
        ),
    )
    pp.add_argument("--config", metavar="PLANNER.toml", help=CONFIG_HELP)
    pp.add_argument("--ipopt", action="store_true", help="also build the IPOPT reference of every capacity")
    add_output_options(pp, "summary")
    pp.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    pp.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from stepopt.nlp.compiled import cache_dir
    from stepopt.planner import FootstepPlanner, PlannerConfig

    progress = Progress("prepare", enabled=not args.quiet)
    config, _ = planning_configs(args.config, None, base=PlannerConfig(compile="sync"))
    if config.compile != "sync":
        config = replace(config, compile="sync")
    t0 = time.perf_counter()
    planner = FootstepPlanner(config)
    with progress.phase("footstep NLP"):
        built = planner.solvers.prepare(planner.terms, progress.line, ipopt=args.ipopt)
    lib, _ = planner.solvers.library(planner.terms)
    seconds = time.perf_counter() - t0
    caps = ", ".join(c.name for c in config.capacity.all())
    line = (
        f"prepared: footstep NLP {'compiled' if lib.compiled else 'NOT compiled (no C compiler)'} for capacities "
        f"{caps} in {seconds:.1f} s ({built} built); cache {cache_dir()}"
    )
    emit(
        line,
        {
            "compiled": lib.compiled,
            "built": built,
            "seconds": seconds,
            "cache": str(cache_dir()),
            "capacities": [c.name for c in config.capacity.all()],
            "library_key": lib.key,
        },
        args,
    )
    return Exit.OK
