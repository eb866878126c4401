"""Your own robot: ``--robot-config`` brings the second humanoid of tests/test_robot_model.py ("kid": every name
``kid_...``, soles 0.18 × 0.10 m) to ``plan``, ``simulate``, ``bench`` and ``serve planner``, with its planner file
(``[bounds]``, and ``[wholebody]`` body spheres on its frames), as docs/robots.md describes."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from clikit import SCENES, error_of, run
from kid_robot import make_kid


@pytest.fixture(scope="module")
def kid(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    return make_kid(tmp_path_factory.mktemp("kid"))


def test_plan_with_the_kid_uses_its_sole(kid: tuple[Path, Path]) -> None:
    robot, planner = kid
    proc = run("plan", SCENES / "example.json", "--robot-config", robot, "--config", planner, "--compact")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout)
    assert plan["foot"] == {"length": 0.18, "width": 0.10}, "a scene without 'foot' gets the robot's sole"
    assert plan["stats"]["verified"]


@pytest.mark.slow
def test_plan_a_hand_goal_with_the_kid_gives_its_posture(kid: tuple[Path, Path]) -> None:
    robot, planner = kid
    proc = run("plan", SCENES / "grasp_table_front.json", "--robot-config", robot, "--config", planner, "--compact")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout)
    assert plan["posture"] and all(name.startswith("kid_") for name in plan["posture"])
    assert plan["stats"]["verified"]


def test_a_hand_goal_without_the_robots_body_spheres_is_refused(kid: tuple[Path, Path]) -> None:
    robot, _ = kid
    proc = run("plan", SCENES / "grasp_table_front.json", "--robot-config", robot)
    assert proc.returncode == 2
    err = error_of(proc)
    assert err["field"] == "config.wholebody.spheres" and "docs/robots.md" in err["message"]


@pytest.mark.sim
@pytest.mark.slow
def test_simulate_walks_the_kid(kid: tuple[Path, Path], tmp_path: Path) -> None:
    robot, planner = kid
    out = tmp_path / "s.json"
    proc = run(
        "simulate",
        SCENES / "sim_holes.json",
        "--inprocess",
        "--max-time",
        "2",
        "--robot-config",
        robot,
        "--config",
        planner,
        "--json",
        out,
        "-q",
    )
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(out.read_text())
    assert not summary["fell"] and summary["steps_executed"] >= 1
    assert summary["landing_error_max_m"] < 0.02


@pytest.mark.slow
def test_bench_table1_runs_with_the_kids_sole(kid: tuple[Path, Path]) -> None:
    robot, _ = kid
    proc = run("bench", "table1", "--tests", "2", "--compile", "off", "--robot-config", robot, "--format", "json", "-q")
    assert proc.returncode == 0, proc.stderr
    result = json.loads(proc.stdout)
    assert len(result["rows"]) == 6 and all(r["tests"] == 2 for r in result["rows"])
    assert result["small_sample_warning"]


@pytest.mark.service
@pytest.mark.slow
def test_the_service_and_its_worker_processes_plan_hand_goals_for_the_kid(kid: tuple[Path, Path]) -> None:
    from services.client import PlannerClient
    from services.launch import ChildService
    from services.zenoh_session import ZenohConfig

    robot, planner = kid
    args = [
        "--robot-config",
        str(robot),
        "--planner-config",
        str(planner),
        "--processes",
        "--workers",
        "1",
        "--log-level",
        "WARNING",
    ]
    with (
        ChildService("planner", "planner", args, ready_timeout=120.0) as svc,
        PlannerClient(ZenohConfig(connect=(svc.endpoint,))) as client,
    ):
        assert client.wait_ready(30.0)
        plan = client.plan(json.loads((SCENES / "grasp_table_front.json").read_text()), timeout=120.0)
    assert plan["posture"] and all(name.startswith("kid_") for name in plan["posture"]), "the worker has the kid"
    assert plan["service"]["worker"] == 0
