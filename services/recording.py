"""Recording sessions in stepopt's processes: the wire protocol's side of :mod:`stepopt.record`.

The library (:mod:`stepopt.record`) writes, reads, checks and draws sessions; it does not
know the wire protocol. This module does:

- :func:`protocol_schemas`: the schemas a recorder of plan requests and replies embeds
  (``stepopt.PlanRequest`` and ``stepopt.PlanReply`` reference the protocol's);
- :func:`plan_request_message`, :func:`plan_reply_message`, :func:`error_reply_message`:
  a planning call as its wire payloads (what the planner service receives and sends);
- :class:`PlannerRecording`: one planning call -> ``/stepopt/plan/request``, ``/reply``,
  ``/stats`` and ``/stepopt/viz/footsteps``; the planner service calls
  :meth:`PlannerRecording.service_call` for every query it answers (Zenoh subscribers do not
  see queries, so the service records its own);
- :class:`RecordingPlanner`: a planner in this process whose calls are recorded (``stepopt
  simulate --inprocess --record``);
- :func:`open_recording`: a :class:`~stepopt.record.writer.Recorder` with the protocol's
  schemas and the ``stepopt`` loggers forwarded to ``/stepopt/log``;
- :class:`TimeMap` and :func:`merge_session`: a planner child's session merged into the
  simulation's, its wall-clock times mapped onto the walk's clock.

The recorded config (``config.json``) follows one convention, read back by replay
(:mod:`services.replay`): ``planner`` and ``wholebody`` are the options as given
(``PlannerConfig.from_dict`` / ``WholeBodyConfig.from_dict`` form, empty for the defaults),
``robot_config`` the robot file of hand-goal plans (or ``None``), and ``planner_resolved``
the complete :class:`~stepopt.planner.PlannerConfig` the process ran with (for reading only).
"""

from __future__ import annotations

import argparse
import bisect
import itertools
import logging
import threading
import time
from collections.abc import Callable, Iterable, Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import asdict
from pathlib import Path
from typing import Any

import orjson
from referencing import Registry

from services.protocol import ErrorCode, PlanRequest, ProtocolError, error_message, plan_reply
from services.protocol.schemas import registry
from stepopt.errors import InfeasibleError, SceneError, StepoptError
from stepopt.footsteps.step import Footstep
from stepopt.planner.plan import Plan
from stepopt.record import topics as T
from stepopt.record.convert.plans import reply_footsteps_scene, reply_status, solve_stats_message
from stepopt.record.errors import RecordingError
from stepopt.record.loghandler import RecorderLogHandler
from stepopt.record.reader import open_session
from stepopt.record.session import SessionInfo
from stepopt.record.writer import LiveTee, Recorder, RecorderParams
from stepopt.scene import Scene

log = logging.getLogger("stepopt.service.recording")

PLANNER_TOPICS = (T.PLAN_REQUEST, T.PLAN_REPLY, T.SOLVE_STATS, T.FOOTSTEPS, T.LOG)
"""The topics a planner records."""
CONTROLLER_TOPICS = (T.ROBOT_STATE, T.TF, T.COM_ZMP, T.OBSTACLES, T.ROBOT_LINKS, T.EXECUTED, T.EXECUTED_STEPS, T.LOG)
"""The topics :class:`stepopt.record.simulation.WalkRecording` records."""

LOGGER = "stepopt"
"""The logger whose records a recording process forwards to ``/stepopt/log`` (every stepopt logger)."""


def protocol_schemas() -> Registry:
    """The wire protocol's schemas and the library's formats: what the recorded plan request and reply reference."""
    return registry()


# ---------------------------------------------------------------- wire payloads


def plan_request_message(
    scene: Scene | Mapping[str, Any],
    committed: Sequence[Footstep],
    request_id: str,
    *,
    client_id: str | None = None,
    timeout_ms: float | None = None,
) -> dict[str, Any]:
    """The request ``plan(scene, committed)`` as its wire payload (protocol v1), with ``request_id``.

    ``scene`` is a :class:`~stepopt.scene.Scene` or already its JSON (format v1).
    """
    scene_json = scene.to_json() if isinstance(scene, Scene) else dict(scene)
    return PlanRequest(scene_json, tuple(s.to_json() for s in committed), request_id, client_id, timeout_ms).to_json()


def plan_reply_message(plan: Plan, request_id: str, plan_ms: float | None = None) -> dict[str, Any]:
    """The OK reply carrying ``plan`` (format v1) for ``request_id``; ``plan_ms`` [ms] the call's wall time."""
    return plan_reply(plan.to_json(), request_id, plan_ms)


