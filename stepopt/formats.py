"""The JSON Schemas of the library's file formats (``stepopt/schemas/*.schema.json``): scene, plan,
camera extrinsic, ... The wire protocol's schemas are the app layer's (``services/protocol``)."""

from __future__ import annotations

import json
from importlib import resources
from typing import Any


def load_schema(file_name: str) -> dict[str, Any]:
    """Read one schema file of ``stepopt/schemas`` by its file name (e.g. ``"scene.schema.json"``).

    Raises:
        KeyError: no such schema file.
    """
    entry = resources.files("stepopt").joinpath("schemas", file_name)
    if not entry.is_file():
        raise KeyError(f"no schema file {file_name!r} in stepopt/schemas")
    return json.loads(entry.read_text(encoding="utf-8"))
