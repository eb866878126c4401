"""Writing a session to MCAP: producers in any thread, one writer thread, a bounded queue.

``mcap``'s :class:`~mcap.writer.Writer` is not thread-safe, so :class:`Recorder` owns
it in a single writer thread. Producers (the 200 Hz control loop, Zenoh callbacks,
a logging handler) call :meth:`Recorder.log`, which encodes the message to JSON
(orjson) on the caller's thread and appends the bytes to a queue; the writer thread
registers each schema once (by name) and each channel once (by topic), and adds
the messages.

**When the queue is full** (more than ``max_queue_bytes`` or ``max_queue_messages``
waiting, i.e. the disk or the writer thread cannot keep up), the producer is never
held for long:

- a *droppable* topic (:attr:`Topic.droppable`: robot state, tf, images, drawings)
  is dropped at once;
- the others (plan requests, replies, stats, obstacles, log) wait for room for at
  most ``block_timeout`` [s], then are dropped.

Every drop is counted per topic (:attr:`RecorderStats.dropped`) and written at
close in the ``stepopt.recorder`` metadata record, which the session check reports.

**Crash safety.** Chunks are small (``chunk_size``, 64 KiB of uncompressed
records) and every finished chunk is flushed to the OS at once; an open chunk older
than ``flush_interval`` [s] is finished early. A process killed with SIGKILL leaves
a file whose records up to its last complete chunk are readable
(:func:`stepopt.record.reader.open_session` recovers them): it loses the open chunk
(at most ``chunk_size`` bytes and ``flush_interval`` seconds of messages) and what
was still queued. Nothing is fsync'ed: the OS keeps what a killed process wrote.

:meth:`Recorder.close` drains the queue, writes the drop counts, the summary
(statistics, indexes, summary offsets) and CRCs (chunk, data section, summary).
"""

from __future__ import annotations

import importlib.metadata
import threading
import time
from collections import deque
from collections.abc import Callable, Iterable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, BinaryIO, Literal, Protocol, Self

import orjson
from mcap.writer import CompressionType, Writer
from referencing import Registry

from stepopt.record.errors import RecordingError
from stepopt.record.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, recorded_schema
from stepopt.record.session import CONFIG_ATTACHMENT, SESSION_METADATA, SessionInfo
from stepopt.record.topics import Topic

RECORDER_METADATA = "stepopt.recorder"
"""Name of the metadata record written at close (messages written and dropped per topic)."""

_COMPRESSION = {"zstd": CompressionType.ZSTD, "lz4": CompressionType.LZ4, "none": CompressionType.NONE}


@dataclass(frozen=True)
class RecorderParams:
    """How a session is written.

    Attributes:
        chunk_size: Uncompressed size at which a chunk is finished [bytes] (a killed process loses at most one).
        compression: Chunk compression.
        flush_interval: An open chunk is finished after this long even if not full [s].
        max_queue_bytes: Encoded messages waiting for the writer thread, at most [bytes].
        max_queue_messages: ... and at most this many.
        block_timeout: Longest wait for room of a non-droppable topic when the queue is full [s].
        wake_interval: The writer thread takes what is queued once the oldest message has waited this
            long [s] ...
        wake_bytes: ... or once this much is queued [bytes]: producers do not wake it for every message
            (a thread switch per message costs the 200 Hz control loop more than the writing).
    """

    chunk_size: int = 64 * 1024
    compression: Literal["zstd", "lz4", "none"] = "zstd"
    flush_interval: float = 1.0
    max_queue_bytes: int = 64 * 1024 * 1024
    max_queue_messages: int = 100_000
    block_timeout: float = 0.05
    wake_interval: float = 0.05
    wake_bytes: int = 256 * 1024

    def __post_init__(self) -> None:
        if self.compression not in _COMPRESSION:
            raise RecordingError(f"compression {self.compression!r}: expected one of {sorted(_COMPRESSION)}")
        for name in ("chunk_size", "max_queue_bytes", "max_queue_messages", "wake_bytes"):
            if getattr(self, name) <= 0:
                raise RecordingError(f"{name} = {getattr(self, name)}: must be > 0")
        if self.flush_interval <= 0 or self.block_timeout < 0 or not 0 < self.wake_interval <= self.flush_interval:
            raise RecordingError(
                "flush_interval must be > 0 [s], block_timeout >= 0 [s] and wake_interval in (0, flush_interval] [s]"
            )


