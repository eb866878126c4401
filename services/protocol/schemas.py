"""JSON Schemas of the wire messages, and validators that resolve references between them.

The protocol's schemas are the files ``services/protocol/schemas/protocol-*.schema.json``;
they reference the library's formats (``stepopt/schemas/scene.schema.json``,
``plan.schema.json``) by file name (``"$ref": "scene.schema.json"``), and
:func:`validator` resolves those names inside the two packages, never over the network. The service checks
requests by hand (faster than schema validation); these validators are for
tests and for tools in other languages.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

import jsonschema
from referencing import Registry

from stepopt.record.schemas import registry_of

BASE_URI = "https://stepopt.dev/schemas/"
"""Base URI of the protocol schemas' ``$id``; sibling files resolve against it."""

SCHEMAS = {
    "plan-request": "protocol-plan-request.schema.json",
    "plan-reply": "protocol-plan-reply.schema.json",
    "error": "protocol-error.schema.json",
    "target": "protocol-target.schema.json",
    "plan-update": "protocol-plan-update.schema.json",
    "footstep": "protocol-footstep.schema.json",
}
"""Message name -> schema file name."""


SCHEMA_DIRS = (("services.protocol", "schemas"), ("stepopt", "schemas"))
"""Packages and folders holding the schema files: the protocol's, then the library's formats."""


def _schema_files() -> dict[str, Any]:
    """File name -> traversable, over :data:`SCHEMA_DIRS` (names are unique across them)."""
    out: dict[str, Any] = {}
    for package, folder in SCHEMA_DIRS:
        for entry in resources.files(package).joinpath(folder).iterdir():
            if entry.name.endswith(".json"):
                out.setdefault(entry.name, entry)
    return out


def load_schema(file_name: str) -> dict[str, Any]:
    """Read one schema file (protocol or library format) by its file name."""
    files = _schema_files()
    if file_name not in files:
        raise KeyError(f"no schema file {file_name!r}; known: {sorted(files)}")
    return json.loads(files[file_name].read_text(encoding="utf-8"))


def registry() -> Registry:
    """All schema files, each under ``BASE_URI + file name`` and its own ``$id``."""
    return registry_of(_schema_files().values(), BASE_URI)


def validator(message: str) -> jsonschema.protocols.Validator:
    """A validator of ``message`` (a key of :data:`SCHEMAS`), with references resolved locally."""
    schema = load_schema(SCHEMAS[message])
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema, registry=registry(), format_checker=cls.FORMAT_CHECKER)
