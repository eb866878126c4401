"""The scene's JSON Schema (``stepopt/schemas/scene.schema.json``) as a check that names the field.

:func:`schema_errors` validates a scene object (draft 2020-12, :mod:`jsonschema`) and turns
each violation into a :class:`~stepopt.errors.SceneError` whose ``field`` is the JSON path
(``obstacles[0].raduis``) and whose message says what to change; an unknown key gets the
nearest known one (``did you mean 'radius'?``). The obstacle part of the schema is built
from the registered kinds (:func:`stepopt.geometry.obstacles.obstacle_kinds`): a built-in
kind is checked against its entry ``$defs/<type>`` of the file, a kind added by a user
against its ``schema`` class attribute.
"""

from __future__ import annotations

import copy
import functools
import json
from collections.abc import Iterator, Mapping, Sequence
from typing import Any

import jsonschema

from stepopt.config import suggestion
from stepopt.errors import SceneError
from stepopt.formats import load_schema
from stepopt.geometry.obstacles import obstacle_kinds
from stepopt.geometry.obstacles.kind import unknown_key_message

ROOT_ORDER = ("version", "start", "goal", "foot", "obstacles", "first")
"""Root keys in the order a reader checks them: the first error reported is the first in this order."""

_RANK = {"additionalProperties": 0, "required": 1, "type": 2, "const": 3, "enum": 3}
"""At one place, an unknown key is reported before a missing one (``raduis`` explains ``radius``)."""


def path_text(path: Sequence[str | int]) -> str:
    """``["obstacles", 0, "radius"]`` -> ``"obstacles[0].radius"`` (``""`` for the root)."""
    out = ""
    for p in path:
        out += f"[{p}]" if isinstance(p, int) else (f".{p}" if out else str(p))
    return out


def _kinds_key() -> tuple[tuple[str, int], ...]:
    return tuple((name, id(cls)) for name, cls in obstacle_kinds().items())


def scene_schema() -> dict[str, Any]:
    """The scene schema with ``$defs/obstacle`` made of the registered kinds."""
    return copy.deepcopy(_schema(_kinds_key()))


@functools.lru_cache(maxsize=8)
def _schema(kinds: tuple[tuple[str, int], ...]) -> dict[str, Any]:
    schema = load_schema("scene.schema.json")
    defs = schema["$defs"]
    branches = []
    for name, cls in obstacle_kinds().items():
        own = getattr(cls, "schema", None)
        then: Mapping[str, Any] = (
            own if own is not None else ({"$ref": f"#/$defs/{name}"} if name in defs else {"type": "object"})
        )
        branches.append({"if": {"properties": {"type": {"const": name}}, "required": ["type"]}, "then": dict(then)})
    defs["obstacle"] = {
        "type": "object",
        "required": ["type"],
        "properties": {"type": {"enum": [name for name, _ in kinds]}},
        "allOf": branches,
    }
    return schema


@functools.lru_cache(maxsize=8)
def _validator(kinds: tuple[tuple[str, int], ...]) -> jsonschema.protocols.Validator:
    schema = _schema(kinds)
    jsonschema.Draft202012Validator.check_schema(schema)
    return jsonschema.Draft202012Validator(schema)


def _json_type(v: Any) -> str:
    if v is None:
        return "null"
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, dict):
        return "an object"
    if isinstance(v, list):
        return "a list"
    if isinstance(v, str):
        return "a string"
    return f"the number {v!r}" if isinstance(v, int | float) else type(v).__name__


def _article(t: str) -> str:
    return f"an {t}" if t[0] in "aeiou" else f"a {t}"


def _known(schema: Mapping[str, Any]) -> list[str]:
    return list(schema.get("properties", {}))


def _what(path: list[str | int], inst: dict) -> str:
    """What the object at ``path`` is, for a message: ``a scene``, ``a circle_hole``, ``a stance goal``."""
    if not path:
        return "a scene"
    if path[0] == "obstacles" and len(path) == 2 and isinstance(inst.get("type"), str):
        return f"a {inst['type']}"
    if path == ["goal"]:
        return "a hand goal" if "hand" in inst else "a stance goal"
    if path[0] == "start" and len(path) == 2:
        return "a pose"
    return path_text(path)


