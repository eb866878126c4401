"""The session check: a real session passes; each way a file can be wrong is caught and named."""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

import pytest
from mcap.writer import CompressionType, Writer

from services.recording import protocol_schemas
from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.foxglove import stamp
from stepopt.record.layout import layout_topics, load_layout
from stepopt.record.reader import open_session
from stepopt.record.schemas import encode_schema, load_schema, recorded_schema, validator
from stepopt.record.session import SessionInfo
from stepopt.record.writer import Recorder, RecorderParams

from record_session import BuiltSession, build_session

ROOT = Path(__file__).resolve().parents[1]
T0 = 1_700_000_000_000_000_000


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> BuiltSession:
    return build_session(tmp_path_factory.mktemp("session") / "bar_moved.mcap")


def test_a_recorded_session_passes_and_holds_every_topic(built: BuiltSession) -> None:
    report = check_session(built.path)
    assert report.ok, str(report)
    assert report.complete and report.chunks > 10
    assert set(report.counts) == {t.name for t in T.TOPICS}  # the whole contract, each with messages
    assert (report.requests, report.replies) == (3, 3)
    assert report.counts[T.ROBOT_STATE.name] == built.states
    assert not report.warnings
    assert built.path.stat().st_size < 2_000_000


def test_every_message_validates_with_the_reference_validator_too(built: BuiltSession) -> None:
    """The check compiles schemas with jsonschema-rs; python-jsonschema must agree on the first and last messages."""
    by_topic = open_session(built.path).by_topic()
    validators = {
        name: validator(json.loads(recorded_schema(name, protocol_schemas()))) for name in {t.schema for t in T.TOPICS}
    }
    for topic, msgs in by_topic.items():
        v = validators[T.topic_named(topic).schema]
        for m in (msgs[0], msgs[-1]):
            errors = [e.message for e in v.iter_errors(m.data)]
            assert not errors, (topic, errors[:3])


def test_the_layout_topics_exist_in_the_session(built: BuiltSession) -> None:
    present = set(open_session(built.path).topics)
    assert layout_topics(load_layout(ROOT / "docs" / "foxglove_layout.json")) <= present


def _session(path: Path, write, compression: str = "zstd") -> Path:
    with Recorder(
        path,
        SessionInfo.create("hrp2like", {}, role="test"),
        RecorderParams(compression=compression),
        references=protocol_schemas(),
    ) as rec:
        write(rec)
    return path


def _request(rid: str) -> dict:
    scene = json.loads((ROOT / "models" / "scenes" / "suite_short.json").read_text())
    return {"version": 1, "scene": scene, "request_id": rid}


def _error_reply(rid: str) -> dict:
    return {"version": 1, "request_id": rid, "error": {"code": "infeasible", "message": "m", "field": ""}}


def _cube_scene(t: int, cube: dict) -> dict:
    entity = {
        "timestamp": stamp(t),
        "frame_id": "world",
        "id": "e",
        "lifetime": {"sec": 0, "nsec": 0},
        "frame_locked": False,
        "metadata": [],
        "arrows": [],
        "cubes": [cube],
        "spheres": [],
        "cylinders": [],
        "lines": [],
        "triangles": [],
        "texts": [],
        "models": [],
    }
    return {"deletions": [], "entities": [entity]}


def test_a_bad_message_is_named_with_its_topic_and_path(tmp_path: Path) -> None:
    good = {
        "pose": {"position": {"x": 0, "y": 0, "z": 0}, "orientation": {"x": 0, "y": 0, "z": 0, "w": 1}},
        "size": {"x": 1, "y": 1, "z": 1},
        "color": {"r": 1, "g": 0, "b": 0, "a": 1},
    }

    def write(rec: Recorder) -> None:
        rec.log(T.FOOTSTEPS, _cube_scene(T0, good), T0)
        rec.log(T.FOOTSTEPS, _cube_scene(T0 + 1, {k: v for k, v in good.items() if k != "pose"}), T0 + 1)
        rec.log(T.SOLVE_STATS, {"timestamp": stamp(T0), "request_id": "r"}, T0)

    report = check_session(_session(tmp_path / "bad.mcap", write))
    assert report.kinds() == {"message"}
    where = {(e.where, e.message.split(":")[0]) for e in report.errors}
    assert where == {
        (T.FOOTSTEPS.name, "#1 at 1700000000000000001 ns"),
        (T.SOLVE_STATS.name, "#0 at 1700000000000000000 ns"),
    }
    assert any("$.entities[0].cubes[0]" in e.message and "pose" in e.message for e in report.errors)


@pytest.mark.parametrize(
    "case, expected",
    [
        ("missing", "no reply to request 'r2'"),
        ("duplicate", "2 replies to request 'r1'; expected exactly one"),
        ("orphan", "reply to request 'r9', which was not recorded"),
        ("reused", "request id 'r1' used by 2 requests"),
    ],
)
def test_each_request_needs_exactly_one_reply(tmp_path: Path, case: str, expected: str) -> None:
    requests = {"missing": ["r1", "r2"], "duplicate": ["r1"], "orphan": ["r1"], "reused": ["r1", "r1"]}[case]
    replies = {"missing": ["r1"], "duplicate": ["r1", "r1"], "orphan": ["r1", "r9"], "reused": ["r1"]}[case]

    def write(rec: Recorder) -> None:
        for rid in requests:
            rec.log(T.PLAN_REQUEST, _request(rid))
        for rid in replies:
            rec.log(T.PLAN_REPLY, _error_reply(rid))

    report = check_session(_session(tmp_path / f"{case}.mcap", write))
    assert report.kinds() == {"pairing"}
    assert [e.message for e in report.errors] == [expected]