def error_code(error: StepoptError) -> str:
    """The protocol error code of a planning failure (as the planner service maps it)."""
    if isinstance(error, ProtocolError):
        return error.code
    if isinstance(error, SceneError):
        return ErrorCode.INVALID_REQUEST
    if isinstance(error, InfeasibleError):
        return ErrorCode.INFEASIBLE
    return ErrorCode.INTERNAL


def error_reply_message(error: StepoptError, request_id: str) -> dict[str, Any]:
    """The error reply for a failed planning call ``request_id``, as the planner service words it."""
    if isinstance(error, ProtocolError):
        return error_message(error.code, error.message, error.field, request_id)
    if isinstance(error, InfeasibleError):
        return error_message(ErrorCode.INFEASIBLE, error.reason, "", request_id)
    if isinstance(error, SceneError):
        field = error.field if error.field.startswith("committed") else f"scene.{error.field}"
        return error_message(ErrorCode.INVALID_REQUEST, error.message, field, request_id)
    return error_message(ErrorCode.INTERNAL, f"planner raised {type(error).__name__}: {error}", "", request_id)


# ---------------------------------------------------------------- planning calls


class PlannerRecording:
    """Records planning calls (thread-safe: the service's workers call it concurrently).

    Each call gives, at the request's and the reply's times: the request on
    ``/stepopt/plan/request``, the reply on ``/stepopt/plan/reply``, its solve stats on
    ``/stepopt/plan/stats`` and, for a plan, its footsteps on ``/stepopt/viz/footsteps``.
    A request without ``request_id`` gets ``<prefix>-<n>`` in both the recorded request and
    reply (the wire reply carried none), and the recorded request names the warm-start key
    the service used as its ``client_id``, so that replay plans it with the same warm start.

    A request the service could not read (``invalid_request``: not JSON, a malformed
    envelope or scene) is not a plan request of the session: only its stats are recorded
    and a warning goes to the log. A call that fails to record is logged, never raised:
    recording must not break planning.

    Attributes:
        calls: Calls recorded. seconds: Wall time spent recording them [s].
    """

    def __init__(self, recorder: Recorder, id_prefix: str = "unnamed") -> None:
        self.recorder = recorder
        self.id_prefix = id_prefix
        self._ids = itertools.count(1)
        self._lock = threading.Lock()
        self.calls = 0
        self.seconds = 0.0

    def call(
        self,
        request: Mapping[str, Any] | None,
        reply: Mapping[str, Any],
        t_request_ns: int,
        t_reply_ns: int,
        wall_ms: float,
        client_id: str | None = None,
    ) -> str:
        """Record one call; returns the request id recorded.

        Args:
            request: The request payload as decoded (``None`` if it could not be).
            reply: The reply payload sent (plan or error).
            t_request_ns, t_reply_ns: When it was received and answered, recorder clock [ns].
            wall_ms: Wall time of the call [ms] (the stats of an error).
            client_id: The warm-start key used, when the request named none.
        """
        c0 = time.perf_counter()
        try:
            rid = (request or {}).get("request_id") or reply.get("request_id")
            if not isinstance(rid, str) or not rid:
                rid = f"{self.id_prefix}-{next(self._ids)}"
            rec = self.recorder
            status = reply_status(reply)
            if request is None or status == ErrorCode.INVALID_REQUEST:
                log.warning(
                    "unreadable plan request not recorded",
                    extra={"fields": {"request_id": rid, "error": (reply.get("error") or {}).get("message", "")}},
                )
            else:
                req = dict(request)
                req["request_id"] = rid
                if client_id is not None and not req.get("client_id"):
                    req["client_id"] = client_id
                rec.log(T.PLAN_REQUEST, req, t_request_ns)
                rec.log(T.PLAN_REPLY, {**reply, "request_id": rid}, t_reply_ns)
            rec.log(T.SOLVE_STATS, solve_stats_message(t_reply_ns, rid, reply, wall_ms), t_reply_ns)
            if status == "ok":
                rec.log(T.FOOTSTEPS, reply_footsteps_scene(t_reply_ns, reply), t_reply_ns)
            return rid
        finally:
            with self._lock:
                self.calls += 1
                self.seconds += time.perf_counter() - c0

    def service_call(
        self,
        payload: bytes,
        reply: Mapping[str, Any],
        t_recv: float,
        client_id: str | None,
        t_sent: float | None = None,
    ) -> None:
        """What the planner service calls once a query is answered (never raises).

        Args:
            payload: The query payload as received.
            reply: The payload replied (plan, or error).
            t_recv: When the query arrived [``time.perf_counter()`` s].
            client_id: The warm-start key used (the request's ``client_id`` or the querier's id).
            t_sent: When the reply was sent [``time.perf_counter()`` s] (default: now). Concurrent
                workers may record in another order than they replied: the times say when.
        """
        try:
            now_ns, now = self.recorder.now(), time.perf_counter()
            sent = now if t_sent is None else t_sent
            t_request = now_ns - int((now - t_recv) * 1e9)
            t_reply = now_ns - int((now - sent) * 1e9)
            try:
                request = orjson.loads(payload)
            except orjson.JSONDecodeError:
                request = None
            wall_ms = (sent - t_recv) * 1e3
            self.call(request if isinstance(request, dict) else None, reply, t_request, t_reply, wall_ms, client_id)
        except Exception:
            log.exception("cannot record a plan request")


