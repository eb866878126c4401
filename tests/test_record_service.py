"""``stepopt serve planner --record``: the service records every query it answers (Zenoh subscribers never see
queries); stopped by SIGTERM the file is complete and replays to exit 0; killed by SIGKILL mid-session it reads
back up to its last chunk, every reply that reached the disk paired with its request."""

from __future__ import annotations

import json
import signal
from pathlib import Path

import pytest

from services.client import PlannerClient, ServiceError
from services.launch import ChildService
from services.replay import replay
from services.zenoh_session import ZenohConfig
from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.reader import open_session

from servicekit import wait_for

ROOT = Path(__file__).resolve().parents[1]
SCENE = json.loads((ROOT / "models" / "scenes" / "sim_bar_moved.json").read_text())

pytestmark = pytest.mark.service


def _queries(endpoint: str, n: int) -> list[str]:
    """``n`` plans of goals a few cm apart (warm after the first), one infeasible goal, one unreadable request."""
    ids = []
    with PlannerClient(ZenohConfig(connect=(endpoint,)), client_id="walker") as client:
        assert client.wait_ready(20.0)
        for i in range(n):
            scene = {**SCENE, "goal": {"x": 5.4 + 0.02 * i, "y": 0.0, "theta": 0.0}}
            ids.append(client.plan(scene, timeout=60.0)["request_id"])
        with pytest.raises(ServiceError) as far:
            client.plan({**SCENE, "goal": {"x": 30.0, "y": 0.0, "theta": 0.0}}, timeout=60.0, request_id="far")
        assert far.value.code == "infeasible"
        ids.append("far")
        with pytest.raises(ServiceError) as bad:
            client.plan({**SCENE, "goal": {"x": "near"}}, timeout=10.0, request_id="bad")
        assert bad.value.code == "invalid_request"
    return ids


def _replies_on_disk(path: Path) -> int:
    if not path.exists():
        return 0
    try:
        return sum(1 for _ in open_session(path).messages(T.PLAN_REPLY.name))
    except Exception:
        return 0


def test_a_service_stopped_by_sigterm_leaves_a_complete_session_that_replays(tmp_path: Path) -> None:
    path = tmp_path / "planner.mcap"
    with ChildService("planner", "planner", ["--record", str(path), "--log-level", "INFO"]) as child:
        ids = _queries(child.endpoint, 3)
    assert child.proc is not None and child.proc.returncode == 0
    report = check_session(path)
    assert report.ok, str(report)
    session = open_session(path)
    assert session.session["role"] == "planner" and session.config["planner"] == {}
    requests = [m.data for m in session.messages(T.PLAN_REQUEST.name)]
    replies = [m.data for m in session.messages(T.PLAN_REPLY.name)]
    assert [r["request_id"] for r in requests] == ids == [r["request_id"] for r in replies]  # "bad" not recorded
    assert all(r["client_id"] == "walker" for r in requests)
    stats = [m.data for m in session.messages(T.SOLVE_STATS.name)]
    assert [s["status"] for s in stats] == ["ok"] * 3 + ["infeasible", "invalid_request"]
    assert [s["warm"] for s in stats[:3]] == [False, True, True]
    logs = [m.data["message"] for m in session.messages(T.LOG.name)]
    assert "ready" in logs and "unreadable plan request not recorded" in logs
    code, result = replay(path)
    assert code == 0, result.summary()
    assert [r.replayed_status for r in result.requests] == ["ok"] * 3 + ["infeasible"]


def test_a_service_killed_mid_session_reads_back_up_to_its_last_chunk(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    with ChildService("planner", "planner", ["--record", str(path)]) as child:
        ids = _queries(child.endpoint, 2)
        # the recorder finishes an open chunk after 1 s (flush_interval): wait for it, then kill
        assert wait_for(lambda: _replies_on_disk(path) == len(ids), 30.0, period=0.05)
        assert child.proc is not None
        child.proc.send_signal(signal.SIGKILL)
        child.proc.wait(10.0)
    assert child.proc.returncode == -signal.SIGKILL
    session = open_session(path)
    assert not session.complete and session.session["role"] == "planner"
    # a recovered file reads in the order written; two workers may record in another order than they replied
    replies = sorted(session.messages(T.PLAN_REPLY.name), key=lambda m: m.log_time)
    assert [m.data["request_id"] for m in replies] == ids
    report = check_session(path)
    assert report.kinds() == {"structure"}, str(report)  # only "ends before its footer"
    assert report.requests == report.replies == len(ids)
    code, result = replay(path)
    assert code == 0, result.summary()
