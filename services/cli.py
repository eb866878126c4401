"""The ``stepopt`` command line: one module per command in :mod:`services.commands`.

Each command has its own ``--help`` with its options and exit codes; failures are one JSON
line on stderr (``{"error": {"code", "message", "field"}}``), never a traceback; Ctrl-C stops
every child process and exits 130. The process commands (``query``, ``simulate``,
``serve planner|router|controller|perception``, ``calibrate``, ``record``) parse their own options (their
modules import Zenoh and PyBullet, which a plain ``stepopt --help`` does not need).
"""

from __future__ import annotations

import argparse
import importlib
import signal
import sys
from collections.abc import Callable
from typing import Any

from services.commands import bench, demo, plan, prepare, replay, report, validate
from services.commands.output import Exit, Parser, code_line, error, guarded

DESCRIPTION = """\
Humanoid footstep planning: footsteps as virtual links, solved as one warm-started NLP.

Plan a scene file, walk it in PyBullet, run the planner as a Zenoh service, benchmark it.
Scenes are JSON (docs/scene.md); plans are JSON on stdout; progress goes to stderr."""

SERVE = {
    "planner": ("services.planner", "the planner service on Zenoh: plans for stance and hand goals, warm per client"),
    "router": ("services.router", "a Zenoh router, so that a planner and clients on several hosts meet"),
    "controller": ("services.controller", "the walking controller and its PyBullet simulation, plans from the service"),
    "perception": ("services.perception", "stereo perception of the head cameras: bar and ball estimates on Zenoh"),
}
DELEGATED = {
    "query": ("services.commands.query", "main", "ask a running planner service for a plan: query SCENE.json"),
    "simulate": ("services.commands.simulate", "simulate_main", "walk a scene in PyBullet: simulate SCENE.json"),
    "calibrate": (
        "services.commands.calibrate",
        "calibrate_main",
        "hand-eye calibration of the simulated head camera (the extrinsic perception loads)",
    ),
    "record": (
        "services.commands.record",
        "record_main",
        "record the Zenoh publications under stepopt/** to a session: record OUT.mcap",
    ),
}


def version() -> str:
    """``stepopt <version>`` (the installed distribution's, else the package's)."""
    from importlib.metadata import PackageNotFoundError
    from importlib.metadata import version as dist_version

    import stepopt

    try:
        v = dist_version("stepopt")
    except PackageNotFoundError:
        v = stepopt.__version__
    return f"stepopt {v}"


def _epilog() -> str:
    codes = "\n".join(code_line(c) for c in Exit)
    return (
        "exit codes (each command lists its own in COMMAND --help):\n" + codes + "\n\nexamples:\n"
        "  stepopt plan models/scenes/example.json --plot plan.png\n"
        "  stepopt simulate models/scenes/sim_bar_moved.json --script models/scenes/sim_bar_moved.events.json "
        "--video walk.gif\n"
        "  stepopt serve planner &  stepopt query models/scenes/example.json --client-id me\n"
        "docs: README.md, docs/cli.md (all commands), docs/scene.md, docs/robots.md"
    )


def build_parser() -> argparse.ArgumentParser:
    p = Parser(prog="stepopt", description=DESCRIPTION, epilog=_epilog())
    p.add_argument("--version", action="version", version=version(), help="print the version and exit")
    sub = p.add_subparsers(dest="command", metavar="COMMAND", required=True, parser_class=Parser)
    plan.add_parser(sub)
    validate.add_parser(sub)
    demo.add_parser(sub)
    bench.add_parser(sub)
    prepare.add_parser(sub)
    replay.add_parser(sub)
    report.add_parser(sub)
    for name, (_, _, text) in DELEGATED.items():
        sub.add_parser(name, help=f"{text} [--help]", add_help=False)
    sub.add_parser("serve", help="run a process: serve planner|router|controller|perception [--help]", add_help=False)
    return p


def build_serve_parser() -> argparse.ArgumentParser:
    """``stepopt serve --help``: the four processes (each has its own ``--help``)."""
    p = Parser(
        prog="stepopt serve",
        description="Run one of stepopt's processes until Ctrl-C or SIGTERM. "
        "Each has its own options: stepopt serve NAME --help.",
        epilog=(
            "exit codes: 0 stopped cleanly, 2 bad configuration, 3 the Zenoh session cannot be opened "
            "(port in use); see docs/cli.md.\n\n"
            "example (two hosts):\n"
            "  host A: stepopt serve router --listen tcp/10.0.0.1:7447\n"
            "  host A: stepopt serve planner --mode client --connect tcp/10.0.0.1:7447\n"
            "  host B: stepopt query scene.json --mode client --connect tcp/10.0.0.1:7447\n"
            "configuration file format: docs/service_config.md"
        ),
    )
    sub = p.add_subparsers(dest="process", metavar="NAME", required=True, parser_class=Parser)
    for name, (_, text) in SERVE.items():
        sub.add_parser(name, help=text, add_help=False)
    return p


QUIET_PYBULLET = (
    "services.controller",
    "services.perception",
    "services.commands.simulate",
    "services.commands.calibrate",
)
"""Modules that import PyBullet (directly or through perception), whose import prints a banner on stdout."""


def _delegate(module: str, func: str, argv: list[str]) -> int:
    if module in QUIET_PYBULLET:
        from services.commands.common import import_pybullet_quietly

        import_pybullet_quietly()
    mod = importlib.import_module(module)
    return int(getattr(mod, func)(argv) or 0)


def _serve(argv: list[str]) -> int:
    if argv and argv[0] in SERVE:
        return _delegate(SERVE[argv[0]][0], "main", argv[1:])
    p = build_serve_parser()
    if not argv or argv[0] in ("-h", "--help"):
        if not argv:
            p.error("name the process: serve planner|router|controller|perception")
        p.print_help()
        return Exit.OK
    p.error(f"unknown process {argv[0]!r}; choose planner, router, controller or perception")
    return Exit.INVALID  # not reached


def _sigterm_as_interrupt(*_: Any) -> None:
    raise KeyboardInterrupt


def dispatch(argv: list[str]) -> int:
    """Run the command of ``argv`` (without the program name); return its exit code."""
    if argv and argv[0] == "serve":
        return _serve(argv[1:])
    if argv and argv[0] in DELEGATED:
        mod, func, _ = DELEGATED[argv[0]]
        return _delegate(mod, func, argv[1:])
    args = build_parser().parse_args(argv)
    run: Callable[[argparse.Namespace], int] = args.func
    return int(run(args) or 0)


def main(argv: list[str] | None = None) -> int:
    """Entry point of ``stepopt``: run a command; any failure is a JSON error with its exit code."""
    argv = list(sys.argv[1:] if argv is None else argv)
    previous = signal.signal(signal.SIGTERM, _sigterm_as_interrupt)  # run the cleanups (children stopped)
    try:
        return guarded(lambda: dispatch(argv))
    finally:
        signal.signal(signal.SIGTERM, previous)


__all__ = ["build_parser", "error", "main", "version"]

if __name__ == "__main__":
    sys.exit(main())
