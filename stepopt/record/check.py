"""The session check: is this file a complete, valid stepopt session that a viewer will open?

:func:`check_session` reads every record once (``mcap``'s stream reader, CRCs
validated) and reports, as :class:`Issue` s a test can assert on (by ``kind``):

- ``structure``: not MCAP, a corrupt record, or a file that ends before its footer
  (the process was killed: what precedes is still read and checked);
- ``crc``: a chunk, the data section or the summary without a CRC, or with a wrong one;
- ``summary``: no summary, no statistics, or statistics, chunk, metadata or attachment
  indexes that disagree with the records;
- ``metadata``: no ``stepopt.session`` metadata or ``config.json`` attachment;
- ``schema``: a schema that is not ``jsonschema``, not JSON, not a valid JSON Schema, or
  whose ``$ref`` does not resolve inside it (a missing referenced schema is an error);
- ``viewer``: a schema outside what Foxglove/Lichtblick load (:mod:`stepopt.record.viewer`);
- ``topic``: a channel that is not ``json``, or a contract topic with another schema;
- ``message``: a message that is not a JSON object or does not validate against its schema;
- ``pairing``: a plan request id without exactly one reply, a reply without its request,
  a request id used twice.

Warnings (not failing the check): topics outside the contract (``topic``) and
messages the recorder dropped because its queue was full (``drops``).
"""

from __future__ import annotations

import json
import struct
import zlib
from collections import Counter
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from mcap.exceptions import EndOfFile, McapError
from mcap.reader import make_reader
from mcap.records import (
    Attachment,
    Channel,
    Chunk,
    DataEnd,
    Footer,
    Header,
    Message,
    Metadata,
    Schema,
    Statistics,
)
from mcap.stream_reader import CRCValidationError, StreamReader, breakup_chunk

from stepopt.record.errors import RecordingError
from stepopt.record.schemas import MESSAGE_ENCODING, SCHEMA_ENCODING, fast_validator, unresolved_refs, validator
from stepopt.record.session import CONFIG_ATTACHMENT, SESSION_METADATA
from stepopt.record.topics import PLAN_REPLY, PLAN_REQUEST, topic_named
from stepopt.record.viewer import viewer_problems
from stepopt.record.writer import RECORDER_METADATA

FOOTER_BYTES = 1 + 8 + 8 + 8 + 4
"""Footer record: opcode, length, summary_start, summary_offset_start, summary_crc."""
MAGIC_BYTES = 8


@dataclass(frozen=True)
class Issue:
    """One finding: ``kind`` (see the module docstring), ``where`` (topic, record or file) and what is wrong."""

    kind: str
    where: str
    message: str

    def __str__(self) -> str:
        return f"[{self.kind}] {self.where}: {self.message}"


@dataclass(frozen=True)
class CheckReport:
    """What :func:`check_session` found.

    Attributes:
        path: The file checked.
        errors: Findings that make the session invalid.
        warnings: Findings worth knowing.
        complete: The file has its summary and footer.
        counts: Messages read per topic.
        chunks: Chunk records read.
        requests: Distinct plan request ids.
        replies: Plan replies read.
        suppressed: Errors not listed (beyond ``max_per_topic`` per topic and kind), per kind.
    """

    path: Path
    errors: tuple[Issue, ...]
    warnings: tuple[Issue, ...]
    complete: bool
    counts: dict[str, int]
    chunks: int
    requests: int
    replies: int
    suppressed: dict[str, int] = field(default_factory=dict)

    @property
    def ok(self) -> bool:
        return not self.errors

    @property
    def messages(self) -> int:
        return sum(self.counts.values())

    def kinds(self) -> set[str]:
        """The kinds of the errors."""
        return {e.kind for e in self.errors}

    def errors_of(self, kind: str) -> list[Issue]:
        return [e for e in self.errors if e.kind == kind]

    def to_json(self) -> dict[str, Any]:
        return {
            "path": str(self.path),
            "ok": self.ok,
            "complete": self.complete,
            "chunks": self.chunks,
            "messages": self.messages,
            "counts": self.counts,
            "requests": self.requests,
            "replies": self.replies,
            "errors": [e.__dict__ for e in self.errors],
            "warnings": [w.__dict__ for w in self.warnings],
            "suppressed": self.suppressed,
        }

    def __str__(self) -> str:
        head = (
            f"{self.path}: {'OK' if self.ok else 'INVALID'}, {self.messages} messages on {len(self.counts)} "
            f"topics, {self.chunks} chunks, {self.requests} requests / {self.replies} replies"
            f"{'' if self.complete else ', not finished'}"
        )
        lines = [head] + [f"  error {e}" for e in self.errors] + [f"  warning {w}" for w in self.warnings]
        lines += [f"  ... {n} more {k} errors" for k, n in self.suppressed.items()]
        return "\n".join(lines)


