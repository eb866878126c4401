"""Strict scenes: ``stepopt validate`` and ``stepopt plan`` refuse typos (exit 2) with the key written and the nearest
known one; valid scenes pass with one line. The check is the JSON Schema of ``stepopt/schemas/scene.schema.json``
(errors mapped to the field path), and the parser agrees with it."""

from __future__ import annotations

import copy
import json
from pathlib import Path
from typing import Any

import pytest
from clikit import SCENES, error_of, run

from services import cli
from stepopt.errors import SceneError
from stepopt.scene import parse_scene
from stepopt.scene_schema import schema_errors

EXAMPLE = json.loads((SCENES / "example.json").read_text())


def typo(edit: str) -> dict[str, Any]:
    s = copy.deepcopy(EXAMPLE)
    if edit == "verison":
        s["verison"] = s.pop("version")
    elif edit == "speed":
        s["goal"]["speed"] = 1
    elif edit == "raduis":
        s["obstacles"][0]["raduis"] = s["obstacles"][0].pop("radius")
    elif edit == "circle":
        s["obstacles"][0]["type"] = "circle"
    elif edit == "lenght":
        s["foot"] = {"lenght": 0.24, "width": 0.14}
    return s


# (edit, field, what the message must say)
TYPOS = [
    ("verison", "verison", "did you mean 'version'?"),
    ("speed", "goal.speed", "unknown key 'speed'"),
    ("raduis", "obstacles[0].raduis", "did you mean 'radius'?"),
    ("circle", "obstacles[0].type", "did you mean 'circle_hole'?"),
    ("lenght", "foot.lenght", "did you mean 'length'?"),
]


def write(tmp_path: Path, obj: dict[str, Any]) -> Path:
    p = tmp_path / "scene.json"
    p.write_text(json.dumps(obj))
    return p


@pytest.mark.parametrize("edit, field, says", TYPOS, ids=[t[0] for t in TYPOS])
def test_validate_names_the_key_written_and_suggests_the_known_one(
    edit: str, field: str, says: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["validate", str(write(tmp_path, typo(edit)))]) == 2
    out = capsys.readouterr()
    err = json.loads(out.err)["error"]
    assert out.out == ""
    assert err["code"] == "invalid_scene" and err["field"] == field and says in err["message"]


@pytest.mark.parametrize("edit, field, says", TYPOS, ids=[t[0] for t in TYPOS])
def test_the_parser_refuses_the_same_typo_with_the_same_field(edit: str, field: str, says: str) -> None:
    """The service parses requests by hand (no schema): it must refuse them as strictly."""
    with pytest.raises(SceneError) as e:
        parse_scene(typo(edit))
    assert e.value.field == field and says in e.value.message
    assert schema_errors(typo(edit))[0].field == field


def test_plan_refuses_a_misspelt_key_with_exit_2_as_a_user_runs_it(tmp_path: Path) -> None:
    proc = run("plan", write(tmp_path, typo("raduis")))
    assert proc.returncode == 2
    assert proc.stdout == ""
    err = error_of(proc)
    assert err["field"] == "obstacles[0].raduis" and "did you mean 'radius'?" in err["message"]


def test_validate_accepts_every_shipped_scene_with_one_line(capsys: pytest.CaptureFixture[str]) -> None:
    for path in sorted(SCENES.glob("*.json")):
        if path.name.endswith(".events.json"):
            continue
        events = path.with_name(path.stem + ".events.json")
        argv = ["validate", str(path)] + (["--events", str(events)] if events.exists() else [])
        assert cli.main(argv) == 0, capsys.readouterr().err
        out = capsys.readouterr().out
        assert out.count("\n") == 1 and "valid scene" in out


def test_validate_all_lists_every_violation(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    s = typo("raduis")
    s["goal"]["speed"] = 1
    assert cli.main(["validate", "--all", str(write(tmp_path, s))]) == 2
    lines = [json.loads(line) for line in capsys.readouterr().err.splitlines()]
    fields = {v["field"] for line in lines for v in line.values()}
    assert {"goal.speed", "obstacles[0].raduis", "obstacles[0].radius"} <= fields


def test_validate_checks_the_events_against_the_scene(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    events = tmp_path / "e.json"
    events.write_text(json.dumps([{"t": 1.0, "move": {"obstacle": 9, "dx": 0.1}}]))
    assert cli.main(["validate", str(SCENES / "example.json"), "--events", str(events)]) == 2
    err = json.loads(capsys.readouterr().err)["error"]
    assert err["code"] == "invalid_events" and err["field"] == "events[0].move.obstacle"
