"""Reading a session: decoded messages by topic, its metadata and attachments, also from a killed process.

A finished file is read through its summary and indexes (``mcap``'s seeking reader,
messages in ``log_time`` order). A file whose process died before
:meth:`~stepopt.record.writer.Recorder.close` has no summary: it is read record by
record (``mcap``'s stream reader) up to the first incomplete record, i.e. up to its
last complete chunk, in the order it was written.
"""

from __future__ import annotations

import json
import struct
from collections.abc import Iterable, Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, BinaryIO

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import Attachment, Channel, Message, Metadata, Schema
from mcap.stream_reader import StreamReader

from stepopt.record.errors import RecordingError
from stepopt.record.schemas import MESSAGE_ENCODING
from stepopt.record.session import CONFIG_ATTACHMENT, SESSION_METADATA


@dataclass(frozen=True)
class RecordedMessage:
    """One message as read back.

    Attributes:
        topic: Channel topic.
        schema: Schema name.
        log_time: [ns], recorder clock.
        publish_time: [ns].
        sequence: Per-topic counter assigned by the recorder (0, 1, ...).
        data: The decoded JSON object.
    """

    topic: str
    schema: str
    log_time: int
    publish_time: int
    sequence: int
    data: dict[str, Any]


@dataclass(frozen=True)
class TopicInfo:
    """A channel of the file: schema name, message encoding, messages read."""

    schema: str
    encoding: str
    count: int


def decode(topic: str, message: Message, encoding: str) -> dict[str, Any]:
    """The JSON object of a message.

    Raises:
        RecordingError: not a ``json`` channel, or not a JSON object.
    """
    if encoding != MESSAGE_ENCODING:
        raise RecordingError(f"topic {topic}: message encoding {encoding!r}; stepopt sessions are JSON")
    try:
        obj = json.loads(message.data)
    except (UnicodeDecodeError, json.JSONDecodeError) as e:
        raise RecordingError(
            f"topic {topic}: message {message.sequence} at {message.log_time} ns is not JSON ({e})"
        ) from None
    if not isinstance(obj, dict):
        raise RecordingError(f"topic {topic}: message {message.sequence} is a JSON {type(obj).__name__}, not an object")
    return obj


def stream_records(fh: BinaryIO, validate_crcs: bool = False) -> Iterator[Any]:
    """Every record from the start of ``fh`` up to the first incomplete one (chunks broken up).

    A truncated file ends the iteration silently (``mcap`` raises ``EndOfFile``, or
    ``struct.error`` when a record's fields are cut short); a corrupt record raises ``McapError``.
    """
    reader = StreamReader(fh, validate_crcs=validate_crcs)
    try:
        yield from reader.records
    except (EndOfFile, struct.error):
        return


