"""Will a viewer load a channel with this JSON Schema? The rules of Foxglove's and Lichtblick's parser.

For a ``json`` channel, Lichtblick (``packages/mcap-support/src/parseJsonSchema.ts``, the
same code as Foxglove Studio's ``@foxglove/mcap-support``) turns the channel's JSON Schema
into message datatypes before it shows a single message, and **refuses the whole topic**
when the schema is outside what it understands. It walks only ``type``, ``properties``,
``items``, ``oneOf`` and ``contentEncoding``; everything else (``required``, ``$defs``,
``allOf``, ``$ref`` at object level, bounds) is ignored. It requires:

- an object schema: ``"type": "object"`` with a ``properties`` map;
- each property: ``boolean``, ``number``, ``integer``, ``string`` (``contentEncoding``
  absent or ``base64``), an object schema (recursively), or an ``array`` whose ``items``
  is ``boolean``, ``number``, ``integer``, a plain ``string`` or an object schema; or a
  ``oneOf`` whose alternatives all have a numeric ``const`` (an enum);
- so: no ``$ref``, no ``"type": [..., "null"]``, no untyped ``enum``, no arrays of arrays
  in ``properties`` (put such constraints in an object-level combinator instead).

This module is a port of those rules (hand-written: the parser is TypeScript); it reports
what the parser would throw on, each with the JSON path of the field.
"""

from __future__ import annotations

from typing import Any

_SCALARS = frozenset({"boolean", "number", "integer"})


def viewer_problems(schema: Any, path: str = "") -> list[str]:
    """Why the viewers would refuse a topic with this (object) schema; empty when they accept it."""
    where = path or "(root)"
    if not isinstance(schema, dict) or schema.get("type") != "object":
        got = schema.get("type") if isinstance(schema, dict) else type(schema).__name__
        return [f'{where}: expected "type": "object", got {got!r}']
    properties = schema.get("properties")
    if not isinstance(properties, dict):
        return [f'{where}: an object schema needs a "properties" map']
    problems: list[str] = []
    for name, field in properties.items():
        problems.extend(_field_problems(field, f"{path}.{name}" if path else name))
    return problems


def _field_problems(field: Any, path: str) -> list[str]:
    if not isinstance(field, dict):
        return [f"{path}: a property schema must be an object"]
    one_of = field.get("oneOf")
    if isinstance(one_of, list):
        if all(isinstance(alt, dict) and _is_number(alt.get("const")) for alt in one_of):
            return []
        return [f"{path}: oneOf alternatives must all have numeric const values"]
    kind = field.get("type")
    if not isinstance(kind, str):
        return [f"{path}: unsupported type {kind!r} (give a single type; no $ref or type lists in properties)"]
    if kind in _SCALARS:
        return []
    if kind == "string":
        encoding = field.get("contentEncoding")
        return [] if encoding in (None, "base64") else [f"{path}: unsupported contentEncoding {encoding!r}"]
    if kind == "object":
        return viewer_problems(field, path)
    if kind == "array":
        items = field.get("items")
        if not isinstance(items, dict):
            return [f'{path}: an array needs an "items" schema']
        item_kind = items.get("type")
        if isinstance(item_kind, str) and item_kind in _SCALARS:
            return []
        if item_kind == "string":
            return [] if items.get("contentEncoding") is None else [f"{path}[]: contentEncoding on array items"]
        if item_kind == "object":
            return viewer_problems(items, f"{path}[]")
        return [f"{path}[]: unsupported array item type {item_kind!r} (no $ref, arrays of arrays or type lists)"]
    return [f"{path}: unsupported type {kind!r} (give a single type; no $ref or type lists in properties)"]


def _is_number(value: Any) -> bool:
    return isinstance(value, int | float) and not isinstance(value, bool)
