"""``stepopt simulate`` as a user runs it: progress on stderr while it walks (simulated time, step k of n), one
summary line on stdout, the JSON in ``--json FILE`` (or on stdout with ``--format json``), no PyBullet banner."""

from __future__ import annotations

import json
import re
from pathlib import Path

import pytest
from clikit import SCENES, run

pytestmark = [pytest.mark.sim]


def test_simulate_shows_progress_and_prints_one_summary_line(tmp_path: Path) -> None:
    out = tmp_path / "s.json"
    proc = run("simulate", SCENES / "sim_holes.json", "--inprocess", "--max-time", "1.5", "--json", out)
    assert proc.returncode == 0, proc.stderr
    assert proc.stdout.count("\n") == 1, f"one line, not a JSON flood: {proc.stdout!r}"
    assert re.match(r"sim_holes\.json: stopped at --max-time 1\.5 s after \d+/\d+ steps", proc.stdout)
    summary = json.loads(out.read_text())
    assert summary["sim_time_s"] == pytest.approx(1.5, abs=0.01) and summary["fell"] is False
    assert re.search(r"\[simulate\] t +\d+\.\d s \(max 1\.5\), step \d+ of \d+", proc.stderr), proc.stderr
    assert "first plan after" in proc.stderr
    assert "pybullet build time" not in proc.stdout + proc.stderr


def test_simulate_format_json_puts_the_summary_json_on_stdout() -> None:
    proc = run("simulate", SCENES / "sim_holes.json", "--inprocess", "--max-time", "0.5", "--format", "json", "-q")
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert {"fell", "steps_executed", "landing_error_max_m", "zmp_in_support_ratio"} <= set(summary)
    assert proc.stderr == "", "--quiet: no progress"
