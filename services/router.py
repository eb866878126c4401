"""``stepopt serve router``: a Zenoh router, so that planner and clients on several hosts meet.

There is no ``zenohd`` here: a Python session opened in ``router`` mode routes
for the peers and clients connected to it. Typical use across two hosts::

    host A:  stepopt serve router --listen tcp/10.0.0.1:7447
    host A:  stepopt serve planner --mode client --connect tcp/10.0.0.1:7447
    host B:  stepopt query scene.json --mode client --connect tcp/10.0.0.1:7447

By default it listens on ``tcp/127.0.0.1:7447`` only, with multicast scouting off.
"""

from __future__ import annotations

import argparse
import logging

from services.config import ConfigError, read_config_file, setup_logging, stop_on_signals
from services.zenoh_session import ZenohConfig, open_session

log = logging.getLogger("stepopt.service.router")


def build_parser() -> argparse.ArgumentParser:
    from services.commands.output import Parser

    p = Parser(
        prog="stepopt serve router",
        description="Run a Zenoh router for stepopt, so that a planner and clients on several hosts meet. "
        "By default it listens on tcp/127.0.0.1:7447 only, multicast scouting off.",
        epilog=(
            "exit codes:\n  0    stopped cleanly (SIGINT, SIGTERM)\n  2    bad configuration\n"
            "  3    cannot listen (port in use)\n\n"
            "example (two hosts):\n  host A: stepopt serve router --listen tcp/10.0.0.1:7447\n"
            "  host A: stepopt serve planner --mode client --connect tcp/10.0.0.1:7447\n"
            "  host B: stepopt query scene.json --mode client --connect tcp/10.0.0.1:7447\n"
            "configuration file: docs/service_config.md"
        ),
    )
    p.add_argument(
        "--config", metavar="FILE", help="TOML, JSON5 or JSON file whose [zenoh] table is used (docs/service_config.md)"
    )
    p.add_argument(
        "--listen",
        metavar="EP",
        action="append",
        help="listen endpoint (default tcp/127.0.0.1:7447); repeat for several",
    )
    p.add_argument("--connect", metavar="EP", action="append", help="another router to connect to")
    p.add_argument(
        "--log-level",
        default="INFO",
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        type=str.upper,
        help="log level of the JSON log lines on stderr (default INFO)",
    )
    return p


def router_config(args: argparse.Namespace) -> ZenohConfig:
    """``[zenoh]`` table of the file (if any), then flags; the mode is always ``router``."""
    table = read_config_file(args.config).get("zenoh", {}) if args.config else {}
    try:
        cfg = ZenohConfig.from_dict({**table, "mode": "router"}, base=ZenohConfig.router_default())
        if args.listen:
            cfg = ZenohConfig.from_dict({"listen": args.listen}, base=cfg)
        if args.connect:
            cfg = ZenohConfig.from_dict({"connect": args.connect}, base=cfg)
    except ValueError as e:
        raise ConfigError(str(e)) from None
    return cfg


def main(argv: list[str] | None = None) -> int:
    """Run the router until SIGINT/SIGTERM: exit 0, 2 on a bad configuration, 3 if it cannot listen."""
    args = build_parser().parse_args(argv)
    setup_logging(args.log_level)
    try:
        cfg = router_config(args)
    except ConfigError as e:
        log.error("bad configuration", extra={"fields": {"message": str(e)}})
        return 2
    with stop_on_signals() as stop:
        try:
            session = open_session(cfg)
        except ConnectionError as e:
            log.error("cannot start", extra={"fields": {"message": str(e)}})
            return 3
        log.info(
            "ready",
            extra={
                "fields": {
                    "mode": "router",
                    "listen": list(cfg.listen),
                    "connect": list(cfg.connect),
                    "zid": str(session.zid()),
                }
            },
        )
        stop.wait()
        session.close()
        log.info("stopped", extra={"fields": {}})
        return 0


if __name__ == "__main__":
    raise SystemExit(main())