def _raw_file(
    path: Path, schema_name: str, schema: dict, topic: str, messages: list[dict], metadata: bool = True
) -> Path:
    with open(path, "wb") as fh:
        w = Writer(fh, enable_data_crcs=True)
        w.start()
        if metadata:
            w.add_metadata("stepopt.session", SessionInfo.create("r").metadata())
            w.add_attachment(0, 0, "config.json", "application/json", b"{}")
        sid = w.register_schema(schema_name, "jsonschema", encode_schema(schema))
        cid = w.register_channel(topic, "json", sid)
        for i, m in enumerate(messages):
            w.add_message(cid, log_time=i, data=json.dumps(m).encode(), publish_time=i)
        w.finish()
    return path


def test_a_missing_referenced_schema_is_an_error(tmp_path: Path) -> None:
    schema = json.loads(recorded_schema("stepopt.PlanRequest", protocol_schemas()))
    del schema["$defs"]["https://stepopt.dev/schemas/scene.schema.json"]
    report = check_session(
        _raw_file(tmp_path / "ref.mcap", "stepopt.PlanRequest", schema, T.PLAN_REQUEST.name, [_request("r1")])
    )
    assert "schema" in report.kinds()
    assert any("'scene.schema.json' does not resolve" in e.message for e in report.errors_of("schema"))


def test_schema_problems_a_viewer_or_the_contract_would_trip_on(tmp_path: Path) -> None:
    nullable = {"title": "stepopt.X", "type": "object", "properties": {"a": {"type": ["number", "null"]}}}
    report = check_session(_raw_file(tmp_path / "viewer.mcap", "stepopt.X", nullable, "/stepopt/x", [{"a": None}]))
    assert report.kinds() == {"viewer"}
    assert [w.kind for w in report.warnings] == ["topic"]  # not in the contract
    wrong = check_session(
        _raw_file(tmp_path / "topic.mcap", "foxglove.Log", load_schema("foxglove.Log"), T.FOOTSTEPS.name, [])
    )
    assert wrong.kinds() == {"topic"}
    bare = check_session(
        _raw_file(tmp_path / "bare.mcap", "foxglove.Log", load_schema("foxglove.Log"), T.LOG.name, [], metadata=False)
    )
    assert bare.kinds() == {"metadata"}


def test_corruption_and_truncation_are_caught(tmp_path: Path) -> None:
    def write(rec: Recorder) -> None:
        for i in range(200):
            rec.log(
                T.LOG,
                {
                    "timestamp": stamp(T0 + i),
                    "level": 2,
                    "message": f"line {i} " * 4,
                    "name": "n",
                    "file": "",
                    "line": i,
                },
                T0 + i,
            )

    for compression in ("none", "zstd"):
        path = _session(tmp_path / f"good-{compression}.mcap", write, compression)
        assert check_session(path).ok
        data = bytearray(path.read_bytes())
        at = data.index(b"line 100 ") if compression == "none" else len(data) // 3
        data[at] ^= 0x55
        bad = tmp_path / f"flipped-{compression}.mcap"
        bad.write_bytes(bytes(data))
        report = check_session(bad)
        assert not report.ok and report.kinds() & {"crc", "structure"}, str(report)
        if compression == "none":
            assert "crc" in report.kinds()
        cut = tmp_path / f"cut-{compression}.mcap"
        cut.write_bytes(path.read_bytes()[: len(data) // 2])
        truncated = check_session(cut)
        assert not truncated.complete and "structure" in truncated.kinds()
    not_mcap = tmp_path / "x.mcap"
    not_mcap.write_text("hello")
    assert check_session(not_mcap).kinds() == {"structure"}


def _one_log_session(path: Path, **writer_options: Any) -> Path:
    """A minimal session written by hand with ``Writer(**writer_options)``: the session metadata, a config
    attachment and one ``foxglove.Log`` message at t = 0 ns."""
    with open(path, "wb") as fh:
        w = Writer(fh, **writer_options)
        w.start()
        w.add_metadata("stepopt.session", SessionInfo.create("r").metadata())
        w.add_attachment(0, 0, "config.json", "application/json", b"{}")
        sid = w.register_schema("foxglove.Log", "jsonschema", recorded_schema("foxglove.Log"))
        cid = w.register_channel(T.LOG.name, "json", sid)
        w.add_message(
            cid,
            0,
            json.dumps(
                {"timestamp": stamp(0), "level": 2, "message": "m", "name": "n", "file": "", "line": 0}
            ).encode(),
            0,
        )
        w.finish()
    return path


def test_files_without_crcs_are_flagged(tmp_path: Path) -> None:
    path = _one_log_session(tmp_path / "nocrc.mcap", compression=CompressionType.NONE, enable_crcs=False)
    report = check_session(path)
    assert report.kinds() == {"crc"}
    assert {e.where for e in report.errors} >= {"chunk 1", "DataEnd", "Footer"}


def test_a_summary_without_indexes_is_flagged(tmp_path: Path) -> None:
    from mcap.writer import IndexType

    path = _one_log_session(tmp_path / "noindex.mcap", index_types=IndexType.NONE, enable_data_crcs=True)
    report = check_session(path)
    assert report.kinds() == {"summary"}
    assert {e.where for e in report.errors} == {"ChunkIndex", "MetadataIndex", "AttachmentIndex"}
