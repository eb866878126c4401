"""Worker processes of the planner service: plan requests solved in parallel.

CasADi keeps Python's GIL while it solves, so worker *threads* interleave but never
run two solves at once. With ``service.worker_processes = true`` each worker is a
process of its own (``multiprocessing``, spawn), holding the warm-start states of
the clients it serves and one :class:`~stepopt.planner.SolverCache`:

    service thread i ──(robot prefix, payload, source client)──▶ process i
                     ◀──────────────── Outcome ───────────────────

A client sticks to the process that served it first (its warm start lives there);
new clients go to the process with the fewest. A process that dies (a crash in a
solver) is answered ``internal`` for the request it held and started again; its
clients then plan cold once.
"""

from __future__ import annotations

import logging
import multiprocessing as mp
import threading
from dataclasses import dataclass, field
from multiprocessing.connection import Connection
from typing import Any

from services.protocol import ErrorCode, Limits, ProtocolError

log = logging.getLogger("stepopt.service.workers")

_READY_TIMEOUT_S = 300.0
"""How long a new worker process may take to import and build its first solvers [s]."""


@dataclass(frozen=True)
class WorkerSetup:
    """What a worker process needs to serve requests (pickled to the child).

    Attributes:
        planner: Options of :class:`stepopt.planner.PlannerConfig` (``from_dict`` form).
        limits: Request size limits.
        max_clients: Warm-start states kept per robot.
        default_timeout_ms: Solve deadline of a request without ``timeout_ms`` [ms].
        log_level: Logging level of the child.
        robot_config: Robot model of hand-goal plans (``None``: the bundled one).
        wholebody: Options of :class:`stepopt.wholebody.WholeBodyConfig` (``from_dict`` form).
    """

    planner: dict[str, Any]
    limits: Limits
    max_clients: int
    default_timeout_ms: float
    log_level: str
    robot_config: str | None = None
    wholebody: dict[str, Any] = field(default_factory=dict)


def _child_main(conn: Connection, setup: WorkerSetup) -> None:
    """Worker process: answer ``(prefix, payload, source_client)`` with an Outcome until ``None``."""
    from services.config import setup_logging, wholebody_config
    from services.requests import PlannerPool, handle_plan_request
    from stepopt.planner import PlannerConfig, SolverCache, default_terms
    from stepopt.planning import GoalPlanner

    setup_logging(setup.log_level)
    cache = SolverCache(PlannerConfig.from_dict(setup.planner))
    cache.prepare(default_terms(cache.config))  # the service compiled the library before: this loads it
    wholebody: list[Any] = []  # this process's WholeBodySolverCache, made with the first planner

    def make() -> GoalPlanner:
        if not wholebody:
            from stepopt.wholebody import WholeBodyConfig, WholeBodySolverCache

            wb = wholebody_config(setup.planner, setup.wholebody, setup.robot_config)
            wholebody.append(WholeBodySolverCache.beside(wb or WholeBodyConfig(), cache))
        return GoalPlanner(cache.config, cache, wholebody_solvers=wholebody[0])

    pools: dict[str, PlannerPool] = {}
    conn.send("ready")
    warm_up = cache.config.global_search  # the global fallback's lattice and tables: built after the first reply
    while True:
        try:
            msg = conn.recv()
        except (EOFError, KeyboardInterrupt):
            return
        if msg is None:
            return
        prefix, payload, source_client = msg
        pool = pools.get(prefix)
        if pool is None:
            pool = pools[prefix] = PlannerPool(make, setup.max_clients)
        conn.send(handle_plan_request(pool, payload, source_client, setup.limits, setup.default_timeout_ms))
        if warm_up:  # while the worker waits for its next request (the first one never waits for it)
            from stepopt.planner.global_seed import GlobalSeeder

            threading.Thread(target=GlobalSeeder(cache.config).prepare, name="search-tables", daemon=True).start()
            warm_up = False


