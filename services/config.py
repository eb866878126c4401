"""Configuration of the stepopt services (TOML, JSON5 or JSON file, then command-line flags).

Example ``planner.toml``::

    [zenoh]                        # how to join the network (services.zenoh_session.ZenohConfig)
    mode = "peer"                  # or "client" (through a router)
    listen = ["tcp/127.0.0.1:7447"]
    connect = []

    [service]
    robots = ["hrp2a", "hrp2b"]    # key prefixes stepopt/<robot>/...; empty: unprefixed stepopt/...
    workers = 2                    # queries solved at once; more are answered "overloaded"
    worker_processes = false       # true: each worker is a process (solves in parallel; CasADi holds the GIL)
    max_clients = 64               # warm-start states kept per robot (least recently used dropped)
    default_timeout_ms = 5000      # solve deadline when a request gives none [ms]
    stream_scene = "models/scenes/corridor.json"   # optional base scene of the target stream

    [limits]                       # services.protocol.Limits
    max_payload_bytes = 262144

    [planner]                      # stepopt.planner.PlannerConfig.from_dict
    solver = "auto"

    [wholebody]                    # stepopt.wholebody.WholeBodyConfig.from_dict (hand goals), e.g.
    [[wholebody.spheres]]          # the body spheres of another robot (docs/robots.md)
    name = "chest"
    frame = "kid_chest"
    offset = [-0.02, 0.0, 0.13]
    radius = 0.17

``service.robot_config`` (or ``--robot-config``) names the robot model of hand-goal plans.
Defaults are loopback only: a file is only needed to change that. The format is documented
in ``docs/service_config.md``.
"""

from __future__ import annotations

import contextlib
import json
import logging
import signal
import sys
import threading
import tomllib
from collections.abc import Iterator
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any

import json5

from services.protocol import Limits, check_robot_name
from services.zenoh_session import Mode, ZenohConfig
from stepopt.config import ConfigError, check_keys, from_dict


@dataclass(frozen=True)
class ServiceConfig:
    """Configuration of ``stepopt serve planner``.

    Attributes:
        zenoh: Network configuration (peer on ``tcp/127.0.0.1:7447`` by default).
        robots: Robot key prefixes served; empty means the unprefixed ``stepopt/...`` keys.
        workers: Plan queries solved concurrently; a query beyond that is answered
            ``overloaded`` at once.
        worker_processes: Solve in ``workers`` child processes (:mod:`services.workers`)
            instead of threads of the service process. CasADi holds the GIL while it
            solves, so only processes solve in parallel; each costs a Python process
            (~150 MB) and ~0.1 ms more per request (the pipe), and a client's warm start
            lives in the process that first served it.
        max_clients: Warm-start states kept per robot; the least recently used is dropped.
        default_timeout_ms: Solve deadline of a request without ``timeout_ms`` [ms].
        stream_scene: Optional scene file: the base scene of the target stream, so that
            target updates need only carry a goal.
        limits: Request size limits.
        planner: Options of :class:`stepopt.planner.PlannerConfig` (``from_dict`` form).
        log_level: ``DEBUG``, ``INFO``, ``WARNING``...
        robot_config: The robot model of hand-goal plans (a ``*.robot.toml``); ``None``: the bundled one.
        wholebody: Options of :class:`stepopt.wholebody.WholeBodyConfig` (``from_dict`` form), e.g.
            another robot's body spheres.
    """

    zenoh: ZenohConfig = field(default_factory=ZenohConfig.service_default)
    robots: tuple[str, ...] = ()
    workers: int = 2
    worker_processes: bool = False
    max_clients: int = 64
    default_timeout_ms: float = 5000.0
    stream_scene: str | None = None
    limits: Limits = field(default_factory=Limits)
    planner: dict[str, Any] = field(default_factory=dict)
    log_level: str = "INFO"
    robot_config: str | None = None
    wholebody: dict[str, Any] = field(default_factory=dict)

    def __post_init__(self) -> None:
        if self.workers < 1:
            raise ConfigError(f"service.workers: must be >= 1, got {self.workers}")
        if self.max_clients < 1:
            raise ConfigError(f"service.max_clients: must be >= 1, got {self.max_clients}")
        if not self.default_timeout_ms > 0:
            raise ConfigError(f"service.default_timeout_ms: must be > 0 [ms], got {self.default_timeout_ms}")
        if len(set(self.robots)) != len(self.robots):
            raise ConfigError(f"service.robots: duplicate robot names in {list(self.robots)}")
        for r in self.robots:
            try:
                check_robot_name(r)
            except ValueError as e:
                raise ConfigError(f"service.robots: {e}") from None


