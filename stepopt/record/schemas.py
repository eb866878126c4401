"""The JSON Schemas of the recorded messages: loading, bundling, resolving, validating.

Two families live in ``stepopt/record/schemas/``:

- ``foxglove/<Name>.json``: Foxglove's well-known schemas (``foxglove.SceneUpdate``, ...),
  vendored unchanged at a pinned commit (see ``foxglove/README.md``); self-contained.
- ``stepopt/<Name>.json``: stepopt's own (``stepopt.PlanRequest``, ...). Those of the plan
  request and reply reference the wire protocol's schemas (``protocol-*.schema.json``, which
  belong to the app layer, ``services/protocol/schemas``) by absolute ``$id``.

A schema stored in an MCAP file must stand alone (a reader has nothing else), so
:func:`bundled` embeds every schema it references, transitively, under ``$defs`` keyed
by the referenced URI, each keeping its own ``$id`` — a JSON Schema 2020-12 *compound
schema document*: references resolve inside the document, never over the network.
Where the referenced schemas come from is the caller's: a :class:`referencing.Registry`
(default :func:`formats_registry`, the library's file formats ``stepopt/schemas``: scene,
plan, ...). The library does not know the wire protocol: a process that records plan
requests and replies passes the protocol's registry (``services.recording.protocol_schemas``).

The viewers (Foxglove, Lichtblick) ignore ``$defs``/``allOf``/``oneOf`` at object level
and read only ``properties`` (see :mod:`stepopt.record.viewer`), so our schemas declare
viewer-friendly ``properties`` and put the full protocol contract in a combinator.
"""

from __future__ import annotations

import json
from collections.abc import Iterable, Iterator
from importlib import resources
from importlib.resources.abc import Traversable
from typing import Any
from urllib.parse import urldefrag, urljoin

import jsonschema
import jsonschema_rs
from referencing import Registry, Resource
from referencing.exceptions import Unresolvable
from referencing.jsonschema import DRAFT202012

from stepopt.record.errors import RecordingError

SCHEMA_ENCODING = "jsonschema"
"""MCAP schema encoding of every recorded channel (``mcap.well_known.SchemaEncoding.JSONSchema``)."""
MESSAGE_ENCODING = "json"
"""MCAP message encoding of every recorded channel (``mcap.well_known.MessageEncoding.JSON``)."""

FORMATS_BASE_URI = "https://stepopt.dev/schemas/"
"""Base URI under which :func:`formats_registry` holds each library format (``<base><file name>``)."""

_FAMILIES = {"foxglove": "foxglove", "stepopt": "stepopt"}
_NOT_SUBSCHEMAS = frozenset({"enum", "const", "default", "examples"})


def schema_file(name: str) -> str:
    """Package path ``schemas/<family>/<Name>.json`` of schema ``name`` (``foxglove.Log``, ``stepopt.SolveStats``)."""
    family, _, short = name.partition(".")
    if family not in _FAMILIES or not short or "/" in short or "." in short:
        raise RecordingError(f"schema {name!r}: expected 'foxglove.<Name>' or 'stepopt.<Name>'")
    return f"schemas/{_FAMILIES[family]}/{short}.json"


def load_schema(name: str) -> dict[str, Any]:
    """The schema ``name`` as shipped (not bundled).

    Raises:
        RecordingError: no such schema in the package, or it is not JSON.
    """
    path = resources.files("stepopt.record").joinpath(schema_file(name))
    try:
        text = path.read_text(encoding="utf-8")
    except FileNotFoundError:
        raise RecordingError(f"schema {name!r}: no file {schema_file(name)} in stepopt/record") from None
    try:
        schema = json.loads(text)
    except json.JSONDecodeError as e:
        raise RecordingError(f"schema {name!r}: {schema_file(name)} is not JSON ({e})") from None
    if schema.get("title") != name:
        raise RecordingError(f"schema {name!r}: {schema_file(name)} has title {schema.get('title')!r}")
    return schema


def registry_of(entries: Iterable[Traversable], base_uri: str) -> Registry:
    """A registry of the schema files ``entries`` (JSON Schema 2020-12 by default), each under
    ``base_uri + file name`` and, when it differs, its own ``$id``; entries not ending in ``.json`` are skipped."""
    reg: Registry = Registry()
    for entry in entries:
        if not entry.name.endswith(".json"):
            continue
        contents = json.loads(entry.read_text(encoding="utf-8"))
        resource = Resource.from_contents(contents, default_specification=DRAFT202012)
        reg = reg.with_resource(base_uri + entry.name, resource)
        own_id = contents.get("$id")
        if isinstance(own_id, str) and own_id != base_uri + entry.name:
            reg = reg.with_resource(own_id, resource)
    return reg


def formats_registry() -> Registry:
    """The library's file formats (``stepopt/schemas/*.schema.json``), each under ``FORMATS_BASE_URI + file name``
    and its own ``$id``: what a recorded schema may reference without the app layer."""
    return registry_of(resources.files("stepopt").joinpath("schemas").iterdir(), FORMATS_BASE_URI)


