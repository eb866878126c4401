"""``stepopt serve planner``: the planner (footsteps for stance goals, whole body for hand goals) as a Zenoh service.

Per robot prefix (``stepopt`` or ``stepopt/<robot>``) the service declares

* queryable ``<prefix>/plan``: a :class:`~services.protocol.PlanRequest` is answered
  with the plan (format v1 + ``request_id``) or an error reply
  ``{"error": {"code", "message", "field"}}``;
* subscriber ``<prefix>/target``: each :class:`~services.protocol.TargetUpdate` is
  replanned warm and the result is put on ``<prefix>/plan/current``; updates that
  arrive during a solve coalesce (only the newest is solved);
* liveliness token ``<prefix>/alive/planner``, once all of the above are declared.

Concurrency: at most ``workers`` queries are solved at once (threads, or worker
processes with ``worker_processes``: :mod:`services.workers`); one more is answered
``overloaded`` immediately by the queryable's callback. Each client (``client_id``, by
default its Zenoh id) keeps its own warm-start state, per robot; the footstep NLPs are
shared by all. Request handling itself is in :mod:`services.requests`, the target
stream in :mod:`services.stream`. Shutdown (SIGINT/SIGTERM) withdraws the token first,
answers the queries in flight, then closes the session.
"""

from __future__ import annotations

import argparse
import functools
import logging
import queue
import threading
import time
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import zenoh

from services.compile_worker import ChildProcessCompiler
from services.config import (
    ConfigError,
    ServiceConfig,
    apply_overrides,
    read_config_file,
    service_config_from_dict,
    setup_logging,
    stop_on_signals,
    wholebody_config,
)
from services.protocol import ErrorCode, Keys, ProtocolError, encode
from services.requests import (
    Outcome,
    PlannerPool,
    handle_plan_request,
    peek_client_id,
    peek_request_id,
)
from services.stream import TargetStream
from services.workers import Affinity, WorkerDied, WorkerProcess, WorkerSetup, worker_died_error
from stepopt.errors import SceneError
from stepopt.planner import PlannerConfig, SolverCache, default_terms
from stepopt.planning import GoalPlanner

if TYPE_CHECKING:
    from services.recording import PlannerRecording
    from stepopt.wholebody import WholeBodySolverCache
from services.zenoh_session import open_session
from stepopt.scene import parse_scene

log = logging.getLogger("stepopt.service.planner")

JSON = zenoh.Encoding.APPLICATION_JSON


# ---------------------------------------------------------------- the service


@dataclass
class _Robot:
    keys: Keys
    pool: PlannerPool
    stream: TargetStream
    entities: list[Any]


_Item = tuple[_Robot, zenoh.Query, float] | None
"""An admitted query (it holds a worker slot), its robot and receipt time [perf_counter s]; None stops."""


def _publish(publisher: Any, msg: dict[str, Any]) -> None:
    """Put ``msg`` (JSON) on ``publisher``."""
    publisher.put(encode(msg))


