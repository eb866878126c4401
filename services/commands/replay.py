"""``stepopt replay SESSION.mcap``: re-plan every recorded plan request with this build and diff the replies.

Every request on ``/stepopt/plan/request`` is planned again in this process, in recorded
order, as the planner service would answer it (one warm-start planner per ``client_id``,
built from the session's recorded planner options), and compared with the recorded reply:
status, step count, side sequence, then each step within the tolerances of the versioned
file ``stepopt/record/replay_tolerances.toml`` (2 mm, 0.01 rad). The median solve-time ratio
is reported and never decides. See docs/recording.md.
"""

from __future__ import annotations

import argparse
from typing import Any

from services.commands.output import CommandError, Exit, to_json_text, writable, write_json
from services.commands.progress import Progress

EPILOG = """exit codes:
  0    every replayed request is the same (within the tolerances)
  1    a replayed request differs: the first differing request and step are named
  2    invalid input: the command line (usage), a session that cannot be replayed (invalid_session: not MCAP, no
       plan requests), a tolerance file or recorded planner options this build refuses (invalid_config)
  4    --report or -o cannot be written (output)
  130  interrupted (Ctrl-C or SIGTERM)
  70   a bug: an unexpected exception (STEPOPT_DEBUG=1 prints its traceback)
errors: one JSON line on stderr, {"error": {"code", "message", "field"}}; see docs/cli.md

examples:
  stepopt simulate models/scenes/sim_bar_moved.json --inprocess --record walk.mcap
  stepopt replay walk.mcap --report diff.json -o replayed.mcap
  stepopt replay tests/sessions/bar_moved_planner.mcap --perturb 5:0.005     # exit 1: step 5 moved 5.00 mm"""


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "replay",
        help="re-plan a recorded session's requests with this build and diff the replies (a regression test)",
        description=(__doc__ or "").split("\n\n", 1)[1],
        epilog=EPILOG,
    )
    p.add_argument("session", metavar="SESSION.mcap", help="a session recorded with --record (docs/recording.md)")
    p.add_argument("--report", metavar="diff.json", help="write the differences, per request, as JSON")
    p.add_argument(
        "-o",
        "--output",
        metavar="result.mcap",
        help="record the replayed requests, replies, solve stats and footsteps (to view beside the "
        "original in Foxglove)",
    )
    p.add_argument(
        "--tolerances",
        metavar="FILE.toml",
        help="per-step bounds instead of the packaged stepopt/record/replay_tolerances.toml (version 1: "
        "[footsteps] xy [m], theta [rad])",
    )
    p.add_argument(
        "--perturb",
        metavar="STEP:DX[:DY[:DTHETA]]",
        help="test hook: move step STEP (0-based) of every replayed plan by DX, DY [m] and DTHETA [rad], "
        "to check that a planner change of that size is caught (services/replay.py)",
    )
    p.add_argument(
        "--format",
        choices=("text", "json"),
        default="text",
        help="stdout: the summary lines (text) or the whole diff as JSON (json)",
    )
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from services.replay import Perturbation, replay
    from stepopt.config import ConfigError
    from stepopt.record.errors import RecordingError
    from stepopt.record.reader import open_session
    from stepopt.record.topics import PLAN_REQUEST

    for option in ("report", "output"):
        if getattr(args, option):
            writable(getattr(args, option), f"--{option}")
    if args.output and str(args.output).lower()[-5:] != ".mcap":
        raise CommandError(Exit.INVALID, "usage", f"-o {args.output}: give a .mcap file", "-o")
    progress = Progress("replay", enabled=not args.quiet)
    try:
        perturb = Perturbation.parse(args.perturb) if args.perturb else None
        session = open_session(args.session)
        n = session.topics.get(PLAN_REQUEST.name)
        commit = (session.session.get("git_commit") or "")[:12] or "?"
        progress.line(
            f"{args.session}: {n.count if n else 0} plan requests, recorded by "
            f"{session.session.get('role') or '?'} at commit {commit}"
            + (
                f"; perturbed: step {perturb.step} by ({perturb.dx:g}, {perturb.dy:g}) m, {perturb.dtheta:g} rad"
                if perturb
                else ""
            )
        )
        with progress.phase("replaying"):
            code, result = replay(
                args.session, report=None, output=args.output, tolerances=args.tolerances, perturb=perturb
            )
    except RecordingError as exc:
        field = "--tolerances" if "tolerances" in str(exc) else "--perturb" if "--perturb" in str(exc) else "session"
        code_name = {"--tolerances": "invalid_config", "--perturb": "usage"}.get(field, "invalid_session")
        raise CommandError(Exit.INVALID, code_name, str(exc), field) from None
    except ConfigError as exc:
        raise CommandError(
            Exit.INVALID, "invalid_config", f"the session's recorded planner options: {exc}", "config.json"
        ) from None
    report: dict[str, Any] = result.to_json()
    if args.report:
        write_json(args.report, report, "--report")
    print(to_json_text(report) if args.format == "json" else result.summary(), flush=True)
    return Exit.OK if code == 0 else Exit.INFEASIBLE