def iter_refs(schema: Any, base: str = "") -> Iterator[tuple[str, str]]:
    """Every ``(base URI, $ref)`` in ``schema``, the base following nested ``$id``s.

    Values of ``enum``, ``const``, ``default`` and ``examples`` are data, not schemas, and are skipped.
    """
    if isinstance(schema, dict):
        own = schema.get("$id")
        if isinstance(own, str):
            base = urljoin(base, own)
        ref = schema.get("$ref")
        if isinstance(ref, str):
            yield base, ref
        for key, value in schema.items():
            if key not in _NOT_SUBSCHEMAS:
                yield from iter_refs(value, base)
    elif isinstance(schema, list):
        for item in schema:
            yield from iter_refs(item, base)


def bundled(schema: dict[str, Any], source: Registry | None = None) -> dict[str, Any]:
    """``schema`` with every schema it references (transitively) embedded under ``$defs``.

    ``source`` holds the referable schemas (default: :func:`formats_registry`). References
    inside ``schema`` itself (``#/...``) stay as they are; a self-contained schema comes back
    unchanged.

    Raises:
        RecordingError: a reference names a schema that ``source`` does not hold.
    """
    source = formats_registry() if source is None else source
    out = json.loads(json.dumps(schema))  # a deep copy the caller's dict never sees
    root = out.get("$id", "")
    defs: dict[str, Any] = out.setdefault("$defs", {})
    todo = [out]
    embedded = {root}
    while todo:
        current = todo.pop()
        for base, ref in list(iter_refs(current, root if current is out else "")):
            uri = urldefrag(urljoin(base, ref)).url
            if not uri or uri in embedded:
                continue
            try:
                contents = source.contents(uri)
            except (LookupError, Unresolvable):  # referencing's NoSuchResource is a KeyError
                raise RecordingError(
                    f"schema {schema.get('title')!r}: $ref {ref!r} names {uri}, which the given "
                    "schema registry does not hold (plan requests and replies reference the wire "
                    "protocol's schemas: record them with services.recording.protocol_schemas())"
                ) from None
            copy = json.loads(json.dumps(contents))
            copy["$id"] = uri
            copy.pop("$schema", None)
            defs[uri] = copy
            embedded.add(uri)
            todo.append(copy)
    if not defs:
        del out["$defs"]
    return out


def encode_schema(schema: dict[str, Any]) -> bytes:
    """Compact UTF-8 JSON of a (bundled) schema, as stored in an MCAP Schema record."""
    return json.dumps(schema, separators=(",", ":"), ensure_ascii=False).encode("utf-8")


def recorded_schema(name: str, references: Registry | None = None) -> bytes:
    """The bytes to register for schema ``name``: the shipped schema, bundled with what it references
    (from ``references``, default :func:`formats_registry`), compact.

    Raises:
        RecordingError: unknown schema, or a reference ``references`` does not hold.
    """
    return encode_schema(bundled(load_schema(name), references))


def unresolved_refs(schema: dict[str, Any]) -> list[str]:
    """The ``$ref``s of a stand-alone ``schema`` that do not resolve inside it (empty if all do).

    Nothing is fetched: a reference to anything the document does not contain is unresolved.
    """
    root = schema.get("$id", "") if isinstance(schema.get("$id"), str) else ""
    resource = Resource.from_contents(schema, default_specification=DRAFT202012)
    registry = Registry().with_resource(root, resource).crawl()
    missing = []
    for base, ref in iter_refs(schema, root):
        try:
            registry.resolver(base_uri=base).lookup(ref)
        except Unresolvable:
            missing.append(ref)
    return missing


def validator(schema: dict[str, Any]) -> jsonschema.protocols.Validator:
    """A validator of a stand-alone ``schema`` (its dialect, or 2020-12), resolving nothing outside it.

    Raises:
        RecordingError: the schema is not a valid JSON Schema.
    """
    cls = jsonschema.validators.validator_for(schema, default=jsonschema.Draft202012Validator)
    try:
        cls.check_schema(schema)
    except jsonschema.SchemaError as e:
        raise RecordingError(f"schema {schema.get('title')!r} is not a valid JSON Schema: {e.message}") from None
    return cls(schema, registry=Registry())


def _no_retrieval(uri: str) -> Any:
    raise RecordingError(f"$ref {uri} is not in the schema; a recorded schema must carry every schema it references")


def fast_validator(schema: dict[str, Any]) -> Any:
    """A compiled validator of a stand-alone ``schema`` (jsonschema-rs: ~80 times faster than :func:`validator`).

    Nothing is fetched: a ``$ref`` outside the document fails here.

    Raises:
        RecordingError: the schema cannot be compiled (invalid, or a reference does not resolve).
    """
    try:
        return jsonschema_rs.validator_for(schema, retriever=_no_retrieval)
    except (jsonschema_rs.ValidationError, jsonschema_rs.ReferencingError, ValueError) as e:
        first = str(e).splitlines()[0] if str(e) else type(e).__name__
        raise RecordingError(f"schema {schema.get('title')!r} cannot be compiled: {first}") from None