@dataclass(frozen=True)
class RecorderStats:
    """What a recorder did.

    Attributes:
        written: Messages written, per topic.
        dropped: Messages dropped because the queue was full, per topic.
        payload_bytes: JSON bytes of the messages written.
        chunks: Chunks finished so far (each flushed to the OS).
        flushed: Messages in those chunks: what a killed process would leave readable.
        queue_high_water: Largest queue content seen [bytes].
        writer_cpu_s: CPU time of the writer thread so far [s] (``time.thread_time``: building the
            records, compressing, writing; what it takes from the producers under the GIL).
    """

    written: Mapping[str, int] = field(default_factory=dict)
    dropped: Mapping[str, int] = field(default_factory=dict)
    payload_bytes: int = 0
    chunks: int = 0
    flushed: int = 0
    queue_high_water: int = 0
    writer_cpu_s: float = 0.0

    def metadata(self) -> dict[str, str]:
        """The ``stepopt.recorder`` metadata record."""
        return {
            "written": orjson.dumps(dict(self.written)).decode(),
            "dropped": orjson.dumps(dict(self.dropped)).decode(),
            "dropped_total": str(sum(self.dropped.values())),
            "payload_bytes": str(self.payload_bytes),
            "chunks": str(self.chunks),
            "flushed": str(self.flushed),
            "queue_high_water": str(self.queue_high_water),
            "writer_cpu_s": f"{self.writer_cpu_s:.3f}",
        }


class LiveTee(Protocol):
    """Where a recorder also sends each message it logs (:class:`stepopt.record.live.LiveSink`)."""

    def log(self, topic: Topic, schema: bytes, data: bytes, log_time_ns: int) -> None:
        """One message: its topic, the topic's bundled schema, its JSON bytes, its log time [ns]; never raises."""


class _Message:
    """A queued message (a slotted class: a frozen dataclass costs ~2 µs to build, on the producer's thread)."""

    __slots__ = ("data", "log_time", "publish_time", "topic")

    def __init__(self, topic: Topic, log_time: int, publish_time: int, data: bytes) -> None:
        self.topic, self.log_time, self.publish_time, self.data = topic, log_time, publish_time, data


@dataclass(frozen=True)
class _Attachment:
    name: str
    media_type: str
    log_time: int
    data: bytes