class _Checker:
    def __init__(self, path: Path, max_per_topic: int) -> None:
        self.path = path
        self.max_per_topic = max_per_topic
        self.errors: list[Issue] = []
        self.warnings: list[Issue] = []
        self.reported: Counter[tuple[str, str]] = Counter()
        self.suppressed: Counter[str] = Counter()
        self.schemas: dict[int, Schema] = {}
        self.validators: dict[int, Any] = {}  # schema id -> compiled validator (None: unusable schema)
        self.channels: dict[int, Channel] = {}
        self.counts: Counter[int] = Counter()
        self.metadata: dict[str, dict[str, str]] = {}
        self.attachments: set[str] = set()
        self.metadata_records: list[str] = []
        self.attachment_records = 0
        self.request_ids: Counter[str] = Counter()
        self.reply_ids: Counter[str] = Counter()
        self.chunks = 0
        self.footer: Footer | None = None
        self.data_end: DataEnd | None = None
        self.statistics: Statistics | None = None

    def error(self, kind: str, where: str, message: str) -> None:
        self.reported[(kind, where)] += 1
        if self.reported[(kind, where)] > self.max_per_topic:
            self.suppressed[kind] += 1
        else:
            self.errors.append(Issue(kind, where, message))

    def warn(self, kind: str, where: str, message: str) -> None:
        self.warnings.append(Issue(kind, where, message))

    # ------------------------------------------------------------ records

    def schema(self, s: Schema) -> None:
        if s.id in self.schemas:
            return
        self.schemas[s.id] = s
        self.validators[s.id] = None
        where = f"schema {s.name}"
        if s.encoding != SCHEMA_ENCODING:
            self.error("schema", where, f"encoding {s.encoding!r}; expected {SCHEMA_ENCODING!r}")
            return
        try:
            doc = json.loads(s.data)
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            self.error("schema", where, f"not JSON ({e})")
            return
        if not isinstance(doc, dict):
            self.error("schema", where, "not a JSON object")
            return
        try:
            validator(doc)  # the meta-schema check (python-jsonschema)
        except RecordingError as e:
            self.error("schema", where, str(e))
            return
        for problem in viewer_problems(doc):
            self.error("viewer", where, f"Foxglove/Lichtblick would refuse its topics: {problem}")
        if doc.get("title") not in (None, s.name):
            self.warn("schema", where, f"title {doc.get('title')!r} differs from the schema name")
        missing = unresolved_refs(doc)
        for ref in missing:
            self.error(
                "schema",
                where,
                f"$ref {ref!r} does not resolve inside the schema (the file must carry every schema it references)",
            )
        if missing:
            return
        try:
            self.validators[s.id] = fast_validator(doc)
        except RecordingError as e:
            self.error("schema", where, str(e))

    def channel(self, c: Channel) -> None:
        if c.id in self.channels:
            return
        self.channels[c.id] = c
        schema = self.schemas.get(c.schema_id)
        if c.message_encoding != MESSAGE_ENCODING:
            self.error("topic", c.topic, f"message encoding {c.message_encoding!r}; expected {MESSAGE_ENCODING!r}")
        if schema is None:
            self.error("topic", c.topic, f"schema id {c.schema_id} was not written before the channel")
            return
        contract = topic_named(c.topic)
        if contract is None:
            self.warn("topic", c.topic, f"not a topic of stepopt.record.topics (schema {schema.name})")
        elif contract.schema != schema.name:
            self.error("topic", c.topic, f"schema {schema.name}; the topics contract says {contract.schema}")

    def message(self, m: Message) -> None:
        channel = self.channels.get(m.channel_id)
        if channel is None:
            self.error("structure", f"channel {m.channel_id}", "message before (or without) its channel record")
            return
        self.counts[m.channel_id] += 1
        where = channel.topic
        try:
            obj = json.loads(m.data)
        except (UnicodeDecodeError, json.JSONDecodeError) as e:
            self.error("message", where, f"#{m.sequence} at {m.log_time} ns is not JSON ({e})")
            return
        if not isinstance(obj, dict):
            self.error("message", where, f"#{m.sequence} is a JSON {type(obj).__name__}, not an object")
            return
        v = self.validators.get(channel.schema_id)
        if v is not None and not v.is_valid(obj):
            first = next(iter(v.iter_errors(obj)))
            path = "$" + "".join(f"[{p}]" if isinstance(p, int) else f".{p}" for p in first.instance_path)
            self.error("message", where, f"#{m.sequence} at {m.log_time} ns: {path}: {first.message}")
        if channel.topic in (PLAN_REQUEST.name, PLAN_REPLY.name):
            rid = obj.get("request_id")
            if not isinstance(rid, str):
                self.error("pairing", where, f"#{m.sequence} has no request_id")
            elif channel.topic == PLAN_REQUEST.name:
                self.request_ids[rid] += 1
            else:
                self.reply_ids[rid] += 1

    def record(self, r: Any) -> None:
        if isinstance(r, Chunk):
            self.chunks += 1
            if r.uncompressed_crc == 0:
                self.error("crc", f"chunk {self.chunks}", "has no CRC (uncompressed_crc = 0)")
            for inner in breakup_chunk(r, validate_crc=True):
                self.record(inner)
        elif isinstance(r, Schema):
            self.schema(r)  # once per id, wherever first seen (a channel without messages is only in the summary)
        elif isinstance(r, Channel):
            self.channel(r)
        elif isinstance(r, Message):
            self.message(r)
        elif isinstance(r, Metadata):
            self.metadata[r.name] = dict(r.metadata)
            self.metadata_records.append(r.name)
        elif isinstance(r, Attachment):
            self.attachments.add(r.name)
            self.attachment_records += 1
        elif isinstance(r, DataEnd):
            self.data_end = r
        elif isinstance(r, Statistics):
            self.statistics = r
        elif isinstance(r, Footer):
            self.footer = r

    # ---------------------------------------------------------- the file

    def read(self) -> None:
        with open(self.path, "rb") as fh:
            reader = StreamReader(fh, validate_crcs=True, emit_chunks=True)
            first = True
            try:
                for r in reader.records:
                    if first and not isinstance(r, Header):
                        self.error("structure", "file", f"first record is {type(r).__name__}, not Header")
                    first = False
                    self.record(r)
            except (EndOfFile, struct.error):
                self.error(
                    "structure",
                    "file",
                    "ends before its footer: the recorder was not closed (process "
                    "killed?); the records up to the last complete chunk were checked",
                )
            except CRCValidationError as e:
                self.error("crc", type(e.record).__name__, str(e))
            except McapError as e:
                self.error("structure", "file", f"unreadable record: {e}")
            except Exception as e:
                self.error("structure", "file", f"unreadable record ({type(e).__name__}: {e})")

    def summary(self) -> None:
        if self.footer is None:
            return
        if self.data_end is not None and self.data_end.data_section_crc == 0:
            self.error("crc", "DataEnd", "no data section CRC")
        if self.footer.summary_start == 0:
            self.error("summary", "Footer", "the file has no summary section")
            return
        if self.footer.summary_crc == 0:
            self.error("crc", "Footer", "no summary CRC")
        else:
            size = self.path.stat().st_size
            with open(self.path, "rb") as fh:
                fh.seek(self.footer.summary_start)
                covered = fh.read(size - MAGIC_BYTES - 4 - self.footer.summary_start)
            if zlib.crc32(covered) != self.footer.summary_crc:
                self.error("crc", "Footer", "summary CRC does not match the summary section")
        st = self.statistics
        if st is None:
            self.error("summary", "Statistics", "no Statistics record in the summary")
            return
        counted = sum(self.counts.values())
        if st.message_count != counted:
            self.error("summary", "Statistics", f"message_count {st.message_count}, but {counted} messages read")
        for cid, n in self.counts.items():
            if st.channel_message_counts.get(cid, 0) != n:
                self.error(
                    "summary",
                    "Statistics",
                    f"channel {self.channels[cid].topic}: {st.channel_message_counts.get(cid, 0)} counted, {n} read",
                )
        if st.chunk_count != self.chunks:
            self.error("summary", "Statistics", f"chunk_count {st.chunk_count}, but {self.chunks} chunks read")
        try:
            with open(self.path, "rb") as fh:
                summary = make_reader(fh).get_summary()
        except Exception as e:
            self.error("summary", "Footer", f"the summary cannot be read ({type(e).__name__}: {e})")
            return
        if summary is None:
            return
        if len(summary.chunk_indexes) != self.chunks:
            self.error("summary", "ChunkIndex", f"{len(summary.chunk_indexes)} chunk indexes for {self.chunks} chunks")
        if len(summary.metadata_indexes) != len(self.metadata_records):
            self.error(
                "summary",
                "MetadataIndex",
                f"{len(summary.metadata_indexes)} metadata indexes for {len(self.metadata_records)} metadata records",
            )
        if len(summary.attachment_indexes) != self.attachment_records:
            self.error(
                "summary",
                "AttachmentIndex",
                f"{len(summary.attachment_indexes)} attachment indexes for {self.attachment_records} attachments",
            )

    def conclude(self, readable: bool = True) -> CheckReport:
        if not readable:
            return CheckReport(self.path, tuple(self.errors), (), False, {}, 0, 0, 0)
        if SESSION_METADATA not in self.metadata:
            self.error("metadata", "file", f"no {SESSION_METADATA} metadata (version, commit, robot, config hash)")
        if CONFIG_ATTACHMENT not in self.attachments:
            self.error("metadata", "file", f"no {CONFIG_ATTACHMENT} attachment")
        for rid, n in self.request_ids.items():
            if n > 1:
                self.error("pairing", PLAN_REQUEST.name, f"request id {rid!r} used by {n} requests")
            replies = self.reply_ids.get(rid, 0)
            if replies == 0:
                self.error("pairing", PLAN_REPLY.name, f"no reply to request {rid!r}")
            elif replies > 1:
                self.error("pairing", PLAN_REPLY.name, f"{replies} replies to request {rid!r}; expected exactly one")
        for rid in self.reply_ids:
            if rid not in self.request_ids:
                self.error("pairing", PLAN_REPLY.name, f"reply to request {rid!r}, which was not recorded")
        recorder = self.metadata.get(RECORDER_METADATA, {})
        try:
            dropped = json.loads(recorder.get("dropped", "{}"))
        except json.JSONDecodeError:
            dropped = {}
        for topic, n in dropped.items():
            self.warn("drops", topic, f"{n} messages dropped by the recorder (queue full)")
        complete = self.footer is not None and self.footer.summary_start != 0
        return CheckReport(
            self.path,
            tuple(self.errors),
            tuple(self.warnings),
            complete,
            {self.channels[c].topic: n for c, n in self.counts.items()},
            self.chunks,
            len(self.request_ids),
            sum(self.reply_ids.values()),
            dict(self.suppressed),
        )


def check_session(path: str | Path, max_per_topic: int = 20) -> CheckReport:
    """Check a session file (see the module docstring); at most ``max_per_topic`` errors listed per topic and kind.

    Raises:
        RecordingError: the file cannot be opened.
    """
    p = Path(path)
    try:
        with open(p, "rb") as fh:
            magic = fh.read(MAGIC_BYTES)
    except OSError as e:
        raise RecordingError(f"cannot read {p}: {e.strerror}") from None
    checker = _Checker(p, max_per_topic)
    if magic != b"\x89MCAP0\r\n":
        checker.error("structure", "file", f"not an MCAP file (magic {magic!r})")
        return checker.conclude(readable=False)
    checker.read()
    checker.summary()
    return checker.conclude()


def check_sessions(paths: Iterable[str | Path]) -> list[CheckReport]:
    """:func:`check_session` of each file."""
    return [check_session(p) for p in paths]