class PlannerService:
    """The planner service: one Zenoh session, one set of keys per robot prefix.

    Usage::

        with PlannerService(ServiceConfig()) as service:   # start() ... stop()
            ...
    """

    def __init__(self, config: ServiceConfig, recording: PlannerRecording | None = None) -> None:
        self.config = config
        self.recording = recording
        """Records every query answered (request, reply, solve stats), when given (``--record``)."""
        self._planner_config = PlannerConfig.from_dict(config.planner, "planner")
        self._solver_cache = SolverCache(
            self._planner_config,
            ChildProcessCompiler(
                on_error=lambda why: log.error(
                    "compiling the footstep NLP failed; serving uncompiled", extra={"fields": {"reason": why}}
                )
            ),
        )
        self._wholebody_cache: WholeBodySolverCache | None = None  # made on the first hand goal's planner
        self._session: zenoh.Session | None = None
        self._robots: list[_Robot] = []
        self._tokens: list[Any] = []
        self._slots = threading.BoundedSemaphore(config.workers)
        self._threads: list[threading.Thread] = []
        self._processes: list[WorkerProcess] = []
        self._affinity: Affinity | None = None
        self._inboxes: list[queue.SimpleQueue[_Item]] = []
        """Thread workers: one inbox for all; process workers: one per process."""
        self._draining = False
        self._stopped = threading.Event()

    def make_planner(self) -> GoalPlanner:
        """A fresh planner (one warm-start state): footsteps for stance goals, whole body for hand goals.

        Every planner of the service shares the footstep and whole-body NLPs built so far.
        """
        if self._wholebody_cache is None:
            from stepopt.wholebody import WholeBodyConfig, WholeBodySolverCache

            wb = wholebody_config(self.config.planner, self.config.wholebody, self.config.robot_config)
            self._wholebody_cache = WholeBodySolverCache.beside(wb or WholeBodyConfig(), self._solver_cache)
        return GoalPlanner(self._planner_config, self._solver_cache, wholebody_solvers=self._wholebody_cache)

    # -- lifecycle

    def start(self) -> None:
        """Open the session, declare queryables and subscribers, then the liveliness tokens.

        Raises:
            ConnectionError: the session cannot be opened (port in use, no router).
            ConfigError: the stream scene file is unreadable or invalid.
        """
        base_scene = self._load_stream_scene()
        self._prepare()
        self._start_workers()
        try:
            self._session = open_session(self.config.zenoh)
        except Exception:
            self._stop_workers()
            raise
        names: tuple[str | None, ...] = self.config.robots or (None,)
        for name in names:
            keys = Keys(name)
            pub = self._session.declare_publisher(
                keys.plan_current, encoding=JSON, congestion_control=zenoh.CongestionControl.BLOCK
            )
            stream = TargetStream(
                keys, self.make_planner(), functools.partial(_publish, pub), self.config.limits, base_scene
            )
            robot = _Robot(keys, PlannerPool(self.make_planner, self.config.max_clients), stream, [])
            # The queryable's callback admits or refuses on Zenoh's thread and hands admitted
            # queries to the workers (a FIFO channel polled by Python threads costs ~0.1 ms more).
            robot.entities += [
                pub,
                self._session.declare_queryable(keys.plan, functools.partial(self._admit, robot)),
                self._session.declare_subscriber(keys.target, stream.on_sample),
            ]
            stream.start()
            self._robots.append(robot)
        for robot in self._robots:
            self._tokens.append(self._session.liveliness().declare_token(robot.keys.alive("planner")))
        log.info(
            "ready",
            extra={
                "fields": {
                    "robots": [r.keys.prefix for r in self._robots],
                    "mode": self.config.zenoh.mode,
                    "listen": list(self.config.zenoh.listen),
                    "connect": list(self.config.zenoh.connect),
                    "workers": self.config.workers,
                    "worker_processes": [w.pid for w in self._processes],
                    "zid": str(self._session.zid()),
                }
            },
        )

    def _prepare(self) -> None:
        """Load (or, once per machine and config, compile in a child process) the footstep NLP before
        the first query: no request pays a build, and worker processes load the same library."""
        t0 = time.perf_counter()
        built = self._solver_cache.prepare(default_terms(self._planner_config), progress=log.info)
        log.info("footstep NLP ready", extra={"fields": {"built": built, "s": round(time.perf_counter() - t0, 3)}})

    def _start_workers(self) -> None:
        """Worker threads, and their processes when ``worker_processes`` is set (ready before any query)."""
        n = self.config.workers
        if self.config.worker_processes:
            setup = WorkerSetup(
                self.config.planner,
                self.config.limits,
                self.config.max_clients,
                self.config.default_timeout_ms,
                self.config.log_level,
                self.config.robot_config,
                self.config.wholebody,
            )
            self._processes = [WorkerProcess(i, setup) for i in range(n)]
            for w in self._processes:
                w.start()
            self._affinity = Affinity(self._processes)
            self._inboxes = [queue.SimpleQueue() for _ in range(n)]
            targets: list[tuple[queue.SimpleQueue[_Item], WorkerProcess | None]] = [
                (self._inboxes[i], self._processes[i]) for i in range(n)
            ]
        else:
            self._inboxes = [queue.SimpleQueue()]
            targets = [(self._inboxes[0], None)] * n
        for i, (inbox, worker) in enumerate(targets):
            t = threading.Thread(target=self._work, args=(inbox, worker), name=f"plan-worker:{i}", daemon=True)
            t.start()
            self._threads.append(t)

    def _stop_workers(self) -> None:
        for inbox in self._inboxes:
            for _ in range(self.config.workers):
                inbox.put(None)  # stop marks (extra ones are never read)
        for w in self._processes:
            w.stop()

    def stop(self, drain_timeout_s: float = 10.0) -> None:
        """Withdraw the tokens, answer the queries in flight, stop the streams, close the session."""
        if self._session is None or self._stopped.is_set():
            self._stopped.set()
            return
        for token in self._tokens:
            token.undeclare()
        self._draining = True  # from now on new queries are answered "overloaded: shutting down"
        deadline = time.monotonic() + drain_timeout_s
        held = 0
        while held < self.config.workers and self._slots.acquire(timeout=max(deadline - time.monotonic(), 0.0)):
            held += 1  # every slot held: no query is being solved any more
        for robot in self._robots:
            robot.stream.stop(max(deadline - time.monotonic(), 0.1))
        for robot in self._robots:
            for entity in robot.entities:
                entity.undeclare()
        self._stop_workers()
        for t in self._threads:
            t.join(max(deadline - time.monotonic(), 0.1))
        self._session.close()
        log.info(
            "stopped",
            extra={"fields": {"robots": [r.keys.prefix for r in self._robots], "drained": held == self.config.workers}},
        )
        self._stopped.set()

    def wait(self, timeout_s: float | None = None) -> bool:
        """Block until :meth:`stop` has completed; return whether it has."""
        return self._stopped.wait(timeout_s)

    def __enter__(self) -> PlannerService:
        self.start()
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()

    def _load_stream_scene(self) -> dict[str, Any] | None:
        path = self.config.stream_scene
        if path is None:
            return None
        d = read_config_file(path)
        try:
            parse_scene(d)
        except SceneError as e:
            raise ConfigError(f"service.stream_scene {path}: {e}") from None
        return d

    # -- queries

    def _admit(self, robot: _Robot, query: zenoh.Query) -> None:
        """Queryable callback (Zenoh's thread): take a worker slot and hand the query over, or refuse at once."""
        t_recv = time.perf_counter()
        if self._draining or not self._slots.acquire(blocking=False):
            self._refuse(robot, query, t_recv)
            return
        inbox = self._inboxes[0]
        if self._affinity is not None:  # the process holding this client's warm start
            payload = query.payload.to_bytes() if query.payload is not None else b""
            client = peek_client_id(payload) or _source_client(query)
            inbox = self._inboxes[self._affinity.worker_for(robot.keys.prefix, client).index]
        inbox.put((robot, query, t_recv))

    def _work(self, inbox: queue.SimpleQueue[_Item], worker: WorkerProcess | None) -> None:
        """Worker thread: serve the admitted queries of ``inbox`` (in ``worker`` if given) until a stop mark."""
        while (item := inbox.get()) is not None:
            robot, query, t_recv = item
            slot = _Slot(self._slots)
            try:
                self._serve(robot, query, t_recv, slot, worker)
            finally:
                slot.release()

    def _refuse(self, robot: _Robot, query: zenoh.Query, t_recv: float) -> None:
        reason = (
            "service is shutting down" if self._draining else f"all {self.config.workers} workers are busy; retry later"
        )
        payload = query.payload.to_bytes() if query.payload is not None else b""
        err = ProtocolError(ErrorCode.OVERLOADED, reason, "", peek_request_id(payload))
        t_sent = time.perf_counter()
        with query:
            query.reply_err(encode(err.to_json()), encoding=JSON)
        if self.recording is not None:
            self.recording.service_call(payload, err.to_json(), t_recv, peek_client_id(payload), t_sent)
        self._log_request(robot, err.request_id, len(payload), t_recv, t_recv, None, err.code)

    def _serve(
        self, robot: _Robot, query: zenoh.Query, t_recv: float, slot: _Slot, worker: WorkerProcess | None
    ) -> None:
        """Solve (here or in ``worker``) and reply; always finalizes the query.

        The worker slot is freed as soon as the solve is over, before the reply is sent:
        a client that sends its next request on receipt of a reply finds it free.
        """
        t_start = time.perf_counter()
        payload = b""
        source: str | None = None
        t_sent: float | None = None  # stamped before the reply goes out: its client cannot have asked again yet
        out = Outcome(None, None, None)
        try:
            payload = query.payload.to_bytes() if query.payload is not None else b""
            source = _source_client(query)
            if worker is None:
                out = handle_plan_request(
                    robot.pool, payload, source, self.config.limits, self.config.default_timeout_ms, solved=slot.release
                )
            else:
                try:
                    out = worker.call(robot.keys.prefix, payload, source)
                    if out.body is not None:
                        out.body["service"]["worker"] = worker.index
                except WorkerDied as e:
                    rid = peek_request_id(payload)
                    out = Outcome(None, worker_died_error(e, rid), rid)
                finally:
                    slot.release()
            t_sent = time.perf_counter()
            if out.body is not None:
                out.body["service"]["handled_ms"] = (time.perf_counter() - t_recv) * 1e3
                query.reply(robot.keys.plan, encode(out.body), encoding=JSON)
            else:
                query.reply_err(encode(out.error or {}), encoding=JSON)
        except Exception as e:
            log.exception("internal error", extra={"fields": {"request_id": out.request_id}})
            err = ProtocolError(ErrorCode.INTERNAL, f"{type(e).__name__}: {e}", "", out.request_id)
            out = Outcome(None, err.to_json(), out.request_id)
            t_sent = time.perf_counter()
            query.reply_err(encode(err.to_json()), encoding=JSON)
        finally:
            query.drop()
        if self.recording is not None:
            self.recording.service_call(
                payload, out.body if out.body is not None else (out.error or {}), t_recv, out.client or source, t_sent
            )
        self._log_request(
            robot, out.request_id, len(payload), t_recv, t_start, out.solve_ms, out.code, out.field, out.client
        )

    def _log_request(
        self,
        robot: _Robot,
        request_id: str | None,
        size: int,
        t_recv: float,
        t_start: float,
        solve_ms: float | None,
        code: str | None,
        field: str = "",
        client: str | None = None,
    ) -> None:
        now = time.perf_counter()
        fields: dict[str, Any] = {
            "robot": robot.keys.robot,
            "request_id": request_id,
            "client": client,
            "bytes": size,
            "status": "ok" if code is None else "error",
            "code": code,
            "solve_ms": solve_ms,
            "queue_ms": round((t_start - t_recv) * 1e3, 3),
            "total_ms": round((now - t_recv) * 1e3, 3),
        }
        if field:
            fields["field"] = field
        log.info("plan", extra={"fields": fields})


