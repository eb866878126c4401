"""``stepopt bench``: rows on stderr as they finish, the table and a one-line summary on stdout, the JSON with
``--format json``, and small samples flagged: the count of cold fallbacks per row and a warning below 100 tests."""

from __future__ import annotations

import json

import pytest
from clikit import run

from services.commands.bench import SMALL_SAMPLE, fallback_counts, small_sample_warning


@pytest.mark.slow
def test_table1_prints_rows_as_they_finish_and_warns_on_a_small_sample() -> None:
    proc = run("bench", "table1", "--tests", "2", "--compile", "off")
    assert proc.returncode == 0, proc.stderr
    err = proc.stderr.splitlines()
    rows = [
        i for i, line in enumerate(err) if line.startswith("[bench table1]") and "|" in line and "d [m]" not in line
    ]
    done = next(i for i, line in enumerate(err) if "running: done" in line)
    header = next(i for i, line in enumerate(err) if "d [m]" in line)
    assert len(rows) == 6 and header < rows[0] and rows[-1] < done, "the header, then each row before the end"
    out = proc.stdout.splitlines()
    assert any(line.startswith("cold fallbacks / failed replans per row: d=0.01: ") for line in out)
    assert any(line.startswith("warning: 2 tests per row is a small sample") for line in out)
    assert out[-1].startswith("table1: 2 tests x 6 rows, warm replan mean")


def test_fallbacks_are_counted_from_the_warm_and_success_rates() -> None:
    result = {
        "rows": [
            {"goal_modification_m": 0.01, "tests": 20, "success_rate": 1.0, "warm_rate": 0.85},
            {"goal_modification_m": 0.5, "tests": 20, "success_rate": 0.9, "warm_rate": 0.9},
        ]
    }
    assert fallback_counts(result) == [(0.01, 20, 3, 0), (0.5, 20, 0, 2)]


def test_the_small_sample_warning_stops_at_the_threshold() -> None:
    assert small_sample_warning(20, 3) is not None and "this run had 3" in small_sample_warning(20, 3)  # type: ignore[operator]
    assert small_sample_warning(SMALL_SAMPLE, 3) is None and small_sample_warning(180, 0) is None


def test_bench_refuses_zero_tests() -> None:
    proc = run("bench", "table1", "--tests", "0")
    assert proc.returncode == 2
    assert json.loads(proc.stderr.splitlines()[-1])["error"]["field"] == "--tests"