class RecordingPlanner:
    """A planner whose calls are recorded as the planner service would record them.

    Args:
        planner: Anything with ``plan(scene, committed) -> Plan`` (a :class:`~stepopt.planning.GoalPlanner`).
        recording: Where the calls go.
        client_id: The ``client_id`` of the recorded requests (one warm start: one planner).

    The request is stamped with the recorder's clock when the call starts, the reply that
    plus the call's wall time (on a simulation clock, which stands still while the loop
    waits for an in-process plan, the reply still comes after its request).
    """

    def __init__(self, planner: Any, recording: PlannerRecording, client_id: str = "inprocess") -> None:
        self.planner = planner
        self.recording = recording
        self.client_id = client_id
        self._n = itertools.count(1)

    def plan(self, scene: Scene, committed: list[Footstep] | None = None) -> Plan:
        rid = f"{self.client_id}-{next(self._n)}"
        t_ns = self.recording.recorder.now()
        request = plan_request_message(scene, committed or [], rid, client_id=self.client_id)
        t0 = time.perf_counter()
        try:
            plan: Plan = self.planner.plan(scene, committed)
        except StepoptError as exc:
            wall_ms = (time.perf_counter() - t0) * 1e3
            self.recording.call(request, error_reply_message(exc, rid), t_ns, t_ns + int(wall_ms * 1e6), wall_ms)
            raise
        wall_ms = (time.perf_counter() - t0) * 1e3
        self.recording.call(request, plan_reply_message(plan, rid, wall_ms), t_ns, t_ns + int(wall_ms * 1e6), wall_ms)
        return plan


# ---------------------------------------------------------------- sessions


def session_config(
    planner: Mapping[str, Any] | None = None,
    wholebody: Mapping[str, Any] | None = None,
    robot_config: str | None = None,
    resolved: Any = None,
    **extra: Any,
) -> dict[str, Any]:
    """The ``config.json`` of a session (module docstring): planner options as given, and ``extra`` entries.

    ``resolved`` is the :class:`~stepopt.planner.PlannerConfig` the process ran with (kept as ``planner_resolved``).
    """
    out: dict[str, Any] = {
        "planner": dict(planner or {}),
        "wholebody": dict(wholebody or {}),
        "robot_config": robot_config,
    }
    if resolved is not None:
        out["planner_resolved"] = asdict(resolved)
    out.update(extra)
    return out


def robot_name(robot: Any = None) -> str:
    """The robot of a session's metadata: the URDF's file stem (``hrp2like`` for the bundled model)."""
    if robot is None:
        return "hrp2like"
    return Path(str(robot.config.urdf_path)).stem


