"""Replay as a regression test: the same build reproduces a recorded session; a 5 mm change is caught and named."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import pytest

from services.recording import PlannerRecording, RecordingPlanner, open_recording, session_config
from services.replay import Perturbation, replay
from stepopt.errors import InfeasibleError
from stepopt.planner import PlannerConfig, SolverCache
from stepopt.planning import GoalPlanner
from stepopt.record.check import check_session
from stepopt.record.errors import RecordingError
from stepopt.record.reader import open_session
from stepopt.record.replay import Tolerances, diff_replies
from stepopt.record.session import SessionInfo
from stepopt.record.writer import Recorder
from stepopt.scene import StanceGoal, load_scene

ROOT = Path(__file__).resolve().parents[1]
SHIFTED_STEP = 5
IDS = ["walker-1", "walker-2", "walker-3", "probe-1"]


def _record(path: Path) -> None:
    """Plan four requests with the real GoalPlanner, recorded as the planner service records them."""
    config = PlannerConfig()
    solvers = SolverCache(config)
    scene = load_scene(ROOT / "models" / "scenes" / "sim_bar_moved.json")
    with open_recording(path, "planner", session_config(), forward_logs=False) as rec:
        recording = PlannerRecording(rec)
        walker = RecordingPlanner(GoalPlanner(config, solvers), recording, client_id="walker")
        probe = RecordingPlanner(GoalPlanner(config, solvers), recording, client_id="probe")
        first = walker.plan(scene)
        walker.plan(scene.with_goal(StanceGoal(5.45, 0.0, 0.0)))
        moved = scene.with_obstacles((replace(scene.obstacles[0], x0=4.75, x1=4.75),))
        walker.plan(moved, list(first.footsteps[:4]))
        with pytest.raises(InfeasibleError):
            probe.plan(scene.with_goal(StanceGoal(20.0, 0.0, 0.0)))


@pytest.fixture(scope="module")
def session(tmp_path_factory: pytest.TempPathFactory) -> Path:
    path = tmp_path_factory.mktemp("replay") / "planner.mcap"
    _record(path)
    return path


def test_the_recorded_session_is_valid(session: Path) -> None:
    report = check_session(session)
    assert report.ok, str(report)
    assert (report.requests, report.replies) == (4, 4)
    requests = [m.data for m in open_session(session).messages("/stepopt/plan/request")]
    assert [(r["request_id"], r["client_id"]) for r in requests] == [(i, i.split("-")[0]) for i in IDS]


def test_replay_against_the_same_build_exits_0(session: Path, tmp_path: Path) -> None:
    report, output = tmp_path / "diff.json", tmp_path / "result.mcap"
    code, result = replay(session, report=report, output=output)
    assert code == 0, result.summary()
    assert [r.request_id for r in result.requests] == IDS
    assert [r.replayed_status for r in result.requests] == ["ok", "ok", "ok", "infeasible"]
    assert result.first_difference is None and result.different == 0
    assert max(r.max_dxy for r in result.requests) <= Tolerances().xy
    assert isinstance(result.solve_ms_median_ratio, float)
    diff = json.loads(report.read_text())
    assert (diff["exit_code"], diff["requests"], diff["different"], diff["first_difference"]) == (0, 4, 0, None)
    assert diff["tolerances"] == {"version": 1, "xy": 0.002, "theta": 0.01}
    replayed = check_session(output)
    assert replayed.ok and (replayed.requests, replayed.replies) == (4, 4)
    assert open_session(output).session["replay_of"] == str(session)


def test_a_planner_that_moves_a_step_by_5_mm_exits_1_naming_the_request_and_step(session: Path, tmp_path: Path) -> None:
    code, result = replay(session, report=tmp_path / "diff.json", perturb=Perturbation(SHIFTED_STEP, 0.005))
    assert code == 1
    first = result.first_difference
    assert (first.request_id, first.kind, first.step) == ("walker-1", "xy", SHIFTED_STEP)
    assert "step 5" in first.message and "5.00 mm" in first.message
    assert [r.request_id for r in result.requests if r.differences] == IDS[:3]  # probe-1 is infeasible
    assert json.loads((tmp_path / "diff.json").read_text())["first_difference"]["step"] == SHIFTED_STEP
    assert "first difference: request 'walker-1': step 5" in result.summary()


def test_a_change_within_the_tolerance_file_is_the_same(session: Path, tmp_path: Path) -> None:
    assert replay(session, perturb=Perturbation(SHIFTED_STEP, 0.0005))[0] == 0
    loose = tmp_path / "loose.toml"
    loose.write_text("version = 1\n[footsteps]\nxy = 0.01\ntheta = 0.01\n")
    assert replay(session, tolerances=loose, perturb=Perturbation(SHIFTED_STEP, 0.005))[0] == 0
    assert replay(session, perturb=Perturbation(SHIFTED_STEP, 0.0, 0.0, 0.02))[1].first_difference.kind == "theta"


def test_tolerance_files_are_versioned_and_strict(tmp_path: Path) -> None:
    assert Tolerances.load() == Tolerances(0.002, 0.01)
    for text, match in [
        ("version = 2\n", "version 2"),
        ("version = 1\n[footsteps]\nz = 1\n", "footsteps.z"),
        ("version = 1\n[footsteps]\nxy = -1\n", "> 0"),
        ("version = ", "TOML"),
    ]:
        p = tmp_path / "t.toml"
        p.write_text(text)
        with pytest.raises(RecordingError, match=match):
            Tolerances.load(p)
    with pytest.raises(RecordingError, match="cannot read"):
        Tolerances.load(tmp_path / "none.toml")


def _reply(steps: list[tuple[str, float, float, float]], solve_ms: float = 1.0) -> dict:
    return {
        "version": 1,
        "request_id": "q",
        "footsteps": [{"side": s, "x": x, "y": y, "theta": th} for s, x, y, th in steps],
        "foot": {"length": 0.24, "width": 0.14},
        "stats": {"solve_ms": solve_ms},
    }


def test_diff_order_status_count_sides_then_poses() -> None:
    tol = Tolerances()
    a = _reply([("right", 0.2, -0.1, 0.0), ("left", 0.4, 0.1, 0.0)])
    err = {"version": 1, "request_id": "q", "error": {"code": "infeasible", "message": "", "field": ""}}
    assert diff_replies("q", a, err, tol).differences[0].kind == "status"
    assert diff_replies("q", a, _reply([("right", 0.2, -0.1, 0.0)]), tol).differences[0].kind == "step_count"
    sides = diff_replies("q", a, _reply([("left", 0.2, -0.1, 0.0), ("right", 0.4, 0.1, 0.0)]), tol)
    assert (sides.differences[0].kind, sides.differences[0].step) == ("sides", 0)
    turned = diff_replies("q", a, _reply([("right", 0.2, -0.1, 0.0), ("left", 0.4, 0.1, 0.02)]), tol)
    assert [(d.kind, d.step) for d in turned.differences] == [("theta", 1)]
    wrapped = diff_replies("q", _reply([("right", 0.2, -0.1, 3.14159)]), _reply([("right", 0.2, -0.1, -3.14159)]), tol)
    assert not wrapped.differences  # headings compared on the circle
    timeout = {"version": 1, "request_id": "q", "error": {"code": "timeout", "message": "", "field": ""}}
    assert diff_replies("q", timeout, a, tol).skipped


def test_a_session_without_requests_cannot_be_replayed(tmp_path: Path) -> None:
    path = tmp_path / "empty.mcap"
    Recorder(path, SessionInfo.create("r")).close()
    with pytest.raises(RecordingError, match="nothing to replay"):
        replay(path)


def test_the_perturbation_hook_parses_strictly() -> None:
    assert Perturbation.parse("5:0.005") == Perturbation(5, 0.005)
    assert Perturbation.parse("0:0:0.001:0.02") == Perturbation(0, 0.0, 0.001, 0.02)
    for bad in ("5", "x:1", "-1:0.1", "1:nan", "1:2:3:4:5"):
        with pytest.raises(RecordingError, match="--perturb"):
            Perturbation.parse(bad)
