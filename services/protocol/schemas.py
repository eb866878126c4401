"""JSON Schemas of the wire messages, and validators that resolve references between them.

The schemas are files ``stepopt/schemas/*.schema.json``. They reference each
other by file name (``"$ref": "scene.schema.json"``); :func:`validator` resolves
those names inside the package, never over the network. The service checks
requests by hand (faster than schema validation); these validators are for
tests and for tools in other languages.
"""

from __future__ import annotations

import json
from importlib import resources
from typing import Any

import jsonschema
from referencing import Registry, Resource
from referencing.jsonschema import DRAFT202012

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


def load_schema(file_name: str) -> dict[str, Any]:
    """Read one schema file of ``stepopt/schemas``."""
    return json.loads(resources.files("stepopt").joinpath("schemas", file_name).read_text(encoding="utf-8"))


def registry() -> Registry:
    """All schema files of ``stepopt/schemas``, each under ``BASE_URI + file name`` and its own ``$id``."""
    reg: Registry = Registry()
    for entry in resources.files("stepopt").joinpath("schemas").iterdir():
        if not entry.name.endswith(".json"):
            continue
        contents = json.loads(entry.read_text(encoding="utf-8"))
        resource = Resource.from_contents(contents, default_specification=DRAFT202012)
        reg = reg.with_resource(BASE_URI + entry.name, resource)
        own_id = contents.get("$id")
        if isinstance(own_id, str) and own_id != BASE_URI + entry.name:
            reg = reg.with_resource(own_id, resource)
    return reg


def validator(message: str) -> jsonschema.protocols.Validator:
    """A validator of ``message`` (a key of :data:`SCHEMAS`), with references resolved locally."""
    schema = load_schema(SCHEMAS[message])
    cls = jsonschema.validators.validator_for(schema)
    return cls(schema, registry=registry(), format_checker=cls.FORMAT_CHECKER)
