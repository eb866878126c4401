"""The whole recorded ``sim_bar_moved`` walk (about 26 s simulated, the planner service in a child process, the
bar seen by the head cameras as in every default run, the images recorded) passes the session check: every
message validates against its schema, CRCs and summary are there, exactly one reply per request id; every topic
the Foxglove layout names is in it; it replays to exit 0 and draws every figure of the report."""

from __future__ import annotations

import json
from collections import Counter
from pathlib import Path

import matplotlib.image
import pytest

from services import cli
from services.commands.output import Exit
from services.replay import replay
from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.layout import layout_topics, load_layout
from stepopt.record.reader import open_session
from stepopt.record.report import write_report

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "models" / "scenes"
FIGURES = ["walk.png", "balance.png", "solve_times.png", "perceived_bar.png", "final_posture.png"]

pytestmark = [pytest.mark.slow, pytest.mark.sim, pytest.mark.service]


@pytest.fixture(scope="module")
def walk(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict]:
    path = tmp_path_factory.mktemp("walk") / "bar_moved.mcap"
    summary = tmp_path_factory.getbasetemp() / "summary.json"
    code = cli.main(
        [
            "simulate",
            str(SCENES / "sim_bar_moved.json"),
            "--script",
            str(SCENES / "sim_bar_moved.events.json"),
            "--record",
            str(path),
            "--record-cameras",
            "2",
            "--json",
            str(summary),
            "-q",
        ]
    )
    assert code == Exit.OK
    return path, json.loads(summary.read_text())


def test_the_recorded_walk_passes_the_session_check(walk: tuple[Path, dict]) -> None:
    path, summary = walk
    report = check_session(path)
    assert report.ok, str(report)
    assert report.complete and not report.warnings  # summary, CRCs, nothing dropped
    assert summary["steps_executed"] == summary["steps_planned"] >= 23 and not summary["fell"]
    assert summary["sim_time_s"] > 25.0
    rec = summary["recording"]
    assert rec["dropped"] == 0 and rec["messages"] == report.messages and rec["merged_from_planner"] > 0
    assert report.counts[T.ROBOT_STATE.name] >= 100 * 25  # 100 Hz over the whole walk


def test_exactly_one_reply_per_request_id(walk: tuple[Path, dict]) -> None:
    session = open_session(walk[0])
    requests = Counter(m.data["request_id"] for m in session.messages(T.PLAN_REQUEST.name))
    replies = Counter(m.data["request_id"] for m in session.messages(T.PLAN_REPLY.name))
    assert requests == replies and set(requests.values()) == {1} and len(requests) >= 2
    # the replan after the bar moved at 12 s comes after the move (once the cameras saw it: within 2 s at 5 Hz),
    # with the steps lifted off by then committed
    replan = [m for m in session.messages(T.PLAN_REQUEST.name)][-1]
    moved = [m for m in session.messages(T.OBSTACLES.name)][-1]
    assert replan.data["committed"] and 0 < replan.log_time - moved.log_time < 2e9


def test_every_topic_the_layout_names_is_in_the_session(walk: tuple[Path, dict]) -> None:
    present = set(open_session(walk[0]).topics)
    assert layout_topics(load_layout(ROOT / "docs" / "foxglove_layout.json")) <= present
    assert present == {t.name for t in T.TOPICS}  # the whole contract
    log = [m.data["message"] for m in open_session(walk[0]).messages(T.LOG.name)]
    assert any("obstacles changed: 0 (bar)" in line for line in log)
    assert any("new plan followed" in line for line in log)


def test_the_recorded_walk_replays_and_draws_every_figure(walk: tuple[Path, dict], tmp_path: Path) -> None:
    code, result = replay(walk[0])
    assert code == 0, result.summary()
    report = write_report(walk[0], tmp_path)
    assert [f.file for f in report.figures] == FIGURES and report.skipped == {}
    for name in FIGURES:
        assert matplotlib.image.imread(tmp_path / name)[..., :3].std() > 0.05, name


def test_the_closed_loop_s_own_estimates_are_recorded(walk: tuple[Path, dict]) -> None:
    """With perception closing the loop (the default), /stepopt/perception/objects holds the estimates the loop
    got, one message per processed frame (not the recording's own pipeline: --record-cameras adds images only)."""
    path, summary = walk
    perception = summary["perception"]
    assert perception is not None and perception["frames_processed"] > 20
    report = check_session(path)
    assert report.counts[T.PERCEIVED.name] == perception["frames_processed"]
    assert report.counts[T.CAMERA_LEFT.name] >= 40  # 2 Hz over the walk