class _Slot:
    """One acquired worker slot, released at most once."""

    def __init__(self, semaphore: threading.BoundedSemaphore) -> None:
        self._semaphore: threading.BoundedSemaphore | None = semaphore

    def release(self) -> None:
        if self._semaphore is not None:
            self._semaphore.release()
            self._semaphore = None


def _source_client(query: zenoh.Query) -> str:
    """Client id of a request without ``client_id``: the querier's Zenoh id when known."""
    try:
        info = query.source_info
        if info is not None and info.source_id is not None:
            return str(info.source_id.zid)
    except Exception:
        pass
    return "anonymous"


# ---------------------------------------------------------------- command line


def build_parser() -> argparse.ArgumentParser:
    from services.commands.common import ROBOT_HELP
    from services.commands.output import Parser
    from services.commands.query import add_prefix_option

    p = Parser(
        prog="stepopt serve planner",
        description=(__doc__ or "").split("\n\n")[0] + " Logs are JSON lines "
        "on stderr; it runs until Ctrl-C or SIGTERM, answering the queries in flight before it stops.",
        epilog=(
            "exit codes:\n  0    stopped cleanly (SIGINT, SIGTERM)\n"
            "  2    bad configuration (a JSON log line 'bad configuration' says what)\n"
            "  3    the Zenoh session cannot be opened (port in use, no router)\n"
            "  4    the --record file cannot be written\n\n"
            "examples:\n  stepopt serve planner                      # loopback tcp/127.0.0.1:7447\n"
            "  stepopt serve planner --processes --workers 2 --prefix hrp2a\n"
            "  stepopt serve planner --robot-config kid.robot.toml --planner-config kid.planner.toml\n"
            "  stepopt serve planner --record planner.mcap   # then: stepopt replay planner.mcap\n"
            "configuration file: docs/service_config.md; protocol: docs/protocol.md"
        ),
    )
    p.add_argument(
        "--config",
        metavar="FILE",
        help="service configuration, TOML, JSON5 or JSON: tables [zenoh], [service], [limits], [planner], "
        "[wholebody]; format in docs/service_config.md. Flags override it",
    )
    add_prefix_option(p, many=True)
    p.add_argument(
        "--listen",
        metavar="EP",
        action="append",
        help="listen endpoint (default tcp/127.0.0.1:7447); repeat for several",
    )
    p.add_argument("--connect", metavar="EP", action="append", help="connect endpoint, e.g. tcp/10.0.0.1:7447")
    p.add_argument("--mode", choices=("peer", "client"), help="Zenoh mode (default peer; client: through a router)")
    p.add_argument(
        "--workers",
        type=int,
        metavar="N",
        help="queries solved at once (default 2); one more is answered 'overloaded' at once",
    )
    p.add_argument(
        "--processes",
        action="store_true",
        default=None,
        help="solve in worker processes, in parallel (default: threads; CasADi holds the GIL)",
    )
    p.add_argument(
        "--stream-scene",
        metavar="SCENE.json",
        help="base scene of the target stream (stepopt/target updates then need only a goal)",
    )
    p.add_argument(
        "--robot-config",
        metavar="FILE.robot.toml",
        help=ROBOT_HELP.split(". Scenes")[0]
        + " (hand goals; footstep plans use the sole size the request's scene gives)",
    )
    p.add_argument(
        "--planner-config",
        metavar="PLANNER.toml",
        help="planner parameters as for stepopt plan --config: PlannerConfig options and an optional "
        "[wholebody] table (replaces the [planner] and [wholebody] tables of --config)",
    )
    p.add_argument(
        "--log-level",
        default=None,
        choices=("DEBUG", "INFO", "WARNING", "ERROR"),
        type=str.upper,
        help="log level (default INFO)",
    )
    from services.recording import add_record_option

    add_record_option(p, "every query answered: request, reply, solve stats, footsteps; closed on Ctrl-C/SIGTERM")
    from services.recording import add_live_options

    add_live_options(p)
    return p


