"""Warm replanning from the shell: ``stepopt query --client-id ID`` keeps the warm start across calls (each call is a
new Zenoh session), ``--committed PLAN.json --commit N`` holds the first N steps of a previous plan; an infeasible
goal inside a hole is named, as by ``stepopt plan``."""

from __future__ import annotations

import json
from collections.abc import Iterator
from pathlib import Path

import pytest
from clikit import SCENES

from services.commands.query import main as query_main
from services.config import ServiceConfig
from services.launch import free_endpoint
from services.planner import PlannerService
from services.zenoh_session import ZenohConfig

pytestmark = pytest.mark.service


@pytest.fixture(scope="module")
def endpoint() -> Iterator[str]:
    ep = free_endpoint()
    with PlannerService(ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()), log_level="WARNING")):
        yield ep


def query(capsys: pytest.CaptureFixture[str], endpoint: str, scene: Path, *args: str) -> tuple[int, dict]:
    rc = query_main([str(scene), "--connect", endpoint, "--timeout", "60", *args])
    out = capsys.readouterr()
    return rc, json.loads(out.out if rc == 0 else out.err)


def moved(tmp_path: Path, dx: float) -> Path:
    s = json.loads((SCENES / "example.json").read_text())
    s["goal"]["x"] += dx
    p = tmp_path / f"moved{dx}.json"
    p.write_text(json.dumps(s))
    return p


def test_queries_with_one_client_id_replan_warm(
    endpoint: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, first = query(capsys, endpoint, SCENES / "example.json", "--client-id", "shell-a")
    assert rc == 0 and first["stats"]["warm"] is False
    rc, second = query(capsys, endpoint, moved(tmp_path, 0.04), "--client-id", "shell-a")
    assert rc == 0 and second["stats"]["warm"] is True, "the same client id: warm"
    rc, other = query(capsys, endpoint, moved(tmp_path, 0.04), "--client-id", "shell-b")
    assert rc == 0 and other["stats"]["warm"] is False, "another client id starts cold"
    rc, anonymous = query(capsys, endpoint, moved(tmp_path, 0.08))
    assert rc == 0 and anonymous["stats"]["warm"] is False, "without an id, each call is a new client"


def test_committed_steps_of_a_previous_plan_are_held(
    endpoint: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    rc, plan = query(capsys, endpoint, SCENES / "example.json", "--client-id", "shell-c")
    assert rc == 0
    saved = tmp_path / "plan.json"
    saved.write_text(json.dumps(plan))
    rc, replan = query(
        capsys, endpoint, moved(tmp_path, 0.06), "--client-id", "shell-c", "--committed", str(saved), "--commit", "2"
    )
    assert rc == 0, replan
    assert replan["committed"] == 2
    for a, b in zip(replan["footsteps"][:2], plan["footsteps"][:2], strict=True):
        assert a["side"] == b["side"] and abs(a["x"] - b["x"]) < 1e-9 and abs(a["y"] - b["y"]) < 1e-9


def test_a_plan_as_committed_file_needs_commit(
    endpoint: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    saved = tmp_path / "plan.json"
    saved.write_text(json.dumps({"footsteps": [{"side": "left", "x": 0.2, "y": 0.1, "theta": 0.0}]}))
    rc, err = query(capsys, endpoint, SCENES / "example.json", "--committed", str(saved))
    assert rc == 2 and err["error"]["field"] == "committed" and "--commit" in err["error"]["message"]


def test_an_infeasible_query_names_the_hole_the_goal_is_in(
    endpoint: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    s = json.loads((SCENES / "example.json").read_text())
    s["obstacles"] = [{"type": "circle_hole", "x": 1.2, "y": 0.0, "radius": 0.12}]
    s["goal"] = {"x": 1.2, "y": 0.0, "theta": 0.0}
    p = tmp_path / "hole.json"
    p.write_text(json.dumps(s))
    rc, err = query(capsys, endpoint, p)
    assert rc == 1 and err["error"]["code"] == "infeasible"
    assert "inside obstacles[0] (circle_hole)" in err["error"]["message"]