def _to_scene_error(e: jsonschema.ValidationError) -> SceneError:
    path = list(e.absolute_path)
    where = path_text(path)
    v, inst = e.validator, e.instance
    if v == "additionalProperties" and isinstance(inst, dict):
        known = _known(e.schema)
        key = next(k for k in inst if k not in known)
        what = _what(path, inst)
        return SceneError(path_text([*path, key]), unknown_key_message(key, known, what))
    if v == "required" and isinstance(inst, dict):
        key = next(k for k in e.validator_value if k not in inst)
        return SceneError(path_text([*path, key]), "missing (required)")
    if (
        not isinstance(inst, dict | list)
        and path
        and isinstance(path[-1], int)
        and (
            (len(path) >= 2 and path[-2] == "hand")
            or (len(path) >= 3 and isinstance(path[-2], int) and path[-3] == "vertices")
        )
    ):
        # a coordinate of a point ([x, y, z] hand, [x, y] vertex): name the point
        return SceneError(path_text(path[:-1]), f"expected numbers, got {_json_type(inst)} at index {path[-1]}")
    if v == "type":
        names = {"array": "list", "integer": "integer", "number": "number", "object": "object", "string": "string"}
        want = " or ".join(
            names.get(t, t) for t in ([e.validator_value] if isinstance(e.validator_value, str) else e.validator_value)
        )
        return SceneError(where or "scene", f"expected {_article(want)}, got {_json_type(inst)}")
    if v == "const" and path == ["version"]:
        return SceneError("version", f"unsupported scene version {inst!r}; this planner reads version 1")
    if v == "enum":
        choices = list(e.validator_value)
        if path and path[-1] == "type" and len(path) > 1 and path[0] == "obstacles":
            hint = suggestion(inst, choices) if isinstance(inst, str) else ""
            return SceneError(where, f"unknown obstacle type {inst!r}; {hint}expected one of {', '.join(choices)}")
        hint = suggestion(inst, [str(c) for c in choices]) if isinstance(inst, str) else ""
        return SceneError(where, f"must be one of {', '.join(repr(c) for c in choices)}; {hint}got {inst!r}")
    if v == "exclusiveMinimum":
        return SceneError(where, f"must be > {e.validator_value}, got {inst!r}")
    if v in ("minItems", "maxItems") and isinstance(inst, list):
        items = e.schema.get("minItems"), e.schema.get("maxItems")
        span = (
            f"{items[0]} to {items[1]}"
            if None not in items
            else (f"at least {items[0]}" if items[0] is not None else f"at most {items[1]}")
        )
        return SceneError(where, f"expected {span} items, got {len(inst)}")
    return SceneError(where or "scene", e.message)


def _order(e: jsonschema.ValidationError) -> tuple:
    path = list(e.absolute_path)
    root = ROOT_ORDER.index(path[0]) if path and path[0] in ROOT_ORDER else (-1 if not path else len(ROOT_ORDER))
    rest = tuple((0, p, "") if isinstance(p, int) else (1, 0, str(p)) for p in path[1:])
    return (root, rest, _RANK.get(str(e.validator), 9))


def _leaves(errors: Iterator[jsonschema.ValidationError]) -> Iterator[jsonschema.ValidationError]:
    """The errors themselves, and for a failed ``if``/``then`` branch its inner errors (not the wrapper)."""
    for e in errors:
        if e.context:
            yield from _leaves(iter(e.context))
        else:
            yield e


def schema_errors(obj: Any) -> list[SceneError]:
    """Every violation of the scene schema by ``obj``, first the one a reader meets first (empty: valid)."""
    validator = _validator(_kinds_key())
    errors = sorted(_leaves(validator.iter_errors(obj)), key=_order)
    out, seen = [], set()
    for e in errors:
        se = _to_scene_error(e)
        if (se.field, se.message) not in seen:
            seen.add((se.field, se.message))
            out.append(se)
    return out


def validate_scene_json(obj: Any) -> None:
    """Check ``obj`` against the scene schema.

    Raises:
        SceneError: the first violation (see :func:`schema_errors`).
    """
    errors = schema_errors(obj)
    if errors:
        raise errors[0]


def schema_text() -> str:
    """The schema in use (with the registered obstacle kinds), as indented JSON."""
    return json.dumps(scene_schema(), indent=2)