def load_config(args: argparse.Namespace) -> ServiceConfig:
    """File (if any) then flags."""
    from dataclasses import replace

    from services.commands.query import prefix_of

    cfg = service_config_from_dict(read_config_file(args.config)) if args.config else ServiceConfig()
    cfg = apply_overrides(
        cfg,
        robots=prefix_of(args),
        listen=args.listen,
        connect=args.connect,
        mode=args.mode,
        workers=args.workers,
        worker_processes=args.processes,
    )
    if args.stream_scene is not None or args.log_level is not None:
        cfg = replace(
            cfg, stream_scene=args.stream_scene or cfg.stream_scene, log_level=args.log_level or cfg.log_level
        )
    if args.planner_config is not None:
        from stepopt.config import read_toml

        table = read_toml(args.planner_config)
        wholebody = table.pop("wholebody", {})
        cfg = replace(cfg, planner=table, wholebody=wholebody)
    if args.robot_config is not None:
        from stepopt.robot import RobotModelError, load_robot

        try:
            load_robot(args.robot_config)  # refuse a bad robot at start, not at the first hand goal
        except RobotModelError as e:
            raise ConfigError(f"--robot-config: {e}") from None
        cfg = replace(cfg, robot_config=str(args.robot_config))
    wholebody_config(cfg.planner, cfg.wholebody, cfg.robot_config)  # unknown options fail here
    return cfg