@contextmanager
def open_recording(
    path: str | Path,
    role: str,
    config: Mapping[str, Any],
    robot: str = "hrp2like",
    clock: Callable[[], int] = time.time_ns,
    params: RecorderParams = RecorderParams(),
    extra: Mapping[str, str] | None = None,
    forward_logs: bool = True,
    topics: Iterable[T.Topic] = PLANNER_TOPICS,
    live: LiveTee | None = None,
) -> Iterator[Recorder]:
    """A session being written to ``path``, closed (summary, CRCs) when the block ends, also on an error.

    Args:
        path: The ``.mcap`` file (replaced).
        role: Which process records (``planner``, ``simulate``, ``controller``, ``demo``, ``replay``).
        config: The ``config.json`` attachment (:func:`session_config`).
        robot: Robot name for the metadata.
        clock: The recorder's clock [ns] (wall time; a simulation gives ``t0 + walk time``).
        params: Chunking and queue limits.
        extra: More metadata strings.
        forward_logs: Forward the ``stepopt`` loggers' records (INFO and above) to ``/stepopt/log``.
        topics: Topics whose schemas are bundled at once (the first message of another costs a few ms).
        live: Also stream every message to this live view (:func:`open_live`; the caller closes it).

    Raises:
        RecordingError: the file cannot be created or finished.
    """
    info = SessionInfo.create(robot, config, role=role, extra=extra)
    recorder = Recorder(path, info, params, clock=clock, references=protocol_schemas(), live=live)
    try:
        recorder.prepare(topics)
    except BaseException:
        recorder.close()
        raise
    handler = RecorderLogHandler(recorder) if forward_logs else None
    logger = logging.getLogger(LOGGER)
    if handler is not None:
        logger.addHandler(handler)
    try:
        yield recorder
    finally:
        if handler is not None:
            logger.removeHandler(handler)
        recorder.close()


@contextmanager
def service_recording(path: str | Path | None, config: Any, live: Any = None) -> Iterator[PlannerRecording | None]:
    """The recording of ``stepopt serve planner --record`` (``None`` without a path).

    ``config`` is the :class:`~services.config.ServiceConfig`; its planner options go to ``config.json``.
    ``live`` (:func:`open_live`) also gets every message, and is closed with the recording.

    Raises:
        RecordingError: the file cannot be created.
    """
    try:
        with _service_recording(path, config, live) as recording:
            yield recording
    finally:
        if live is not None:
            live.close()


@contextmanager
def _service_recording(path: str | Path | None, config: Any, live: Any) -> Iterator[PlannerRecording | None]:
    if path is None:
        yield None
        return
    from stepopt.planner import PlannerConfig

    target = record_path(str(path))
    assert target is not None
    cfg = session_config(
        config.planner,
        config.wholebody,
        config.robot_config,
        resolved=PlannerConfig.from_dict(config.planner, "planner"),
        service={
            "robots": list(config.robots),
            "workers": config.workers,
            "worker_processes": config.worker_processes,
            "default_timeout_ms": config.default_timeout_ms,
        },
    )
    robot = "hrp2like" if config.robot_config is None else Path(config.robot_config).stem.split(".")[0]
    with open_recording(target, "planner", cfg, robot=robot, live=live) as recorder:
        yield PlannerRecording(recorder, id_prefix="planner")


def add_record_option(p: argparse.ArgumentParser | argparse._ArgumentGroup, what: str) -> None:
    """``--record FILE.mcap``."""
    p.add_argument(
        "--record",
        metavar="FILE.mcap",
        help=f"record the session to FILE.mcap ({what}); open it in Foxglove or Lichtblick with the "
        "layout docs/foxglove_layout.json (docs/recording.md)",
    )


