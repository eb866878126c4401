"""The viewer layout (``docs/foxglove_layout.json``): which topics its panels name.

The layout is in the ``configById``/``layout`` format that Lichtblick and Foxglove import
(Layouts → Import from file). Panels name topics in their ``topics`` map (3D), their
``imageMode.imageTopic`` and ``annotations`` (Image), ``topicToRender`` (Log),
``topicPath`` (Raw Messages) and the message paths of ``paths`` (Plot, ``/topic.field``).
"""

from __future__ import annotations

import json
from pathlib import Path
from typing import Any

from stepopt.record.errors import RecordingError


def load_layout(path: str | Path) -> dict[str, Any]:
    """Read a layout file.

    Raises:
        RecordingError: unreadable, not JSON, or without ``configById`` and ``layout``.
    """
    try:
        layout = json.loads(Path(path).read_text(encoding="utf-8"))
    except OSError as e:
        raise RecordingError(f"cannot read layout {path}: {e.strerror}") from None
    except json.JSONDecodeError as e:
        raise RecordingError(f"layout {path} is not JSON: {e}") from None
    if not isinstance(layout, dict) or not isinstance(layout.get("configById"), dict) or "layout" not in layout:
        raise RecordingError(f"layout {path}: expected an object with 'configById' and 'layout'")
    return layout


def panel_topics(config: dict[str, Any]) -> set[str]:
    """The topics one panel's config names."""
    out: set[str] = set(config.get("topics", {}))
    image = config.get("imageMode", {})
    if image.get("imageTopic"):
        out.add(image["imageTopic"])
    out |= set(image.get("annotations", {}))
    for key in ("topicToRender", "topicPath"):
        if config.get(key):
            out.add(str(config[key]).split(".", 1)[0])
    out |= {str(p["value"]).split(".", 1)[0] for p in config.get("paths", [])}
    return out


def layout_topics(layout: dict[str, Any]) -> set[str]:
    """Every topic the layout's panels name."""
    return set().union(*(panel_topics(c) for c in layout["configById"].values()))
