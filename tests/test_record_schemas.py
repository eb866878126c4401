"""The recorded schemas: vendored unchanged, bundled stand-alone, valid, resolvable, and loadable by the viewers."""

from __future__ import annotations

import copy
import hashlib
import json
import re
from importlib import resources

import pytest

from services.protocol.schemas import load_schema as load_protocol_schema
from services.recording import protocol_schemas
from stepopt.record.errors import RecordingError
from stepopt.record.schemas import (
    bundled,
    fast_validator,
    load_schema,
    recorded_schema,
    unresolved_refs,
    validator,
)
from stepopt.record.topics import TOPICS
from stepopt.record.viewer import viewer_problems

SCHEMAS = sorted({t.schema for t in TOPICS})
FOXGLOVE = resources.files("stepopt.record").joinpath("schemas", "foxglove")


def _git_blob(data: bytes) -> str:
    return hashlib.sha1(b"blob %d\0" % len(data) + data).hexdigest()


def test_vendored_foxglove_schemas_are_the_pinned_files() -> None:
    readme = FOXGLOVE.joinpath("README.md").read_text(encoding="utf-8")
    pinned = dict(re.findall(r"\| `(\w+\.json)` \| `([0-9a-f]{40})` \|", readme))
    assert re.search(r"\b[0-9a-f]{40}\b", readme.split("|")[0]), "README names the pinned commit"
    assert "MIT License" in FOXGLOVE.joinpath("LICENSE").read_text(encoding="utf-8")
    shipped = sorted(p.name for p in FOXGLOVE.iterdir() if p.name.endswith(".json"))
    assert shipped == sorted(pinned)
    for name, blob in pinned.items():
        assert _git_blob(FOXGLOVE.joinpath(name).read_bytes()) == blob, f"{name} differs from the pinned commit"
    used = {s.split(".", 1)[1] + ".json" for s in SCHEMAS if s.startswith("foxglove.")}
    assert used == set(pinned), "vendor exactly the Foxglove schemas the topics use"


@pytest.mark.parametrize("name", SCHEMAS)
def test_every_topic_schema_is_stand_alone_valid_and_viewer_loadable(name: str) -> None:
    schema = json.loads(recorded_schema(name, protocol_schemas()))
    assert schema["title"] == name
    validator(schema)  # a valid JSON Schema (meta-schema check)
    fast_validator(schema)
    assert unresolved_refs(schema) == []
    assert viewer_problems(schema) == []


def test_the_library_bundles_without_the_app_layer_and_names_what_plan_topics_need() -> None:
    """stepopt.record knows the library's formats only; the plan topics reference the wire protocol's schemas."""
    for name in SCHEMAS:
        if name in ("stepopt.PlanRequest", "stepopt.PlanReply"):
            with pytest.raises(RecordingError, match="protocol_schemas"):
                recorded_schema(name)
        else:
            assert json.loads(recorded_schema(name)) == json.loads(recorded_schema(name, protocol_schemas()))


def test_bundling_embeds_the_protocol_schemas_a_record_schema_references() -> None:
    schema = bundled(load_schema("stepopt.PlanReply"), protocol_schemas())
    assert sorted(schema["$defs"]) == sorted(
        f"https://stepopt.dev/schemas/{f}"
        for f in ("protocol-plan-reply.schema.json", "protocol-error.schema.json", "plan.schema.json")
    )
    v = fast_validator(schema)
    reply = {
        "version": 1,
        "request_id": "a",
        "footsteps": [{"side": "left", "x": 0.0, "y": 0.1, "theta": 0.0}],
        "foot": {"length": 0.24, "width": 0.14},
        "stats": {"solve_ms": 1.0, "iterations": 3, "solver": "sqp", "status": "ok", "warm": True, "verified": True},
    }
    error = {"version": 1, "request_id": "a", "error": {"code": "infeasible", "message": "m", "field": ""}}
    assert v.is_valid(reply) and v.is_valid(error)
    assert not v.is_valid({**reply, "footsteps": [{"side": "up", "x": 0.0, "y": 0.1, "theta": 0.0}]})
    assert not v.is_valid({**error, "error": {"code": "boom", "message": "m", "field": ""}})
    assert not v.is_valid({k: v for k, v in reply.items() if k != "request_id"})
    request = fast_validator(bundled(load_schema("stepopt.PlanRequest"), protocol_schemas()))
    scene = {
        "start": {"left": {"x": 0, "y": 0.1, "theta": 0}, "right": {"x": 0, "y": -0.1, "theta": 0}},
        "goal": {"x": 1, "y": 0, "theta": 0},
        "obstacles": [{"type": "polygon_hole", "vertices": [[1, 1], [2, 1], [2, 2]]}],
    }
    assert request.is_valid({"version": 1, "scene": scene, "request_id": "a"})
    assert not request.is_valid({"version": 1, "scene": scene})  # a recorded request carries its id
    assert not request.is_valid({"version": 1, "scene": {**scene, "obstacles": [{"type": "pit"}]}, "request_id": "a"})


def test_a_missing_referenced_schema_is_an_error_not_a_warning() -> None:
    schema = bundled(load_schema("stepopt.PlanRequest"), protocol_schemas())
    broken = copy.deepcopy(schema)
    del broken["$defs"]["https://stepopt.dev/schemas/scene.schema.json"]
    assert unresolved_refs(broken) == ["scene.schema.json"]
    with pytest.raises(RecordingError, match="cannot be compiled"):
        fast_validator(broken)
    with pytest.raises(RecordingError, match="registry does not hold"):
        bundled(
            {
                "title": "stepopt.X",
                "type": "object",
                "properties": {},
                "allOf": [{"$ref": "https://stepopt.dev/schemas/nothing.schema.json"}],
            },
            protocol_schemas(),
        )


def test_viewer_rules_refuse_what_the_viewer_parser_throws_on() -> None:
    # The wire protocol's own request schema uses $ref in properties: the viewers would refuse the topic.
    assert any(
        "scene" in p
        for p in viewer_problems(bundled(load_protocol_schema("protocol-plan-request.schema.json"), protocol_schemas()))
    )
    ok = {
        "type": "object",
        "properties": {
            "a": {"type": "number"},
            "b": {"type": "array", "items": {"type": "string"}},
            "e": {"oneOf": [{"const": 0}, {"const": 1}]},
            "d": {"type": "string", "contentEncoding": "base64"},
        },
    }
    assert viewer_problems(ok) == []
    bad = {
        "nullable": {"type": ["number", "null"]},
        "ref": {"$ref": "#/$defs/x"},
        "untyped_enum": {"enum": ["left", "right"]},
        "nested_array": {"type": "array", "items": {"type": "array", "items": {"type": "number"}}},
        "string_enum_oneof": {"oneOf": [{"const": "a"}]},
        "object_without_properties": {"type": "object"},
        "zstd": {"type": "string", "contentEncoding": "zstd"},
    }
    for field, sub in bad.items():
        problems = viewer_problems({"type": "object", "properties": {field: sub}})
        assert problems and problems[0].startswith(field), (field, problems)
    assert viewer_problems({"type": "array"})


def test_unknown_schema_names_are_domain_errors() -> None:
    with pytest.raises(RecordingError, match="expected 'foxglove"):
        load_schema("ros.Marker")
    with pytest.raises(RecordingError, match="no file"):
        load_schema("foxglove.PointCloud")