def add_live_options(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--live`` and ``--live-port PORT``: the recorded messages also streamed to a viewer (needs ``--record``)."""
    from stepopt.record.live import DEFAULT_PORT, INSTALL_HINT

    p.add_argument(
        "--live",
        action="store_true",
        help="with --record: also stream every recorded message live to Foxglove (Open connection -> Foxglove "
        f"WebSocket, ws://127.0.0.1:PORT), bound to 127.0.0.1 only; needs foxglove-sdk: {INSTALL_HINT} "
        "(docs/recording.md, Live view)",
    )
    p.add_argument(
        "--live-port",
        type=int,
        default=None,
        metavar="PORT",
        help=f"with --live: the WebSocket port (default {DEFAULT_PORT}; 0: a free one, named on stderr)",
    )


def open_live(args: argparse.Namespace) -> Any:
    """The :class:`~stepopt.record.live.LiveSink` of ``--live`` (``None`` without it), on 127.0.0.1.

    Raises:
        CommandError: ``--live`` or ``--live-port`` without ``--record`` / ``--live``, a bad port,
            foxglove-sdk not installed (exit 2, field ``--live``), or the port taken (exit 4).
    """
    from services.commands.output import CommandError, Exit
    from stepopt.record.live import DEFAULT_PORT, LiveSink, LiveUnavailableError

    live = bool(getattr(args, "live", False))
    port = getattr(args, "live_port", None)
    if not live:
        if port is not None:
            raise CommandError(Exit.INVALID, "usage", "--live-port needs --live", "--live-port")
        return None
    if not getattr(args, "record", None):
        raise CommandError(
            Exit.INVALID, "usage", "--live streams what is recorded: it needs --record FILE.mcap", "--live"
        )
    port = DEFAULT_PORT if port is None else port
    if not 0 <= port <= 65535:
        raise CommandError(Exit.INVALID, "usage", f"--live-port {port}: give a port in 0..65535", "--live-port")
    try:
        return LiveSink("127.0.0.1", port)
    except LiveUnavailableError as exc:
        raise CommandError(Exit.INVALID, "missing_dependency", str(exc), "--live") from None
    except RecordingError as exc:
        raise CommandError(Exit.OUTPUT, "output", str(exc), "--live-port") from None


def record_path(path: str | None, option: str = "--record") -> Path | None:
    """``path`` as a writable ``.mcap`` file, or ``None``.

    Raises:
        RecordingError: the suffix is not ``.mcap`` or its folder does not exist.
    """
    if path is None:
        return None
    p = Path(path)
    if p.suffix.lower() != ".mcap":
        raise RecordingError(f"{option} {p}: give a .mcap file")
    if not (p.parent if str(p.parent) else Path(".")).is_dir():
        raise RecordingError(f"{option} {p}: the folder {p.parent} does not exist")
    return p


# ---------------------------------------------------------------- two clocks, one file


class TimeMap:
    """Wall time [ns] -> walk clock [ns]: ``t0 + t`` of the walk at that wall time (linear between samples).

    The simulation offers a sample per control cycle (:meth:`add`), kept every ``period`` [s]
    of walk time; before the first one a wall time maps to ``t0`` (the walk has not started:
    its clock reads 0), after the last one the walk clock runs on with the wall clock. One
    thread adds (the control loop); the map is read once the walk is over.
    """

    def __init__(self, t0_ns: int, period: float = 0.02) -> None:
        self.t0_ns = t0_ns
        self.period = period
        self._wall: list[int] = []
        self._walk: list[int] = []
        self._next = 0.0

    def add(self, wall_ns: int, walk_t: float) -> None:
        """The walk was at ``walk_t`` [s] at ``wall_ns`` (kept if ``period`` has passed since the last kept one)."""
        if walk_t < self._next:
            return
        self._next = walk_t + self.period
        self._wall.append(wall_ns)
        self._walk.append(round(walk_t * 1e9))

    def __call__(self, wall_ns: int) -> int:
        if not self._wall or wall_ns <= self._wall[0]:
            return self.t0_ns + (self._walk[0] if self._walk else 0)
        if wall_ns >= self._wall[-1]:
            return self.t0_ns + self._walk[-1] + (wall_ns - self._wall[-1])
        k = bisect.bisect_right(self._wall, wall_ns)
        w0, w1, s0, s1 = self._wall[k - 1], self._wall[k], self._walk[k - 1], self._walk[k]
        return self.t0_ns + s0 + (s1 - s0) * (wall_ns - w0) // max(w1 - w0, 1)


def merge_session(
    source: str | Path,
    recorder: Recorder,
    to_ns: Callable[[int], int],
    topics: Sequence[T.Topic] = (T.PLAN_REQUEST, T.PLAN_REPLY, T.SOLVE_STATS, T.FOOTSTEPS, T.LOG),
) -> int:
    """Copy ``topics`` of the session ``source`` into ``recorder``, each ``log_time`` mapped by ``to_ns``.

    The messages' own ``timestamp`` fields (solve stats, drawings, log) are rewritten to the
    new time. Returns the messages copied.

    Raises:
        RecordingError: ``source`` cannot be read.
    """
    from stepopt.record.foxglove import stamp

    session = open_session(source)
    wanted = {t.name: t for t in topics}
    n = 0
    for m in session.messages(list(wanted)):
        t = to_ns(m.log_time)
        data = m.data
        if "timestamp" in data:
            data = {**data, "timestamp": stamp(t)}
        if m.topic == T.FOOTSTEPS.name:
            data = {**data, "entities": [{**e, "timestamp": stamp(t)} for e in data.get("entities", [])]}
        recorder.log(wanted[m.topic], data, t)
        n += 1
    return n


__all__ = [
    "PlannerRecording",
    "RecordingPlanner",
    "TimeMap",
    "add_live_options",
    "add_record_option",
    "error_code",
    "error_reply_message",
    "merge_session",
    "open_live",
    "open_recording",
    "plan_reply_message",
    "plan_request_message",
    "protocol_schemas",
    "record_path",
    "robot_name",
    "session_config",
]
