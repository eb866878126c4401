"""``stepopt prepare`` and ``stepopt bench cold|changes`` as a user runs them."""

from __future__ import annotations

import json
from pathlib import Path

import pytest

from stepopt.nlp.compiled import compiler
from tests.clikit import marked_env, run

pytestmark = pytest.mark.skipif(compiler() is None, reason="no C compiler (gcc) to build compiled NLPs")


def test_prepare_compiles_once_then_loads(tmp_path: Path) -> None:
    env = marked_env(STEPOPT_CACHE=str(tmp_path))
    first = run("prepare", "--format", "json", env=env)
    assert first.returncode == 0, first.stderr
    out = json.loads(first.stdout)
    assert out["compiled"] and out["built"] == 1
    assert "compiling the footstep NLP" in first.stderr  # progress on stderr
    assert len(list((tmp_path / "nlp").glob("*.so"))) == 1
    again = run("prepare", "--format", "json", env=env)
    assert json.loads(again.stdout)["built"] == 0, "the second run loads the library from the cache"


def test_bench_cold_reports_success_builds_and_the_fresh_process(tmp_path: Path) -> None:
    out = tmp_path / "cold.json"
    proc = run("bench", "cold", "--no-repository", "--random", "4", "--fresh", "1", "--json", out)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(out.read_text())
    assert r["scenes"] == 4 and r["built"] == 0
    assert len(r["fresh"]) == 1 and r["fresh"][0]["built"] == 0 and r["fresh"][0]["process_ms"] > 0
    assert "cold: 4 scenes" in proc.stdout


def test_bench_changes_commits_two_steps_and_builds_nothing(tmp_path: Path) -> None:
    out = tmp_path / "changes.json"
    proc = run("bench", "changes", "--no-repository", "--random", "2", "--changes", "3", "--json", out)
    assert proc.returncode == 0, proc.stderr
    r = json.loads(out.read_text())
    assert r["replans"] >= 3 and r["built"] == 0


def test_bench_changes_refuses_zero_changes() -> None:
    proc = run("bench", "changes", "--changes", "0")
    assert proc.returncode == 2 and "--changes" in proc.stderr


def test_bench_table1_through_the_service_replans_warm(tmp_path: Path) -> None:
    out = tmp_path / "t1s.json"
    proc = run("bench", "table1", "--service", "--tests", "2", "--json", out, timeout=600)
    assert proc.returncode == 0, proc.stderr
    rows = json.loads(out.read_text())["rows"]
    assert len(rows) == 6
    assert all(r["success_rate"] == 1.0 and r["verified_rate"] == 1.0 for r in rows)
    assert all(r["plan_ms"]["max_ms"] <= r["max_ms"] for r in rows), (
        "the service's planning time is inside the round trip"
    )
