"""Scenes, format v1 (stepopt.scene): validation errors that name the field, and the JSON Schema.

Every bad scene a user can write is refused with a :class:`SceneError` whose ``field`` is the
JSON path to change; the schema ``stepopt/schemas/scene.schema.json`` refuses the same scenes
(except what a schema cannot express: overlapping soles, concave polygons) and accepts every
shipped example scene.
"""

from __future__ import annotations

import copy
import json
import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import jsonschema
import pytest

from services.protocol.schemas import load_schema
from stepopt.errors import SceneError
from stepopt.geometry.obstacles import Bar, Box, CircleHole, PolygonHole
from stepopt.scene import StanceGoal, load_scene, parse_scene

ROOT = Path(__file__).resolve().parents[1]
SCENES = sorted(p for p in (ROOT / "models/scenes").glob("*.json") if not p.name.endswith(".events.json"))

BASE: dict[str, Any] = {
    "version": 1,
    "start": {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}},
    "goal": {"x": 2.0, "y": 0.3, "theta": 0.3},
    "obstacles": [
        {"type": "circle_hole", "x": 1.0, "y": 0.0, "radius": 0.15},
        {"type": "polygon_hole", "vertices": [[0.9, -0.35], [1.4, -0.3], [1.35, 0.25], [0.95, 0.3]]},
        {"type": "bar", "x0": 0.8, "y0": -1, "x1": 0.8, "y1": 1, "radius": 0.03},
        {"type": "box", "x": 2, "y": 1, "z": 0.35, "sx": 0.8, "sy": 0.6, "sz": 0.7, "yaw": 0},
    ],
}


@pytest.fixture(scope="module")
def scene_schema() -> jsonschema.protocols.Validator:
    schema = load_schema("scene.schema.json")
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def mutate(fn: Callable[[dict], Any]) -> dict:
    s = copy.deepcopy(BASE)
    fn(s)
    return s


def _set(path: list, value: Any) -> Callable[[dict], None]:
    def f(s: dict) -> None:
        d = s
        for k in path[:-1]:
            d = d[k]
        d[path[-1]] = value

    return f


def _del(path: list) -> Callable[[dict], None]:
    def f(s: dict) -> None:
        d = s
        for k in path[:-1]:
            d = d[k]
        del d[path[-1]]

    return f


# (id, mutation, field the error must name, whether a JSON Schema can tell)
BAD = [
    ("missing start", _del(["start"]), "start", True),
    ("missing start.left", _del(["start", "left"]), "start.left", True),
    ("missing goal", _del(["goal"]), "goal", True),
    ("missing goal.theta", _del(["goal", "theta"]), "goal.theta", True),
    ("mistyped goal.x", _set(["goal", "x"], "2.0"), "goal.x", True),
    ("boolean goal.x", _set(["goal", "x"], True), "goal.x", True),
    ("null start.right.y", _set(["start", "right", "y"], None), "start.right.y", True),
    # NaN and Infinity are not JSON: the schema never sees them (load_scene refuses the literals).
    ("NaN goal.y", _set(["goal", "y"], math.nan), "goal.y", False),
    ("infinite obstacle x", _set(["obstacles", 0, "x"], math.inf), "obstacles[0].x", False),
    ("negative radius", _set(["obstacles", 0, "radius"], -0.1), "obstacles[0].radius", True),
    ("zero bar radius", _set(["obstacles", 2, "radius"], 0), "obstacles[2].radius", True),
    ("negative box size", _set(["obstacles", 3, "sy"], -0.6), "obstacles[3].sy", True),
    ("unknown obstacle type", _set(["obstacles", 1, "type"], "trench"), "obstacles[1].type", True),
    ("obstacles not a list", _set(["obstacles"], {"type": "bar"}), "obstacles", True),
    ("polygon of two vertices", _set(["obstacles", 1, "vertices"], [[0, 0], [1, 0]]), "obstacles[1].vertices", True),
    ("mistyped vertex", _set(["obstacles", 1, "vertices", 2], ["a", 0.2]), "obstacles[1].vertices[2]", True),
    ("bad foot width", _set(["foot"], {"length": 0.24, "width": -0.14}), "foot.width", True),
    ("unsupported version", _set(["version"], 2), "version", True),
    ("bad first foot", _set(["first"], "middle"), "first", True),
    ("overlapping start feet", _set(["start", "left", "y"], -0.05), "start", False),
    (
        "zero-area polygon",
        _set(["obstacles", 1, "vertices"], [[0.9, 0.0], [1.1, 0.0], [1.3, 0.0]]),
        "obstacles[1].vertices",
        False,
    ),
    (
        "repeated polygon vertex",
        _set(["obstacles", 1, "vertices"], [[0.9, -0.3], [1.3, -0.3], [1.3, -0.3], [1.1, 0.2]]),
        "obstacles[1].vertices",
        False,
    ),
    (
        "non-convex polygon",
        _set(["obstacles", 1, "vertices"], [[0.9, -0.35], [1.4, -0.3], [1.0, 0.0], [1.35, 0.25], [0.95, 0.3]]),
        "obstacles[1].vertices",
        False,
    ),
]