def main(argv: list[str] | None = None) -> int:
    """Run the planner service until SIGINT or SIGTERM. Exit 0 on a clean stop, 2 on a bad configuration,
    3 if the session cannot be opened."""
    args = build_parser().parse_args(argv)
    try:
        cfg = load_config(args)
        setup_logging(cfg.log_level)
        service = PlannerService(cfg)
    except ConfigError as e:
        setup_logging("INFO")
        log.error("bad configuration", extra={"fields": {"message": str(e)}})
        return 2
    from services.commands.output import CommandError, report_exception
    from services.recording import open_live, service_recording
    from stepopt.record.errors import RecordingError

    try:
        live = open_live(args)  # exit 2 (no foxglove-sdk, a bad option) or 4 (the port taken): one JSON line
    except CommandError as e:
        return report_exception(e)
    if live is not None:
        log.info("live view", extra={"fields": {"url": live.url, "subprotocol": "foxglove.sdk.v1"}})
    with stop_on_signals() as stop:
        try:
            with service_recording(args.record, cfg, live) as recording:
                service.recording = recording
                try:
                    service.start()
                except (ConnectionError, ConfigError) as e:
                    log.error("cannot start", extra={"fields": {"message": str(e)}})
                    service.stop()
                    return 3
                stop.wait()
                log.info("stopping", extra={"fields": {}})
                service.stop()
                return 0
        except RecordingError as e:
            log.error("cannot record", extra={"fields": {"message": str(e)}})
            service.stop()
            return 4


if __name__ == "__main__":
    raise SystemExit(main())
