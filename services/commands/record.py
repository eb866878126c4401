"""``stepopt record OUT.mcap``: record the Zenoh publications under stepopt/** to an MCAP session.

Subscribes to the key expression (default ``stepopt/**``, or ``stepopt/NAME/**`` with
``--prefix NAME``) and writes every sample to OUT.mcap as it arrives, until Ctrl-C, SIGTERM or
``--duration``; then the file is finished (summary, CRCs) and a one-line summary goes to stdout
(messages per topic, file size). The robot state, ``plan/current``, targets and the perception
feed become ``/zenoh/<key>`` topics with their schemas; liveliness tokens are logged as they come
and go (services/zenoh_recording.py, docs/recording.md). Queries are not seen by a subscriber: the
planner service records its own (``stepopt serve planner --record``). Once subscribed, the
recorder declares the liveliness token ``stepopt[/NAME]/alive/recorder``.
"""

from __future__ import annotations

import argparse
import logging
import sys
from typing import Any

from services.commands.output import CommandError, Exit, Parser, add_output_options, emit, epilog, guarded, writable

OUT = "OUT.mcap"
LISTEN = "tcp/127.0.0.1:0"
"""The recorder's default listener: an ephemeral port on loopback."""

EXAMPLES = """examples:
  stepopt serve planner --record planner.mcap &
  stepopt serve controller models/scenes/sim_holes.json --state-period 10 &
  stepopt record walk_wire.mcap --duration 30
  stepopt record robot2.mcap --prefix robot2 --mode client --connect tcp/10.0.0.1:7447"""


def build_parser() -> argparse.ArgumentParser:
    from services.commands.query import add_prefix_option
    from services.zenoh_session import DEFAULT_ENDPOINT

    p = Parser(
        prog="stepopt record",
        description=(__doc__ or "").split(": ", 1)[1],
        epilog=epilog(
            Exit.INVALID,
            Exit.UNAVAILABLE,
            Exit.OUTPUT,
            extra=(
                "exit 0 after Ctrl-C, SIGTERM or --duration (the file is complete); 3 here: the Zenoh session "
                "cannot be opened.\n\n" + EXAMPLES
            ),
        ),
    )
    p.add_argument("out", metavar=OUT, help="the session file to write (replaced if it exists)")
    add_prefix_option(p)
    p.add_argument(
        "--key-expr",
        metavar="EXPR",
        help="what to subscribe to (default stepopt/** or stepopt/NAME/** with --prefix NAME)",
    )
    p.add_argument(
        "--connect",
        metavar="EP",
        action="append",
        help=f"endpoint of the planner, controller or router (default {DEFAULT_ENDPOINT}); repeat for several",
    )
    p.add_argument(
        "--listen",
        metavar="EP",
        action="append",
        help=f"listen on EP (peer mode; default {LISTEN}: a free loopback port, so that a peer "
        "connected only to the planner, as the controller is, learns of the recorder by gossip and "
        "links to it; without a listener the recorder hears only the peers it connects to); repeat "
        "for several",
    )
    p.add_argument("--mode", choices=("peer", "client"), default="peer", help="Zenoh mode (default peer)")
    p.add_argument("--duration", type=float, metavar="S", help="stop after S seconds (default: at Ctrl-C/SIGTERM)")
    p.add_argument(
        "--progress",
        type=float,
        default=5.0,
        metavar="S",
        help="a progress line on stderr every S seconds: samples received so far (default 5)",
    )
    add_output_options(p, "summary")
    p.add_argument("-q", "--quiet", action="store_true", help="no progress lines on stderr")
    return p


def summary_line(result: Any) -> str:
    """``OUT.mcap: 12 messages (/zenoh/stepopt/robot/state 10, ...), 0 dropped, 23.4 kB in 3.2 s``."""
    written = dict(result.stats.written)
    per_topic = ", ".join(f"{name} {n}" for name, n in sorted(written.items()))
    dropped = sum(result.stats.dropped.values())
    return (
        f"{result.path}: {sum(written.values())} messages ({per_topic or 'none'}), {dropped} dropped, "
        f"{result.bytes / 1e3:.1f} kB in {result.duration_s:.1f} s"
    )


def run(args: argparse.Namespace) -> int:
    """The command, from parsed options; returns the exit code (failures raise)."""
    from services.commands.progress import Progress
    from services.commands.query import prefix_of
    from services.config import stop_on_signals
    from services.protocol import Keys
    from services.recording import record_path
    from services.zenoh_session import DEFAULT_ENDPOINT, ZenohConfig
    from stepopt.record.errors import RecordingError

    try:
        path = record_path(str(writable(args.out, OUT)), OUT)
    except RecordingError as exc:
        raise CommandError(Exit.OUTPUT, "output", str(exc), OUT) from None
    assert path is not None
    if args.json:
        writable(args.json, "--json")
    if args.duration is not None and not args.duration > 0:
        raise CommandError(Exit.INVALID, "usage", f"--duration {args.duration:g}: give a time > 0 [s]", "--duration")
    if not args.progress > 0:
        raise CommandError(Exit.INVALID, "usage", f"--progress {args.progress:g}: give a period > 0 [s]", "--progress")
    prefix = prefix_of(args)
    try:
        keys = Keys(prefix)
    except ValueError as exc:
        raise CommandError(Exit.INVALID, "usage", str(exc), "--prefix") from None
    key_expr = args.key_expr or f"{keys.prefix}/**"
    try:
        import zenoh

        zenoh.KeyExpr(key_expr)
        listen = tuple(args.listen or ((LISTEN,) if args.mode == "peer" else ()))  # a client goes through its router
        zc = ZenohConfig(mode=args.mode, listen=listen, connect=tuple(args.connect or (DEFAULT_ENDPOINT,)))
    except ValueError as exc:
        raise CommandError(Exit.INVALID, "usage", str(exc), "--connect") from None
    except zenoh.ZError as exc:
        raise CommandError(
            Exit.INVALID, "usage", f"--key-expr {key_expr!r}: not a Zenoh key expression ({exc})", "--key-expr"
        ) from None

    from services.zenoh_recording import ZenohRecording, record

    logging.getLogger("stepopt").setLevel(logging.INFO)  # INFO and above go to the file's /stepopt/log
    progress = Progress("record", enabled=not args.quiet)

    def report(rec: ZenohRecording, elapsed: float) -> None:
        progress.status(
            f"{rec.received} messages from {rec.keys} keys, {rec.liveliness} liveliness changes in {elapsed:.0f} s",
            force=True,
        )

    progress.line(f"recording {key_expr} to {path} (Ctrl-C to stop)")
    with stop_on_signals() as stop:
        try:
            result = record(
                path,
                zc,
                key_expr,
                keys.alive("recorder"),
                stop,
                duration=args.duration,
                progress=report,
                progress_period=args.progress,
                config={"cli": sys.argv[1:]},
            )
        except ConnectionError as exc:
            raise CommandError(Exit.UNAVAILABLE, "unavailable", str(exc), "--connect") from None
        except RecordingError as exc:
            raise CommandError(Exit.OUTPUT, "output", str(exc), OUT) from None
    progress.close()
    emit(summary_line(result), result.to_json(), args)
    return Exit.OK


def record_main(argv: list[str] | None = None) -> int:
    """Entry point of ``stepopt record``; returns the exit code."""
    return guarded(lambda: run(build_parser().parse_args(argv)))


if __name__ == "__main__":
    sys.exit(record_main())
