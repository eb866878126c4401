"""``stepopt report SESSION.mcap -o DIR``: the paper's figures from a recorded session, as PNGs and an index.html.

Drawn with matplotlib from what the session holds (docs/recording.md): the walk from above
with the plans as they changed, the executed footprints and the obstacles (the paper's
Fig. 8); CoM and ZMP against the support polygon; solve times (timeline and histogram);
the perceived bar over time when perception ran (Fig. 11); the final posture rendered by
PyBullet from the recorded joint angles (Fig. 12-13). A figure whose data the session
lacks is skipped, and index.html says why.
"""

from __future__ import annotations

import argparse

from services.commands.output import CommandError, Exit, add_output_options, emit, epilog
from services.commands.progress import Progress


def add_parser(sub: argparse._SubParsersAction) -> None:
    p = sub.add_parser(
        "report",
        help="draw the paper's figures from a recorded session: PNGs and index.html",
        description=(__doc__ or "").split("\n\n", 1)[1],
        epilog=epilog(
            Exit.INVALID,
            Exit.OUTPUT,
            Exit.SIMULATION,
            extra=(
                "examples:\n"
                "  stepopt simulate models/scenes/sim_grasp_table.json --inprocess --record grasp.mcap\n"
                "  stepopt report grasp.mcap -o report/ && xdg-open report/index.html"
            ),
        ),
    )
    p.add_argument("session", metavar="SESSION.mcap", help="a session recorded with --record (docs/recording.md)")
    p.add_argument("-o", "--out", required=True, metavar="DIR", help="folder for the PNGs and index.html (created)")
    p.add_argument("--no-render", action="store_true", help="skip the PyBullet rendering of the final posture")
    p.add_argument(
        "--robot-config",
        metavar="FILE.robot.toml",
        help="robot of the rendering (default: the bundled model; the session's robot must match)",
    )
    add_output_options(p, "list of figures")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    p.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    from pathlib import Path

    from services.commands.common import import_pybullet_quietly, load_robot_option
    from stepopt.record.errors import RecordingError
    from stepopt.record.report import write_report

    progress = Progress("report", enabled=not args.quiet)
    out = Path(args.out)
    if out.exists() and not out.is_dir():
        raise CommandError(Exit.OUTPUT, "output", f"-o {out}: a file is in the way; give a folder", "--out")
    robot = load_robot_option(args.robot_config)
    if not args.no_render:
        import_pybullet_quietly()
    try:
        with progress.phase(f"drawing the figures of {args.session}"):
            report = write_report(args.session, out, robot=robot, render=not args.no_render)
    except RecordingError as exc:
        if str(exc).startswith(f"cannot create {out}"):
            raise CommandError(Exit.OUTPUT, "output", str(exc), "--out") from None
        raise CommandError(Exit.INVALID, "invalid_session", str(exc), "session") from None
    for f in report.figures:
        progress.line(f"{out / f.file}: {f.title}")
    for name, why in report.skipped.items():
        progress.line(f"not drawn: {name}: {why}")
    obj = {"index": str(report.index), "figures": [f.__dict__ for f in report.figures], "skipped": report.skipped}
    names = ", ".join(f.file for f in report.figures) or "none"
    emit(
        f"{report.index}: {len(report.figures)} figures ({names})"
        + (f", {len(report.skipped)} not drawn (see index.html)" if report.skipped else ""),
        obj,
        args,
    )
    return Exit.OK
