"""The recorded sessions of tests/sessions/ replay against this build with ``stepopt replay``: exit 0; a planner
change that moves a step by 5 mm (the replay's --perturb test hook) exits 1 and names the request and the step.

The sessions are real walks recorded by ``tests/sessions/record.py``; after a deliberate change of the planner's
output, re-record them (that script's docstring) and commit them with the change.
"""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from services import cli
from services.commands.output import Exit
from stepopt.record.check import check_session
from stepopt.record.reader import open_session
from stepopt.record.topics import PLAN_REPLY, PLAN_REQUEST

SESSIONS = sorted((Path(__file__).resolve().parent / "sessions").glob("*.mcap"))
MAX_BYTES = 1_000_000


def test_there_are_small_recorded_sessions() -> None:
    assert {p.stem for p in SESSIONS} >= {"bar_moved", "goal_moving", "grasp_table"}
    assert all(p.stat().st_size < MAX_BYTES for p in SESSIONS), [(p.name, p.stat().st_size) for p in SESSIONS]


@pytest.mark.parametrize("path", SESSIONS, ids=[p.stem for p in SESSIONS])
def test_a_recorded_session_is_valid_and_replays_to_exit_0(
    path: Path, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    report = check_session(path)
    assert report.ok, str(report)
    assert report.requests == report.replies >= 1
    diff = tmp_path / "diff.json"
    code = cli.main(["replay", str(path), "--report", str(diff), "-q"])
    out = capsys.readouterr()
    assert code == Exit.OK, out.out + out.err
    assert f"{report.requests} requests replayed, 0 different" in out.out
    result = json.loads(diff.read_text())
    assert (result["exit_code"], result["different"], result["requests"]) == (0, 0, report.requests)
    assert all(r["max_dxy"] <= 0.002 for r in result["per_request"])


def test_a_planner_change_moving_a_step_by_5_mm_exits_1_naming_the_request_and_step(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = next(p for p in SESSIONS if p.stem == "bar_moved")
    first_id = next(open_session(path).messages(PLAN_REQUEST.name)).data["request_id"]
    diff = tmp_path / "diff.json"
    code = cli.main(["replay", str(path), "--perturb", "5:0.005", "--report", str(diff), "-q"])
    out = capsys.readouterr().out
    assert code == 1
    assert f"first difference: request {first_id!r}: step 5 (" in out and "moved 5.00 mm > 2 mm" in out
    first = json.loads(diff.read_text())["first_difference"]
    assert (first["request_id"], first["kind"], first["step"]) == (first_id, "xy", 5)


def test_a_change_under_the_tolerance_is_the_same_and_the_tolerance_file_decides(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = next(p for p in SESSIONS if p.stem == "goal_moving")
    assert cli.main(["replay", str(path), "--perturb", "3:0.0015", "-q"]) == Exit.OK
    tight = tmp_path / "tight.toml"
    tight.write_text("version = 1\n[footsteps]\nxy = 0.001\ntheta = 0.01\n")
    assert cli.main(["replay", str(path), "--perturb", "3:0.0015", "--tolerances", str(tight), "-q"]) == 1
    capsys.readouterr()


def test_the_json_report_on_stdout_lists_every_request(capsys: pytest.CaptureFixture[str]) -> None:
    path = next(p for p in SESSIONS if p.stem == "goal_moving")
    assert cli.main(["replay", str(path), "--format", "json", "-q"]) == Exit.OK
    result = json.loads(capsys.readouterr().out)
    ids = [m.data["request_id"] for m in open_session(path).messages(PLAN_REPLY.name)]
    assert [r["request_id"] for r in result["per_request"]] == ids
    assert isinstance(result["solve_ms_median_ratio"], float)