@pytest.mark.parametrize("mutation, field", [(m, f) for _, m, f, _ in BAD], ids=[b[0] for b in BAD])
def test_invalid_scene_error_names_the_field(mutation, field: str) -> None:
    with pytest.raises(SceneError) as err:
        parse_scene(mutate(mutation))
    assert err.value.field == field
    assert err.value.message  # says what is wrong
    assert err.value.to_json()["error"]["field"] == field


@pytest.mark.parametrize("mutation", [m for _, m, _, s in BAD if s], ids=[b[0] for b in BAD if b[3]])
def test_schema_refuses_what_the_parser_refuses(mutation, scene_schema) -> None:
    assert not scene_schema.is_valid(mutate(mutation))


def test_schema_accepts_the_base_scene(scene_schema) -> None:
    scene_schema.validate(BASE)
    parse_scene(BASE)


def test_scene_is_not_an_object() -> None:
    with pytest.raises(SceneError) as err:
        parse_scene([BASE])
    assert err.value.field == "scene"


@pytest.mark.parametrize(
    "text, what",
    [
        ('{"version": 1, "start": ', "invalid JSON"),
        ('{"version": 1, "goal": {"x": NaN, "y": 0, "theta": 0}}', "NaN"),
        ('{"version": 1, "goal": {"x": Infinity, "y": 0, "theta": 0}}', "Infinity"),
    ],
    ids=["truncated", "NaN literal", "Infinity literal"],
)
def test_load_scene_refuses_bad_json_text(tmp_path: Path, text: str, what: str) -> None:
    p = tmp_path / "bad.json"
    p.write_text(text)
    with pytest.raises(SceneError) as err:
        load_scene(p)
    assert err.value.field == "file"
    assert what in err.value.message


def test_load_scene_names_a_missing_file(tmp_path: Path) -> None:
    with pytest.raises(SceneError) as err:
        load_scene(tmp_path / "nope.json")
    assert err.value.field == "file"


def test_parsed_scene_has_the_obstacles_as_written() -> None:
    """Kinds, order and values survive parsing; a clockwise polygon is stored counter-clockwise."""
    obj = copy.deepcopy(BASE)
    obj["obstacles"][1]["vertices"].reverse()  # clockwise
    s = parse_scene(obj)
    assert [type(o) for o in s.obstacles] == [CircleHole, PolygonHole, Bar, Box]
    assert s.obstacles[0] == CircleHole(1.0, 0.0, 0.15)
    v = s.obstacles[1].vertices  # type: ignore[union-attr]
    area2 = sum(v[i][0] * v[(i + 1) % 4][1] - v[(i + 1) % 4][0] * v[i][1] for i in range(4))
    assert area2 > 0
    assert s.goal == StanceGoal(2.0, 0.3, 0.3)
    assert s.foot.length == 0.24 and s.foot.width == 0.14  # defaults


def test_scene_json_round_trip(scene_schema) -> None:
    """``to_json`` writes a valid v1 scene that parses back to the same scene."""
    s = parse_scene(BASE)
    out = s.to_json()
    scene_schema.validate(out)
    assert parse_scene(out).to_json() == out


@pytest.mark.parametrize("path", SCENES, ids=[p.name for p in SCENES])
def test_example_scene_is_valid(path: Path, scene_schema) -> None:
    """Every shipped scene validates against the schema and parses."""
    scene_schema.validate(json.loads(path.read_text()))
    load_scene(path)


def test_there_are_about_thirty_suite_scenes() -> None:
    assert len([p for p in SCENES if p.name.startswith("suite_")]) >= 30