def wholebody_config(planner: dict[str, Any], wholebody: dict[str, Any], robot_config: str | None) -> Any:
    """The whole-body planner's config of a service: ``None`` (the defaults) unless ``wholebody`` options or a
    robot are given; then ``WholeBodyConfig.from_dict(wholebody)`` with the service's footstep options and the robot.

    Raises:
        ConfigError: an unknown option (named, with a suggestion).
    """
    if not wholebody and robot_config is None:
        return None
    from stepopt.planner import PlannerConfig
    from stepopt.wholebody import WholeBodyConfig

    wb = WholeBodyConfig.from_dict({k: v for k, v in wholebody.items() if k != "footsteps"}, "wholebody")
    return replace(wb, footsteps=PlannerConfig.from_dict(planner, "planner"), robot_config=robot_config)


def read_config_file(path: str | Path) -> dict[str, Any]:
    """Read a ``.toml``, ``.json5`` or ``.json`` file into a dict; raise :class:`ConfigError` with the reason.

    JSON5 (comments, trailing commas, unquoted keys) is read with the ``json5`` package;
    a ``.json`` file must be strict JSON.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except OSError as e:
        raise ConfigError(f"cannot read config file {p}: {e.strerror}") from None
    try:
        if p.suffix == ".toml":
            out = tomllib.loads(text)
        elif p.suffix == ".json5":
            out = json5.loads(text)
        else:
            out = json.loads(text)
    except (tomllib.TOMLDecodeError, ValueError) as e:  # JSONDecodeError and json5's errors are ValueErrors
        raise ConfigError(f"config file {p}: {e}") from None
    if not isinstance(out, dict):
        raise ConfigError(f"config file {p}: expected an object of tables, got {type(out).__name__}")
    return out


def service_config_from_dict(d: dict[str, Any]) -> ServiceConfig:
    """Build a :class:`ServiceConfig` from the tables ``zenoh``, ``service``, ``limits``, ``planner``."""
    check_keys(d, ("zenoh", "service", "limits", "planner", "wholebody"), "")
    try:
        z = ZenohConfig.from_dict(d.get("zenoh", {}), base=ZenohConfig.service_default())
    except ValueError as e:
        raise ConfigError(str(e)) from None
    service = dict(d.get("service", {}))
    if "robots" in service:
        service["robots"] = tuple(service["robots"])
    check_keys(
        service, {f.name for f in fields(ServiceConfig)} - {"zenoh", "limits", "planner", "wholebody"}, "service"
    )
    limits = from_dict(Limits, d.get("limits", {}), "limits")
    return ServiceConfig(
        zenoh=z, limits=limits, planner=dict(d.get("planner", {})), wholebody=dict(d.get("wholebody", {})), **service
    )


def apply_overrides(
    cfg: ServiceConfig,
    *,
    robots: list[str] | None = None,
    listen: list[str] | None = None,
    connect: list[str] | None = None,
    mode: Mode | None = None,
    workers: int | None = None,
    worker_processes: bool | None = None,
) -> ServiceConfig:
    """Apply command-line flags on top of a file configuration (a flag given replaces the file value)."""
    z = cfg.zenoh
    try:
        if mode is not None:
            z = replace(z, mode=mode)
            if mode == "client" and listen is None:
                z = replace(z, listen=())  # a client does not listen
        if listen is not None:
            z = replace(z, listen=tuple(listen))
        if connect is not None:
            z = replace(z, connect=tuple(connect))
    except ValueError as e:
        raise ConfigError(str(e)) from None
    cfg = replace(cfg, zenoh=z)
    if robots is not None:
        cfg = replace(cfg, robots=tuple(robots))
    if workers is not None:
        cfg = replace(cfg, workers=workers)
    if worker_processes is not None:
        cfg = replace(cfg, worker_processes=worker_processes)
    return cfg


# ---------------------------------------------------------------- structured logs


class JsonFormatter(logging.Formatter):
    """One JSON object per line: ``ts`` [s, UNIX], ``level``, ``logger``, ``event`` and the record's ``fields``."""

    def format(self, record: logging.LogRecord) -> str:
        out: dict[str, Any] = {
            "ts": round(record.created, 6),
            "level": record.levelname,
            "logger": record.name,
            "event": record.getMessage(),
        }
        out.update(getattr(record, "fields", {}))
        if record.exc_info:
            out["exception"] = self.formatException(record.exc_info)
        return json.dumps(out, default=str)


def setup_logging(level: str = "INFO") -> None:
    """Send the ``stepopt`` loggers to stderr as JSON lines."""
    handler = logging.StreamHandler(sys.stderr)
    handler.setFormatter(JsonFormatter())
    logger = logging.getLogger("stepopt")
    logger.handlers[:] = [handler]
    logger.setLevel(level.upper())
    logger.propagate = False


@contextlib.contextmanager
def stop_on_signals() -> Iterator[threading.Event]:
    """An event set by SIGINT or SIGTERM while the block runs; the previous handlers come back after."""
    stop = threading.Event()
    previous = {s: signal.signal(s, lambda *_: stop.set()) for s in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield stop
    finally:
        for s, h in previous.items():
            signal.signal(s, h)
