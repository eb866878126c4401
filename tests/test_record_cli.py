"""The recording commands as a user runs them: ``--record`` on simulate and demo, ``stepopt replay``, ``stepopt
report``: help with an example and the exit codes, every option explained, failures as one JSON line with their
exit code, and sessions that check, replay and draw."""

from __future__ import annotations

import argparse
import json
import re
from pathlib import Path

import pytest

from services import cli
from services.commands.output import Exit
from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.reader import open_session

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "models" / "scenes"
SESSION = ROOT / "tests" / "sessions" / "grasp_table.mcap"


def _parser(name: str) -> argparse.ArgumentParser:
    p = cli.build_parser()
    sub = next(a for a in p._actions if isinstance(a, argparse._SubParsersAction))
    return sub.choices[name]


def _error(capsys: pytest.CaptureFixture[str]) -> dict:
    err = capsys.readouterr().err
    assert "Traceback" not in err
    return json.loads([line for line in err.splitlines() if line.strip()][-1])["error"]


@pytest.mark.parametrize("name", ["replay", "report"])
def test_replay_and_report_have_help_with_an_example_and_their_exit_codes(
    name: str, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main([name, "--help"]) == Exit.OK
    text = capsys.readouterr().out
    assert text.startswith(f"usage: stepopt {name}") and "exit codes:" in text and f"stepopt {name} " in text
    for code in (0, 2, 4):
        assert re.search(rf"^\s+{code}\s+\S", text, re.M), code
    assert "``" not in text
    missing = [a.option_strings or a.dest for a in _parser(name)._actions if not a.help]
    assert not missing
    assert cli.main(["--help"]) == Exit.OK
    assert re.search(rf"^\s+{name}\s", capsys.readouterr().out, re.M)


def test_the_record_options_are_explained_on_every_command_that_records(capsys: pytest.CaptureFixture[str]) -> None:
    from services.commands.simulate import build_parser as simulate_parser
    from services.planner import build_parser as planner_parser

    for p in (simulate_parser(), planner_parser(), _parser("demo")):
        record = next(a for a in p._actions if "--record" in a.option_strings)
        assert record.help and "Foxglove" in record.help, p.prog
    assert "1    a replayed request differs" in (_parser("replay").epilog or "")


@pytest.mark.parametrize(
    ("argv", "code", "error", "field"),
    [
        (["replay", "nothing.mcap"], Exit.INVALID, "invalid_session", "session"),
        (["replay", str(SESSION), "--perturb", "five"], Exit.INVALID, "usage", "--perturb"),
        (["replay", str(SESSION), "--tolerances", "none.toml"], Exit.INVALID, "invalid_config", "--tolerances"),
        (["replay", str(SESSION), "-o", "/nonexistent/dir/r.mcap"], Exit.OUTPUT, "output", "--output"),
        (["replay", str(SESSION), "-o", "result.json"], Exit.INVALID, "usage", "-o"),
        (["report", str(ROOT / "README.md"), "-o", "{tmp}/out"], Exit.INVALID, "invalid_session", "session"),
        (["report", str(SESSION), "-o", str(ROOT / "README.md")], Exit.OUTPUT, "output", "--out"),
        (["simulate", str(SCENES / "sim_holes.json"), "--record", "walk.json"], Exit.OUTPUT, "output", "--record"),
        (
            ["simulate", str(SCENES / "sim_holes.json"), "--record-cameras", "2"],
            Exit.INVALID,
            "usage",
            "--record-cameras",
        ),
    ],
    ids=[
        "no file",
        "bad perturb",
        "no tolerances",
        "unwritable output",
        "output not mcap",
        "not mcap",
        "out is a file",
        "record not mcap",
        "cameras without record",
    ],
)
def test_a_failure_is_one_json_line_with_its_exit_code(
    argv: list[str], code: int, error: str, field: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main([a.replace("{tmp}", str(tmp_path)) for a in argv]) == code
    err = _error(capsys)
    assert (err["code"], err.get("field")) == (error, field), err


@pytest.mark.sim
def test_simulate_inprocess_record_gives_a_session_that_checks_and_replays(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    path = tmp_path / "holes.mcap"
    assert (
        cli.main(
            [
                "simulate",
                str(SCENES / "sim_goal_moving.json"),
                "--script",
                str(SCENES / "sim_goal_moving.events.json"),
                "--inprocess",
                "--max-time",
                "6",
                "--record",
                str(path),
                "--format",
                "json",
                "-q",
            ]
        )
        == Exit.OK
    )
    summary = json.loads(capsys.readouterr().out)
    assert summary["recording"]["file"] == str(path) and summary["recording"]["dropped"] == 0
    report = check_session(path)
    assert report.ok, str(report)
    session = open_session(path)
    assert session.session["role"] == "simulate" and session.attachment("robot.urdf").startswith(b"<?xml")
    assert session.config["simulate"]["inprocess"] and session.config["scene"]["goal"]["x"] > 0
    assert report.requests == report.replies >= 2  # the goal moved at 3 s and 5.5 s
    state = list(session.messages(T.ROBOT_STATE.name))
    assert abs(state[-1].log_time - state[0].log_time - 6e9) < 0.02e9  # the walk's clock: 6 s simulated
    assert cli.main(["replay", str(path), "-q"]) == Exit.OK
    assert "0 different" in capsys.readouterr().out


def test_the_demo_records_its_plans_and_says_how_to_open_the_session(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    assert cli.main(["demo", "--no-service", "--out", str(tmp_path), "-q"]) == Exit.OK
    out = capsys.readouterr().out
    path = tmp_path / "demo.mcap"
    assert f"session    {path}" in out and "Foxglove" in out and "docs/foxglove_layout.json" in out
    report = check_session(path)
    assert report.ok and (report.requests, report.replies) == (2, 2)  # the cold plan and the warm replan
    stats = [m.data for m in open_session(path).messages(T.SOLVE_STATS.name)]
    assert [s["warm"] for s in stats] == [False, True]
    assert cli.main(["replay", str(path), "-q"]) == Exit.OK
    assert cli.main(["demo", "--no-service", "--no-record", "--out", str(tmp_path / "b"), "-q"]) == Exit.OK
    assert not (tmp_path / "b" / "demo.mcap").exists()


@pytest.mark.sim
def test_report_draws_from_a_recorded_session_and_lists_what_it_could_not(
    tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    out = tmp_path / "report"
    assert cli.main(["report", str(SESSION), "-o", str(out), "--format", "json", "-q"]) == Exit.OK
    result = json.loads(capsys.readouterr().out)
    assert [f["file"] for f in result["figures"]] == ["walk.png", "balance.png", "solve_times.png", "final_posture.png"]
    assert "/stepopt/perception/objects" in result["skipped"]["perceived_bar.png"]
    page = (out / "index.html").read_text()
    assert all(f'src="{f["file"]}"' in page for f in result["figures"]) and "Not drawn" in page