class SessionFile:
    """A recorded session (see the module docstring).

    Args:
        path: An ``.mcap`` file written by :class:`~stepopt.record.writer.Recorder` (or any
            MCAP with JSON channels).

    Raises:
        RecordingError: the file cannot be opened or is not an MCAP file.

    Attributes:
        complete: Its summary and footer were read (the recorder closed it).
    """

    def __init__(self, path: str | Path) -> None:
        self.path = Path(path)
        try:
            with open(self.path, "rb") as fh:
                magic = fh.read(8)
        except OSError as e:
            raise RecordingError(f"cannot read {self.path}: {e.strerror}") from None
        if magic != b"\x89MCAP0\r\n":
            raise RecordingError(f"{self.path} is not an MCAP file (bad magic {magic!r})")
        self._schemas: dict[int, Schema] = {}
        self._channels: dict[int, Channel] = {}
        self._counts: dict[int, int] = {}
        self._metadata: dict[str, dict[str, str]] = {}
        self._attachments: dict[str, bytes] = {}
        self.complete = self._read_summary()
        if not self.complete:
            self._scan()

    def _read_summary(self) -> bool:
        try:
            with open(self.path, "rb") as fh:
                reader = make_reader(fh)
                summary = reader.get_summary()
                if summary is None or summary.statistics is None:
                    return False
                self._schemas = dict(summary.schemas)
                self._channels = dict(summary.channels)
                self._counts = dict(summary.statistics.channel_message_counts)
                self._metadata = {m.name: dict(m.metadata) for m in reader.iter_metadata()}
                self._attachments = {a.name: bytes(a.data) for a in reader.iter_attachments()}
                return True
        except (McapError, ValueError, OSError, KeyError, IndexError, EOFError, struct.error):
            return False  # no (readable) summary: the process did not finish the file

    def _scan(self) -> None:
        with open(self.path, "rb") as fh:
            try:
                for record in stream_records(fh):
                    if isinstance(record, Schema):
                        self._schemas[record.id] = record
                    elif isinstance(record, Channel):
                        self._channels[record.id] = record
                    elif isinstance(record, Message):
                        self._counts[record.channel_id] = self._counts.get(record.channel_id, 0) + 1
                    elif isinstance(record, Metadata):
                        self._metadata[record.name] = dict(record.metadata)
                    elif isinstance(record, Attachment):
                        self._attachments[record.name] = bytes(record.data)
            except Exception:
                pass  # can be recovered (the session check reports it)

    # ------------------------------------------------------------ contents

    @property
    def topics(self) -> dict[str, TopicInfo]:
        """Topic -> schema name, encoding and message count."""
        out = {}
        for cid, ch in self._channels.items():
            schema = self._schemas.get(ch.schema_id)
            out[ch.topic] = TopicInfo(schema.name if schema else "", ch.message_encoding, self._counts.get(cid, 0))
        return out

    @property
    def schemas(self) -> dict[str, bytes]:
        """Schema name -> schema data as stored."""
        return {s.name: bytes(s.data) for s in self._schemas.values()}

    def metadata(self, name: str) -> dict[str, str] | None:
        """The metadata record ``name`` (e.g. ``stepopt.session``), or ``None``."""
        return self._metadata.get(name)

    @property
    def metadata_names(self) -> list[str]:
        return list(self._metadata)

    def attachment(self, name: str) -> bytes | None:
        """The attachment ``name``, or ``None``."""
        return self._attachments.get(name)

    @property
    def session(self) -> dict[str, str]:
        """The ``stepopt.session`` metadata (empty if absent)."""
        return dict(self._metadata.get(SESSION_METADATA, {}))

    @property
    def config(self) -> dict[str, Any] | None:
        """The ``config.json`` attachment, decoded, or ``None``."""
        raw = self._attachments.get(CONFIG_ATTACHMENT)
        if raw is None:
            return None
        try:
            obj = json.loads(raw)
        except json.JSONDecodeError as e:
            raise RecordingError(f"{self.path}: {CONFIG_ATTACHMENT} is not JSON ({e})") from None
        if not isinstance(obj, dict):
            raise RecordingError(f"{self.path}: {CONFIG_ATTACHMENT} is not a JSON object")
        return obj

    def messages(self, topics: Iterable[str] | str | None = None) -> Iterator[RecordedMessage]:
        """Decoded messages of ``topics`` (all if ``None``): in ``log_time`` order for a finished
        file, in the order written for a recovered one.

        Raises:
            RecordingError: a message is not a JSON object.
        """
        wanted = {topics} if isinstance(topics, str) else (set(topics) if topics is not None else None)
        with open(self.path, "rb") as fh:
            if self.complete:
                try:
                    for schema, channel, message in make_reader(fh).iter_messages(
                        topics=sorted(wanted) if wanted is not None else None, log_time_order=True
                    ):
                        yield self._decoded(schema, channel, message)
                except RecordingError:
                    raise
                except Exception as e:
                    raise RecordingError(
                        f"{self.path}: corrupt record ({type(e).__name__}: {e}); run the session check"
                    ) from None
                return
            schemas: dict[int, Schema] = {}
            channels: dict[int, Channel] = {}
            try:
                for record in stream_records(fh):
                    if isinstance(record, Schema):
                        schemas[record.id] = record
                    elif isinstance(record, Channel):
                        channels[record.id] = record
                    elif isinstance(record, Message):
                        found = channels.get(record.channel_id)
                        if found is None or (wanted is not None and found.topic not in wanted):
                            continue
                        yield self._decoded(schemas.get(found.schema_id), found, record)
            except RecordingError:
                raise
            except Exception:
                return

    def _decoded(self, schema: Schema | None, channel: Channel, message: Message) -> RecordedMessage:
        return RecordedMessage(
            channel.topic,
            schema.name if schema else "",
            message.log_time,
            message.publish_time,
            message.sequence,
            decode(channel.topic, message, channel.message_encoding),
        )

    def by_topic(self, topics: Iterable[str] | None = None) -> dict[str, list[RecordedMessage]]:
        """All messages (of ``topics``) grouped by topic, each list in read order."""
        out: dict[str, list[RecordedMessage]] = {}
        for m in self.messages(topics):
            out.setdefault(m.topic, []).append(m)
        return out


def open_session(path: str | Path) -> SessionFile:
    """Open a recorded session for reading (finished, or recovered up to its last complete chunk)."""
    return SessionFile(path)
