"""``stepopt record``: the publications under ``stepopt/**`` written to an MCAP session as they arrive.

A Zenoh subscriber sees puts, not queries: plan requests and their replies are recorded by the
planner service itself (``stepopt serve planner --record``); this records what is *published*:
the controller's robot state, the planner's ``plan/current``, target updates, the perception
feed, and anything else under the key expression.

Mapping (every sample on key ``K`` goes to topic ``/zenoh/K``, :func:`wire_topic`):

=============================  ===========================  ================================================
key (``stepopt[/<robot>]/``)   schema                       content
=============================  ===========================  ================================================
``robot/state``                ``stepopt.ControllerState``  the controller's state message, as sent
``plan/current``               ``stepopt.PlanUpdate``       the protocol's plan update (``allOf`` its schema)
``target``                     ``stepopt.TargetUpdate``     the protocol's target update (``allOf`` its schema)
``perception/objects``,        ``stepopt.ZenohJson``        JSON objects the protocol has no schema for
``sim/world``
``camera/left``                ``stepopt.ZenohBytes``       the JPEG, base64, with its key and encoding
any other key                  ``stepopt.ZenohJson``        as received; a warning once per key in the log
=============================  ===========================  ================================================

A payload that is not a JSON object is kept as ``stepopt.ZenohBytes`` (base64); when the key
already has a JSON topic, it goes to ``/zenoh/K#bytes`` (``#`` cannot occur in a Zenoh key).
None of the wire messages *is* the content of an existing session topic (the controller's
state is not ``stepopt.RobotState``), so no contract topic is reused and the session check
lists the ``/zenoh/...`` topics as outside the contract (a warning).

Liveliness tokens under the key expression (``.../alive/planner``, ...) are logged as they
appear and disappear (with ``history``: those alive at the start too). Log time: the
sample's Zenoh timestamp when it has one, else the time it was received (wall clock, ns).

Zenoh runs the callbacks on its own threads: :class:`ZenohRecording` decodes the payload and
queues it on the :class:`~stepopt.record.writer.Recorder` (every ``/zenoh/...`` topic is
droppable: a full queue drops the sample and counts it, it never waits); the one writer
thread writes the file.
"""

from __future__ import annotations

import base64
import logging
import threading
import time
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import orjson
import zenoh

from services.protocol.keys import ROOT
from services.recording import open_recording
from services.zenoh_session import ZenohConfig, open_session
from stepopt.record import topics as T
from stepopt.record.errors import RecordingError
from stepopt.record.topics import Topic
from stepopt.record.writer import Recorder, RecorderStats

log = logging.getLogger("stepopt.service.record")

WIRE_PREFIX = "/zenoh/"
"""Topic of the samples on key ``K``: ``/zenoh/K``."""

JSON_SCHEMA = "stepopt.ZenohJson"
BYTES_SCHEMA = "stepopt.ZenohBytes"

KINDS: Mapping[str, tuple[str, str]] = {
    "robot/state": ("stepopt.ControllerState", "the controller's robot state"),
    "plan/current": ("stepopt.PlanUpdate", "the planner's plan answering the newest target"),
    "target": ("stepopt.TargetUpdate", "a target update for the planner"),
    "perception/objects": (JSON_SCHEMA, "the perception service's estimates"),
    "sim/world": (JSON_SCHEMA, "the simulation's true world at a camera frame"),
    "camera/left": (BYTES_SCHEMA, "the perception service's left image"),
}
"""Key suffix (after ``stepopt/`` or ``stepopt/<robot>/``) -> (schema, what it carries): the keys the
protocol and the processes publish (:mod:`services.protocol.keys`, ``services.perception.PerceptionKeys``)."""

ALIVE = "alive"


def key_kind(key: str) -> str | None:
    """The suffix of :data:`KINDS` (or ``alive/<service>``) that ``key`` is, with or without a robot
    chunk, or ``None`` for a key the protocol does not name."""
    parts = key.split("/")
    if len(parts) < 2 or parts[0] != ROOT:
        return None
    for rest in ("/".join(parts[1:]), "/".join(parts[2:]) if len(parts) > 2 else ""):
        if rest in KINDS or (rest.startswith(ALIVE + "/") and rest.count("/") == 1):
            return rest
    return None


def wire_topic(key: str, schema: str, carries: str) -> Topic:
    """The recording topic of key ``key`` with ``schema`` (droppable: a Zenoh callback never waits)."""
    return Topic(WIRE_PREFIX + key, schema, carries, "any", droppable=True)


