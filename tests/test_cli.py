"""``stepopt plan SCENE.json`` as a user runs it: a real subprocess of the installed entry point.

Exit 0 with the plan JSON on stdout; an invalid scene exits 2 with one JSON error on stderr that
names the field; an infeasible request exits 1 with the reason. Never a traceback.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
from pathlib import Path

import jsonschema
import pytest

from services.protocol.schemas import load_schema

ROOT = Path(__file__).resolve().parents[1]
EXAMPLE = ROOT / "models/scenes/example.json"
_SCRIPT = Path(sys.executable).with_name("stepopt")
STEPOPT = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "services.cli"]

START = {"left": {"x": 0, "y": 0.095, "theta": 0}, "right": {"x": 0, "y": -0.095, "theta": 0}}


def run(*args: str | Path) -> subprocess.CompletedProcess:
    return subprocess.run(
        [*STEPOPT, *map(str, args)], capture_output=True, text=True, timeout=120, cwd=ROOT, check=False
    )


def scene_file(tmp_path: Path, obj: dict | str) -> Path:
    p = tmp_path / "scene.json"
    p.write_text(obj if isinstance(obj, str) else json.dumps(obj))
    return p


def error_of(proc: subprocess.CompletedProcess) -> dict:
    """The one JSON error object on stderr (fails on a traceback or on anything else)."""
    assert "Traceback" not in proc.stderr, proc.stderr
    assert proc.stdout == ""
    return json.loads(proc.stderr)["error"]


def test_plan_prints_a_verified_plan_and_draws_it(tmp_path: Path) -> None:
    png = tmp_path / "plan.png"
    proc = run("plan", EXAMPLE, "--plot", png)
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout)
    jsonschema.validate(plan, load_schema("plan.schema.json"))
    assert plan["stats"]["verified"] is True
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"


SCENE = {"version": 1, "start": START, "goal": {"x": 1.0, "y": 0.0, "theta": 0.0}, "obstacles": []}

INVALID = [
    ("bad JSON", '{"version": 1, "start": {', "file"),
    (
        "NaN literal",
        '{"version": 1, "start": ' + json.dumps(START) + ', "goal": {"x": NaN, "y": 0, "theta": 0}}',
        "file",
    ),
    ("missing field", {"version": 1, "start": START}, "goal"),
    ("mistyped field", {**SCENE, "goal": {"x": "one", "y": 0, "theta": 0}}, "goal.x"),
    (
        "negative radius",
        {**SCENE, "obstacles": [{"type": "circle_hole", "x": 0.5, "y": 0.5, "radius": -0.1}]},
        "obstacles[0].radius",
    ),
    ("unknown obstacle type", {**SCENE, "obstacles": [{"type": "lava", "x": 0.5, "y": 0.5}]}, "obstacles[0].type"),
    (
        "overlapping start feet",
        {**SCENE, "start": {"left": {"x": 0, "y": 0.05, "theta": 0}, "right": {"x": 0, "y": -0.05, "theta": 0}}},
        "start",
    ),
    (
        "non-convex polygon",
        {
            **SCENE,
            "obstacles": [
                {"type": "polygon_hole", "vertices": [[0.5, 0.3], [0.9, 0.3], [0.7, 0.5], [0.9, 0.7], [0.5, 0.7]]}
            ],
        },
        "obstacles[0].vertices",
    ),
]


@pytest.mark.parametrize("content, field", [(c, f) for _, c, f in INVALID], ids=[i for i, _, _ in INVALID])
def test_invalid_scene_exits_2_naming_the_field(tmp_path: Path, content, field: str) -> None:
    proc = run("plan", scene_file(tmp_path, content))
    assert proc.returncode == 2
    err = error_of(proc)
    assert err["code"] == "invalid_scene"
    assert err["field"] == field
    assert err["message"]


def test_missing_scene_file_exits_2(tmp_path: Path) -> None:
    proc = run("plan", tmp_path / "nope.json")
    assert proc.returncode == 2
    assert error_of(proc)["field"] == "file"


INFEASIBLE = [
    (
        "goal inside a hole",
        {
            **SCENE,
            "goal": {"x": 1.0, "y": 0.0, "theta": 0.0},
            "obstacles": [{"type": "circle_hole", "x": 1.0, "y": 0.05, "radius": 0.3}],
        },
        "obstacles[0]",
    ),
    ("goal kilometres away", {**SCENE, "goal": {"x": 2000.0, "y": 0.0, "theta": 0.0}}, "2000.0 m"),
]


@pytest.mark.parametrize("content, reason", [(c, r) for _, c, r in INFEASIBLE], ids=[i for i, _, _ in INFEASIBLE])
def test_infeasible_request_exits_1_with_the_reason(tmp_path: Path, content: dict, reason: str) -> None:
    proc = run("plan", scene_file(tmp_path, content))
    assert proc.returncode == 1
    err = error_of(proc)
    assert err["code"] == "infeasible"
    assert reason in err["message"]


def test_unreadable_planner_config_exits_2(tmp_path: Path) -> None:
    proc = run("plan", EXAMPLE, "--config", tmp_path / "missing.toml")
    assert proc.returncode == 2
    assert error_of(proc)["field"] == "config"


def test_plan_json_is_strict_even_without_obstacles(tmp_path: Path) -> None:
    """The plan on stdout is strict JSON (no NaN/Infinity), even with no obstacle to measure."""
    proc = run("plan", scene_file(tmp_path, SCENE), "--compact")
    assert proc.returncode == 0, proc.stderr
    plan = json.loads(proc.stdout, parse_constant=lambda c: pytest.fail(f"{c} in the plan JSON"))
    assert all(math.isfinite(f[k]) for f in plan["footsteps"] for k in ("x", "y", "theta"))


@pytest.mark.service
def test_demo_plans_then_queries_the_loopback_service(tmp_path: Path) -> None:
    """`stepopt demo --no-walk`: a plan and its PNG, then a warm replan and a hand goal through Zenoh."""
    png = tmp_path / "demo.png"
    proc = run("demo", "--no-walk", "--out", png)
    assert proc.returncode == 0, proc.stderr
    assert png.stat().st_size > 1000
    lines = {line.split()[0]: line for line in proc.stdout.splitlines() if line.strip()}
    assert "verified=True" in lines["cold"] and "warm=True" in lines["warm"]
    assert "tcp/127.0.0.1:" in lines["service"] and "warm=True" in lines["service"]
    assert "verified=True" in lines["hand"] and "walk" not in lines
