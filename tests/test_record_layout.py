"""The shipped Foxglove/Lichtblick layout names only contract topics and shows what the issue asks for."""

from __future__ import annotations

from pathlib import Path
from typing import Any

from stepopt.record.layout import layout_topics, load_layout
from stepopt.record.schemas import load_schema
from stepopt.record.topics import TOPICS, topic_named

LAYOUT = Path(__file__).resolve().parents[1] / "docs" / "foxglove_layout.json"


def _panels(layout: dict[str, Any], kind: str) -> list[dict[str, Any]]:
    return [c for pid, c in layout["configById"].items() if pid.split("!")[0] == kind]


def _leaves(node: Any) -> set[str]:
    return {node} if isinstance(node, str) else _leaves(node["first"]) | _leaves(node["second"])


def test_every_topic_the_layout_names_is_in_the_contract() -> None:
    layout = load_layout(LAYOUT)
    contract = {t.name for t in TOPICS}
    assert layout_topics(layout) <= contract, layout_topics(layout) - contract
    assert _leaves(layout["layout"]) == set(layout["configById"])  # every panel is placed, none dangles


def test_the_3d_panel_shows_every_scene_topic_and_the_plots_name_real_fields() -> None:
    layout = load_layout(LAYOUT)
    (three_d,) = _panels(layout, "3D")
    scene_topics = {t.name for t in TOPICS if t.schema == "foxglove.SceneUpdate"}
    assert {k for k, v in three_d["topics"].items() if v.get("visible")} == scene_topics  # hidden by default otherwise
    plotted = {p["value"] for c in _panels(layout, "Plot") for p in c["paths"]}
    assert {"/stepopt/plan/stats.solve_ms", "/stepopt/robot/state.zmp_error"} <= plotted
    for path in plotted:
        topic, field = path.split(".", 1)
        schema = load_schema(topic_named(topic).schema)
        assert schema["properties"][field]["type"] in ("number", "integer"), path
    (image,) = _panels(layout, "Image")
    assert topic_named(image["imageMode"]["imageTopic"]).schema == "foxglove.CompressedImage"


def test_the_docs_list_every_topic_of_the_contract() -> None:
    text = (LAYOUT.parent / "recording.md").read_text()
    assert [t.name for t in TOPICS if f"`{t.name}`" not in text] == []