def sample_time_ns(sample: zenoh.Sample) -> int:
    """The sample's Zenoh timestamp [ns, UNIX epoch] when it carries one, else now (wall clock)."""
    ts = sample.timestamp
    if ts is not None:
        try:
            return int(ts.get_time_as_ntp64().as_nanos())
        except (AttributeError, ValueError, OverflowError):
            pass
    return time.time_ns()


@dataclass
class _Counts:
    received: int = 0
    failed: int = 0
    keys: set[str] = field(default_factory=set)
    liveliness: int = 0


class ZenohRecording:
    """Zenoh samples and liveliness changes into ``recorder`` (the callbacks are thread-safe and never raise).

    Attributes:
        topics: Topic name -> topic, as created.
    """

    def __init__(self, recorder: Recorder, clock: Callable[[zenoh.Sample], int] = sample_time_ns) -> None:
        self.recorder = recorder
        self.clock = clock
        self.topics: dict[str, Topic] = {}
        self._by_key: dict[tuple[str, str], Topic] = {}  # (key, "json"|"bytes") -> topic
        self._lock = threading.Lock()
        self._counts = _Counts()
        self._closed = False

    # ------------------------------------------------------------ the callbacks

    def on_sample(self, sample: zenoh.Sample) -> None:
        """A put (or delete) on a subscribed key: queued for the writer."""
        key = str(sample.key_expr)
        try:
            t = self.clock(sample)
            payload = sample.payload.to_bytes()
            if sample.kind == zenoh.SampleKind.DELETE:
                self._note(key)
                log.info(f"delete on {key}", extra={"fields": {"key": key}})
                return
            message: Any = None
            if payload[:1] in (b"{", b" ", b"\n", b"\t", b"\r"):
                try:
                    message = orjson.loads(payload)
                except orjson.JSONDecodeError:
                    message = None
            if isinstance(message, dict):
                topic = self._topic(key, "json")
            else:
                topic = self._topic(key, "bytes")
                message = {
                    "key": key,
                    "encoding": str(sample.encoding),
                    "size": len(payload),
                    "data": base64.b64encode(payload).decode("ascii"),
                }
            self._note(key)
            self.recorder.log(topic, message, t)
        except RecordingError:
            if not self._closed:
                self._failed(key)
        except Exception:  # a Zenoh callback must not raise
            self._failed(key)

    def on_liveliness(self, sample: zenoh.Sample) -> None:
        """A liveliness token appeared (put) or disappeared (delete): a log line."""
        key = str(sample.key_expr)
        what = "disappeared" if sample.kind == zenoh.SampleKind.DELETE else "appeared"
        with self._lock:
            self._counts.liveliness += 1
        try:
            log.info(f"liveliness token {key} {what}", extra={"fields": {"key": key, "token": what}})
        except Exception:  # pragma: no cover - logging must not raise in a Zenoh thread
            pass

    # ------------------------------------------------------------ state

    def close(self) -> None:
        """No more samples are recorded (a late callback after this is ignored)."""
        self._closed = True

    @property
    def received(self) -> int:
        """Samples handed to the recorder so far."""
        with self._lock:
            return self._counts.received

    @property
    def keys(self) -> int:
        """Distinct keys seen so far."""
        with self._lock:
            return len(self._counts.keys)

    @property
    def liveliness(self) -> int:
        """Liveliness tokens seen appearing or disappearing so far."""
        with self._lock:
            return self._counts.liveliness

    @property
    def failed(self) -> int:
        """Samples that could not be queued (not JSON-serialisable, ...)."""
        with self._lock:
            return self._counts.failed

    def _note(self, key: str) -> None:
        with self._lock:
            self._counts.received += 1
            self._counts.keys.add(key)

    def _failed(self, key: str) -> None:
        with self._lock:
            self._counts.failed += 1
            first = self._counts.failed == 1
        if first:
            log.warning(f"cannot record a sample on {key}", extra={"fields": {"key": key}})

    def _topic(self, key: str, form: str) -> Topic:
        """The topic of ``key``'s samples in ``form`` (``json`` or ``bytes``), made on the first one."""
        with self._lock:
            topic = self._by_key.get((key, form))
            if topic is not None:
                return topic
            kind = key_kind(key)
            schema, carries = KINDS.get(kind or "", (JSON_SCHEMA, "a publication the protocol does not name"))
            if form == "bytes":
                schema, carries = BYTES_SCHEMA, carries + " (not a JSON object: the bytes, base64)"
            elif schema == BYTES_SCHEMA:
                schema = JSON_SCHEMA
            topic = wire_topic(key, schema, carries)
            first = topic.name not in self.topics
            if not first:  # the key's other form took /zenoh/K first
                topic = wire_topic(f"{key}#{form}", schema, carries)
            self._by_key[(key, form)] = topic
            self.topics[topic.name] = topic
        if kind is None and first:
            log.warning(
                f"recording {key}: a key the protocol does not name, as {topic.name} ({schema})",
                extra={"fields": {"key": key, "topic": topic.name, "schema": schema}},
            )
        elif form == "bytes" and kind is not None and kind in KINDS and KINDS[kind][0] != BYTES_SCHEMA:
            log.warning(
                f"recording {key}: a payload that is not a JSON object, base64 on {topic.name}",
                extra={"fields": {"key": key, "topic": topic.name}},
            )
        return topic