class Recorder:
    """An MCAP session being written (see the module docstring). Use as a context manager.

    Args:
        path: The ``.mcap`` file to create (replaced if it exists).
        session: Written first: metadata ``stepopt.session`` and attachment ``config.json``.
        params: Chunking, compression and queue limits.
        clock: Time source of ``log_time`` when :meth:`log` is given none [ns]; message
            ``timestamp`` fields must use the same clock.
        references: The schemas the recorded schemas may reference, embedded in the file
            (default: the library's formats, :func:`~stepopt.record.schemas.formats_registry`).
            Plan requests and replies reference the wire protocol's: their recorder is given
            ``services.recording.protocol_schemas()``.
        live: Also hand every logged message to this (the live view, :class:`stepopt.record.live.LiveSink`),
            on the producer's thread, before it is queued (so also one the full queue then drops).
            The attribute :attr:`live` may be set to ``None`` later to stop it.

    Raises:
        RecordingError: the file cannot be created.
    """

    def __init__(
        self,
        path: str | Path,
        session: SessionInfo,
        params: RecorderParams = RecorderParams(),
        clock: Callable[[], int] = time.time_ns,
        references: Registry | None = None,
        live: LiveTee | None = None,
    ) -> None:
        self.path = Path(path)
        self.live = live
        self.session = session
        self.params = params
        self._clock = clock
        self._references = references
        self._schema_bytes: dict[str, bytes] = {}  # schema name -> bundled schema, made on the producer side
        self._schema_lock = threading.Lock()
        try:
            self._file: BinaryIO = open(self.path, "wb")  # noqa: SIM115 - closed by the writer thread
        except OSError as e:
            raise RecordingError(f"cannot create {self.path}: {e.strerror}; choose a writable path") from None
        self._cond = threading.Condition(threading.Lock())  # not re-entrant: cheaper than the default RLock
        self._queue: deque[_Message | _Attachment] = deque()
        self._queued_bytes = 0
        self._first_queued = 0.0  # monotonic time the oldest queued item arrived
        self._closing = False
        self._error: BaseException | None = None
        self._schemas: dict[str, str] = {}  # topic -> schema name, checked on the producer side
        self._last: dict[str, int] = {}  # topic -> last log_time accepted by due()
        self._dropped: dict[str, int] = {}
        self._written: dict[str, int] = {}
        self._payload = 0
        self._chunks = 0
        self._flushed = 0
        self._in_chunk = 0  # writer thread only: messages in the open chunk
        self._high_water = 0
        self._writer_cpu = 0.0  # writer thread's CPU time [s], updated once per batch
        self._chunk_opened: float | None = None  # writer thread only: monotonic time of the open chunk's first message
        try:  # header, session metadata and config: on disk before the first message, even if killed
            self._writer = Writer(
                self._file,
                chunk_size=params.chunk_size,
                compression=_COMPRESSION[params.compression],
                enable_crcs=True,
                enable_data_crcs=True,
            )
            self._writer.start(
                profile="",
                library=f"stepopt {session.stepopt_version}, mcap-python {importlib.metadata.version('mcap')}",
            )
            self._writer.add_metadata(SESSION_METADATA, session.metadata())
            self._writer.add_attachment(
                create_time=session.started_ns,
                log_time=session.started_ns,
                name=CONFIG_ATTACHMENT,
                media_type="application/json",
                data=session.config_json,
            )
            self._file.flush()
        except OSError as e:
            self._file.close()
            raise RecordingError(f"cannot write {self.path}: {e.strerror}") from None
        self._thread = threading.Thread(target=self._run, name=f"stepopt-recorder:{self.path.name}", daemon=True)
        self._thread.start()

    # ------------------------------------------------------------ producers

    def now(self) -> int:
        """The recorder clock [ns]."""
        return self._clock()

    def due(self, topic: Topic, log_time_ns: int | None = None) -> bool:
        """Whether ``topic`` should be recorded at ``log_time_ns`` given its :attr:`Topic.period`.

        True (and the time remembered) when at least ``topic.period`` has passed since the
        last time it was true (less 1 %: time stamps rounded to the ns must not skip a cycle);
        always true for a period of 0. Call it before building an expensive message:
        ``if rec.due(TF, t): rec.log(TF, frame_transforms(...), t)``.
        """
        t = self._clock() if log_time_ns is None else log_time_ns
        last = self._last.get(topic.name)
        if last is not None and t - last < topic.period * 0.99e9:
            return False
        self._last[topic.name] = t
        return True

    def log(
        self,
        topic: Topic,
        message: Mapping[str, Any],
        log_time_ns: int | None = None,
        publish_time_ns: int | None = None,
    ) -> bool:
        """Queue ``message`` on ``topic``; False if it was dropped (queue full, or the recorder failed).

        The message is encoded here (orjson; numpy arrays and scalars become numbers);
        it is not validated (run :func:`stepopt.record.check.check_session` on the file).

        Raises:
            RecordingError: the recorder is closed, ``topic`` was used with another schema,
                its schema references one the recorder's ``references`` lack (first message
                of the topic), or the message is not JSON-serialisable.
        """
        known = self._schemas.get(topic.name)
        if known is None:
            self._schema_of(topic.schema)  # bundled here: a missing reference fails the caller, not the writer
            known = self._schemas.setdefault(topic.name, topic.schema)
        if known != topic.schema:
            raise RecordingError(f"topic {topic.name}: already recorded with schema {known}, not {topic.schema}")
        try:
            data = orjson.dumps(message, option=orjson.OPT_SERIALIZE_NUMPY)
        except TypeError as e:
            raise RecordingError(f"topic {topic.name}: message is not JSON-serialisable ({e})") from None
        t = self._clock() if log_time_ns is None else int(log_time_ns)
        live = self.live
        if live is not None:
            schema = self._schema_bytes.get(topic.schema) or self._schema_of(topic.schema)
            live.log(topic, schema, data, t)
        return self._put(
            _Message(topic, t, t if publish_time_ns is None else int(publish_time_ns), data),
            topic.name,
            0.0 if topic.droppable else self.params.block_timeout,
        )

    def prepare(self, topics: Iterable[Topic]) -> None:
        """Bundle the schemas of ``topics`` now (else on each topic's first message: a few ms each).

        Raises:
            RecordingError: a schema references one the recorder's ``references`` lack.
        """
        for topic in topics:
            self._schema_of(topic.schema)

    def _schema_of(self, name: str) -> bytes:
        """The bundled schema ``name`` (made once, on the first producer that needs it)."""
        with self._schema_lock:
            data = self._schema_bytes.get(name)
            if data is None:
                data = self._schema_bytes[name] = recorded_schema(name, self._references)
            return data

    def attach(self, name: str, media_type: str, data: bytes, log_time_ns: int | None = None) -> bool:
        """Queue an attachment (a file kept in the session, e.g. a scene or an events script)."""
        t = self._clock() if log_time_ns is None else int(log_time_ns)
        return self._put(_Attachment(name, media_type, t, bytes(data)), f"attachment:{name}", self.params.block_timeout)

    def _put(self, item: _Message | _Attachment, key: str, timeout: float) -> bool:
        size = len(item.data)
        p = self.params
        with self._cond:
            if self._closing:
                raise RecordingError(f"{self.path}: the recorder is closed; nothing more can be logged")
            queue = self._queue
            if (
                self._error is not None
                or len(queue) >= p.max_queue_messages
                or self._queued_bytes + size > p.max_queue_bytes
            ):  # no room: wait for some, or drop

                def room() -> bool:
                    return self._error is not None or (
                        len(queue) < p.max_queue_messages and self._queued_bytes + size <= p.max_queue_bytes
                    )

                if timeout > 0:
                    self._cond.wait_for(room, timeout)
                if self._error is not None or not room():
                    self._dropped[key] = self._dropped.get(key, 0) + 1
                    return False
            if not self._queue:
                self._first_queued = time.monotonic()
                self._cond.notify_all()  # the writer starts its wake_interval
            self._queue.append(item)
            self._queued_bytes += size
            self._high_water = max(self._high_water, self._queued_bytes)
            if self._queued_bytes >= p.wake_bytes or len(self._queue) >= p.max_queue_messages:
                self._cond.notify_all()
        return True

    # --------------------------------------------------------------- status

    @property
    def stats(self) -> RecorderStats:
        """Counts so far (a snapshot)."""
        with self._cond:
            return RecorderStats(
                dict(self._written),
                dict(self._dropped),
                self._payload,
                self._chunks,
                self._flushed,
                self._high_water,
                self._writer_cpu,
            )

    @property
    def error(self) -> BaseException | None:
        """The exception that stopped the writer thread, if any (:meth:`close` raises it)."""
        return self._error

    def close(self, timeout: float | None = None) -> RecorderStats:
        """Drain the queue, finish the file (summary, CRCs) and stop the writer thread.

        Raises:
            RecordingError: the writer thread failed (e.g. the disk is full) or did not
                finish within ``timeout`` [s].
        """
        with self._cond:
            self._closing = True
            self._cond.notify_all()
        self._thread.join(timeout)
        if self._thread.is_alive():
            raise RecordingError(f"{self.path}: the writer thread did not finish within {timeout} s")
        if self._error is not None:
            raise RecordingError(f"{self.path}: writing failed: {self._error!r}") from self._error
        return self.stats

    def __enter__(self) -> Self:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    # --------------------------------------------------------- writer thread

    def _take(self) -> list[_Message | _Attachment]:
        """Everything queued, once the oldest item waited ``wake_interval``, ``wake_bytes`` are queued, the
        recorder closes, or the open chunk's deadline comes (then maybe nothing)."""
        p = self.params
        with self._cond:
            while not self._closing:
                deadlines = []
                if self._queue:
                    if self._queued_bytes >= p.wake_bytes or len(self._queue) >= p.max_queue_messages:
                        break
                    deadlines.append(self._first_queued + p.wake_interval)
                if self._chunk_opened is not None:
                    deadlines.append(self._chunk_opened + p.flush_interval)
                timeout = min(deadlines) - time.monotonic() if deadlines else None
                if timeout is not None and timeout <= 0:
                    break
                self._cond.wait(timeout)
            batch = list(self._queue)
            self._queue.clear()
            self._queued_bytes = 0
            self._cond.notify_all()
            return batch

    def _run(self) -> None:
        fh = self._file
        writer = self._writer
        try:
            schema_ids: dict[str, int] = {}
            channels: dict[str, int] = {}
            sequence: dict[str, int] = {}
            cpu0 = time.thread_time()
            while True:
                batch = self._take()
                written: dict[str, int] = {}
                payload = 0
                for item in batch:
                    if isinstance(item, _Attachment):
                        writer.add_attachment(
                            create_time=item.log_time,
                            log_time=item.log_time,
                            name=item.name,
                            media_type=item.media_type,
                            data=item.data,
                        )
                        fh.flush()
                    else:
                        before = fh.tell()
                        name = item.topic.name
                        if name not in channels:
                            schema = item.topic.schema
                            if schema not in schema_ids:
                                schema_ids[schema] = writer.register_schema(
                                    schema, SCHEMA_ENCODING, self._schema_of(schema)
                                )
                            channels[name] = writer.register_channel(name, MESSAGE_ENCODING, schema_ids[schema])
                        seq = sequence.get(name, 0)
                        sequence[name] = seq + 1
                        writer.add_message(
                            channels[name],
                            log_time=item.log_time,
                            data=item.data,
                            publish_time=item.publish_time,
                            sequence=seq,
                        )
                        self._in_chunk += 1
                        if fh.tell() != before:  # the chunk (this message the last in it) went out: to the OS now
                            self._chunk_done(fh)
                        elif self._chunk_opened is None:
                            self._chunk_opened = time.monotonic()
                        written[name] = written.get(name, 0) + 1
                        payload += len(item.data)
                with self._cond:  # once per batch: the producers contend for this lock
                    for name, n in written.items():
                        self._written[name] = self._written.get(name, 0) + n
                    self._payload += payload
                    self._writer_cpu = time.thread_time() - cpu0
                if (
                    self._chunk_opened is not None
                    and time.monotonic() - self._chunk_opened >= self.params.flush_interval
                ):
                    writer.flush()  # finishes the open chunk early and flushes the file
                    self._chunk_done(fh)
                with self._cond:
                    if self._closing and not self._queue:
                        break
            writer.add_metadata(RECORDER_METADATA, self.stats.metadata())
            writer.finish()
        except BaseException as e:
            with self._cond:
                self._error = e
                self._cond.notify_all()
        finally:
            fh.close()

    def _chunk_done(self, fh: BinaryIO) -> None:
        fh.flush()
        self._chunk_opened = None
        with self._cond:
            self._chunks += 1
            self._flushed += self._in_chunk
        self._in_chunk = 0