class WorkerDied(RuntimeError):
    """The worker process exited while it held a request."""


class WorkerProcess:
    """One worker process and the pipe to it; used by one service thread at a time."""

    def __init__(self, index: int, setup: WorkerSetup) -> None:
        self.index = index
        self._setup = setup
        self._ctx = mp.get_context("spawn")
        self._proc: Any = None
        self._conn: Connection | None = None
        self.clients = 0
        """Clients assigned to this process (for the least-loaded choice)."""
        self.generation = 0
        """Incremented at every (re)start: assignments of an older generation are stale."""

    def start(self) -> None:
        """Spawn the process and wait until it is ready.

        Raises:
            RuntimeError: it did not get ready within :data:`_READY_TIMEOUT_S`.
        """
        parent, child = self._ctx.Pipe()
        self._proc = self._ctx.Process(
            target=_child_main, args=(child, self._setup), name=f"stepopt-planner-worker-{self.index}", daemon=True
        )
        self._proc.start()
        child.close()
        self._conn = parent
        if not parent.poll(_READY_TIMEOUT_S) or parent.recv() != "ready":
            self.stop()
            raise RuntimeError(f"planner worker process {self.index} did not start")
        self.generation += 1
        self.clients = 0

    def call(self, prefix: str, payload: bytes, source_client: str) -> Any:
        """Send one request and wait for its Outcome.

        Raises:
            WorkerDied: the process exited before answering (it is started again).
        """
        if self._proc is None or not self._proc.is_alive():  # died while idle: nothing was lost
            log.warning("worker process was dead; restarting it", extra={"fields": {"worker": self.index}})
            self._restart()
        assert self._conn is not None
        try:
            self._conn.send((prefix, payload, source_client))
            return self._conn.recv()
        except (EOFError, OSError, BrokenPipeError):
            code = self._proc.exitcode if self._proc is not None else None
            log.error("worker process died", extra={"fields": {"worker": self.index, "exitcode": code}})
            self._restart()
            raise WorkerDied(
                f"planner worker process {self.index} exited (code {code}) while solving; "
                "it was restarted and its clients' warm starts are lost"
            ) from None

    def _restart(self) -> None:
        try:
            self.stop(timeout_s=1.0)
        finally:
            self.start()

    def stop(self, timeout_s: float = 10.0) -> None:
        """Ask the process to exit; kill it if it does not within ``timeout_s``."""
        if self._conn is not None:
            try:
                self._conn.send(None)
            except (OSError, BrokenPipeError):
                pass
        if self._proc is not None:
            self._proc.join(timeout_s)
            if self._proc.is_alive():
                self._proc.kill()
                self._proc.join(5.0)
        if self._conn is not None:
            self._conn.close()
        self._proc = self._conn = None

    @property
    def pid(self) -> int | None:
        return None if self._proc is None else self._proc.pid


class Affinity:
    """Which worker serves a client: the first one that did, as long as it has not restarted."""

    def __init__(self, workers: list[WorkerProcess]) -> None:
        self._workers = workers
        self._lock = threading.Lock()
        self._of: dict[tuple[str, str], tuple[int, int]] = {}

    def worker_for(self, prefix: str, client: str) -> WorkerProcess:
        """The worker of ``(prefix, client)``; a new client gets the one with the fewest clients."""
        key = (prefix, client)
        with self._lock:
            got = self._of.get(key)
            if got is not None and self._workers[got[0]].generation == got[1]:
                return self._workers[got[0]]
            w = min(self._workers, key=lambda w: w.clients)
            w.clients += 1
            self._of[key] = (w.index, w.generation)
            return w


def worker_died_error(e: WorkerDied, request_id: str | None) -> dict[str, Any]:
    """The ``internal`` error reply of a request whose worker died."""
    return ProtocolError(ErrorCode.INTERNAL, str(e), "", request_id).to_json()