# ---------------------------------------------------------------- the command's run


@dataclass(frozen=True)
class RecordResult:
    """What :func:`record` wrote.

    Attributes:
        path: The file. bytes: Its size. stats: The recorder's counts (written, dropped per topic).
        received: Samples received. keys: Distinct keys. duration_s: Wall time subscribed [s].
        stopped: ``"signal"`` or ``"duration"``.
    """

    path: Path
    bytes: int
    stats: RecorderStats
    received: int
    keys: int
    duration_s: float
    stopped: str

    def to_json(self) -> dict[str, Any]:
        return {
            "file": str(self.path),
            "bytes": self.bytes,
            "messages": dict(self.stats.written),
            "messages_total": sum(self.stats.written.values()),
            "dropped": dict(self.stats.dropped),
            "received": self.received,
            "keys": self.keys,
            "duration_s": round(self.duration_s, 3),
            "stopped": self.stopped,
        }


def record(
    path: str | Path,
    zenoh_config: ZenohConfig,
    key_expr: str,
    alive_key: str,
    stop: threading.Event,
    duration: float | None = None,
    progress: Callable[[ZenohRecording, float], None] | None = None,
    progress_period: float = 5.0,
    config: Mapping[str, Any] | None = None,
) -> RecordResult:
    """Record the samples of ``key_expr`` to ``path`` until ``stop`` is set or ``duration`` [s] has passed.

    The liveliness token ``alive_key`` is declared once the subscribers are: a client (a test)
    that sees it knows what it publishes from then on is recorded. ``progress`` is called every
    ``progress_period`` [s] with the recording and the elapsed time.

    Raises:
        RecordingError: the file cannot be created or finished.
        ConnectionError: the Zenoh session cannot be opened.
    """
    cfg = {
        "recorder": {
            "key_expr": key_expr,
            "mode": zenoh_config.mode,
            "listen": list(zenoh_config.listen),
            "connect": list(zenoh_config.connect),
            "duration_s": duration,
        },
        **(config or {}),
    }
    topics = [T.LOG] + [wire_topic("", schema, "") for schema in {s for s, _ in KINDS.values()} | {JSON_SCHEMA}]
    session = open_session(zenoh_config)  # first: a session that cannot be opened leaves no file
    try:
        with open_recording(path, "recorder", cfg, robot="unknown", topics=topics) as recorder:
            rec = ZenohRecording(recorder)
            t0 = time.monotonic()
            stopped = "signal"
            try:
                sub = session.declare_subscriber(key_expr, rec.on_sample)
                alive = session.liveliness().declare_subscriber(key_expr, rec.on_liveliness, history=True)
                token = session.liveliness().declare_token(alive_key)
                log.info(f"recording {key_expr} to {path}", extra={"fields": {"key_expr": key_expr, "file": str(path)}})
                try:
                    while True:
                        elapsed = time.monotonic() - t0
                        left = None if duration is None else duration - elapsed
                        if left is not None and left <= 0:
                            stopped = "duration"
                            break
                        if stop.wait(progress_period if left is None else min(progress_period, left)):
                            break
                        if progress is not None and (left is None or left > 0):
                            progress(rec, time.monotonic() - t0)
                finally:
                    token.undeclare()
                    sub.undeclare()
                    alive.undeclare()
                elapsed = time.monotonic() - t0
                log.info(
                    f"stopped recording after {elapsed:.1f} s ({stopped})",
                    extra={"fields": {"received": rec.received, "stopped": stopped}},
                )
            finally:
                rec.close()  # a callback still running after the undeclare is ignored, the file is finished
    finally:
        session.close()
    stats = recorder.stats
    return RecordResult(Path(path), Path(path).stat().st_size, stats, rec.received, rec.keys, elapsed, stopped)


__all__ = ["KINDS", "RecordResult", "ZenohRecording", "key_kind", "record", "sample_time_ns", "wire_topic"]
