"""The recorder: round trip through a real MCAP file, producers in many threads, drops, early flush, errors."""

from __future__ import annotations

import json
import logging
import threading
import time
from pathlib import Path

import pytest

from services.recording import protocol_schemas
from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.convert.log import log_message
from stepopt.record.errors import RecordingError
from stepopt.record.foxglove import stamp
from stepopt.record.loghandler import RecorderLogHandler
from stepopt.record.reader import open_session
from stepopt.record.session import CONFIG_ATTACHMENT, SESSION_METADATA, SessionInfo, config_hash, git_commit
from stepopt.record.writer import RECORDER_METADATA, Recorder, RecorderParams

T0 = 1_000_000_000_000


def _info() -> SessionInfo:
    return SessionInfo.create("hrp2like", {"planner": {"max_steps": 60}, "scene": "x.json"}, role="test")


def _stats(i: int, t: int) -> dict:
    return {
        "timestamp": stamp(t),
        "request_id": f"r{i}",
        "status": "ok",
        "solve_ms": 0.5 + i,
        "total_ms": 1.0 + i,
        "iterations": i,
        "built": 0,
        "warm": i > 0,
        "steps": 10,
        "committed": 0,
        "solver": "sqp",
        "solver_status": "Solve_Succeeded",
    }


def _log(i: int, t: int) -> dict:
    return {"timestamp": stamp(t), "level": 2, "message": f"message {i}", "name": "test", "file": "x.py", "line": i}


def _wait_for(condition, timeout: float = 10.0, what: str = "") -> None:
    """Wait until ``condition()`` holds, checking it on a short timer (no fixed sleep)."""
    done = threading.Event()
    deadline = time.monotonic() + timeout
    while not condition():
        if time.monotonic() > deadline:
            raise AssertionError(f"timed out waiting for {what}")
        done.wait(0.01)


def test_round_trip_keeps_messages_times_metadata_and_config(tmp_path: Path) -> None:
    path = tmp_path / "s.mcap"
    info = _info()
    with Recorder(path, info) as rec:
        for i in range(50):
            t = T0 + i * 10_000_000
            assert rec.log(T.SOLVE_STATS, _stats(i, t), t)
            assert rec.log(T.LOG, _log(i, t), t + 1)
        rec.attach("scene.json", "application/json", b'{"version": 1}')
    s = open_session(path)
    assert s.complete
    assert {k: (v.schema, v.encoding, v.count) for k, v in s.topics.items()} == {
        T.SOLVE_STATS.name: ("stepopt.SolveStats", "json", 50),
        T.LOG.name: ("foxglove.Log", "json", 50),
    }
    stats = [m for m in s.messages(T.SOLVE_STATS.name)]
    assert [m.data for m in stats] == [_stats(i, T0 + i * 10_000_000) for i in range(50)]
    assert [m.sequence for m in stats] == list(range(50))
    assert [m.log_time for m in stats] == [T0 + i * 10_000_000 for i in range(50)]
    meta = s.metadata(SESSION_METADATA)
    assert meta["robot"] == "hrp2like" and meta["role"] == "test"
    assert meta["config_hash"] == config_hash(info.config)
    assert meta["git_commit"] == (git_commit() or "")
    assert s.config == {"planner": {"max_steps": 60}, "scene": "x.json"}
    assert json.loads(s.attachment(CONFIG_ATTACHMENT)) == s.config
    assert s.attachment("scene.json") == b'{"version": 1}'
    assert json.loads(s.metadata(RECORDER_METADATA)["written"]) == {T.SOLVE_STATS.name: 50, T.LOG.name: 50}
    assert check_session(path).ok


def test_git_commit_is_the_checked_out_head() -> None:
    root = Path(__file__).resolve().parents[1]
    dot = root / ".git"
    if not dot.exists():
        pytest.skip("not a git checkout")
    sha = git_commit(root)
    assert sha is not None and len(sha) == 40
    gitdir = dot if dot.is_dir() else (root / dot.read_text().split(":", 1)[1].strip()).resolve()
    head = (gitdir / "HEAD").read_text().strip()
    if not head.startswith("ref:"):
        assert sha == head


def test_producers_in_many_threads_lose_nothing_and_keep_per_topic_order(tmp_path: Path) -> None:
    path = tmp_path / "threads.mcap"
    n_threads, n = 6, 400
    with Recorder(path, _info(), RecorderParams(chunk_size=8 * 1024)) as rec:

        def produce(k: int) -> None:
            for i in range(n):
                rec.log(T.LOG, _log(k * n + i, T0 + k * n + i))

        threads = [threading.Thread(target=produce, args=(k,)) for k in range(n_threads)]
        for th in threads:
            th.start()
        for th in threads:
            th.join()
    stats = rec.stats
    assert stats.written == {T.LOG.name: n_threads * n} and not stats.dropped
    msgs = list(open_session(path).messages(T.LOG.name))
    assert sorted(m.sequence for m in msgs) == list(range(n_threads * n))
    assert sorted(m.data["line"] for m in msgs) == list(range(n_threads * n))
    for k in range(n_threads):  # each producer's messages in the order it logged them
        seqs = [m.sequence for m in sorted(msgs, key=lambda m: m.sequence) if m.data["line"] // n == k]
        lines = [m.data["line"] for m in sorted(msgs, key=lambda m: m.sequence) if m.data["line"] // n == k]
        assert lines == sorted(lines) and len(seqs) == n
    assert stats.chunks > 3


def test_a_full_queue_drops_and_counts_without_blocking_droppable_topics(tmp_path: Path) -> None:
    path = tmp_path / "drops.mcap"
    big = {"timestamp": stamp(T0), "frame_id": "cam", "data": "A" * 4096, "format": "jpeg"}
    params = RecorderParams(max_queue_bytes=2048, block_timeout=0.02)
    with Recorder(path, _info(), params, references=protocol_schemas()) as rec:
        assert not rec.log(T.CAMERA_LEFT, big, T0)  # droppable: refused at once
        assert not rec.log(T.PLAN_REQUEST, {"version": 1, "scene": {}, "request_id": "x" * 4096}, T0)  # waited first
        assert rec.log(T.LOG, _log(0, T0), T0)
    assert rec.stats.dropped == {T.CAMERA_LEFT.name: 1, T.PLAN_REQUEST.name: 1}
    meta = open_session(path).metadata(RECORDER_METADATA)
    assert json.loads(meta["dropped"]) == {T.CAMERA_LEFT.name: 1, T.PLAN_REQUEST.name: 1}
    report = check_session(path)
    assert report.ok
    assert {(w.kind, w.where) for w in report.warnings} >= {
        ("drops", T.CAMERA_LEFT.name),
        ("drops", T.PLAN_REQUEST.name),
    }


def test_a_schema_whose_references_the_recorder_lacks_fails_the_producer_not_the_file(tmp_path: Path) -> None:
    """The library knows no wire protocol: plan requests need the app layer's schemas, and say so at once."""
    path = tmp_path / "refs.mcap"
    with Recorder(path, _info()) as rec:
        with pytest.raises(RecordingError, match="protocol_schemas"):
            rec.log(T.PLAN_REQUEST, {"version": 1, "scene": {}, "request_id": "r"}, T0)
        assert rec.log(T.LOG, _log(0, T0), T0)  # the writer thread is unharmed
    report = check_session(path)
    assert report.ok and report.counts == {T.LOG.name: 1}


def test_an_open_chunk_reaches_the_disk_after_flush_interval(tmp_path: Path) -> None:
    path = tmp_path / "trickle.mcap"
    rec = Recorder(path, _info(), RecorderParams(flush_interval=0.05))
    try:
        for i in range(3):
            rec.log(T.LOG, _log(i, T0 + i))

        def on_disk() -> bool:
            return T.LOG.name in open_session(path).topics and open_session(path).topics[T.LOG.name].count == 3

        _wait_for(on_disk, what="the 3 messages of a chunk far from full to be readable before close")
        assert not open_session(path).complete
        assert rec.stats.flushed == 3
    finally:
        rec.close()
    assert open_session(path).complete


def test_due_records_a_topic_at_most_once_per_period(tmp_path: Path) -> None:
    with Recorder(tmp_path / "due.mcap", _info()) as rec:
        times = [T0 + k * 5_000_000 for k in range(20)]  # 200 Hz for 0.1 s
        kept = [t for t in times if rec.due(T.TF, t)]  # tf: period 0.04 s
        assert kept == times[::8]
        jittered = [t + (1 if k % 2 else -1) for k, t in enumerate(times)]  # ns rounding must not skip a cycle
        assert [t for t in jittered if rec.due(T.ROBOT_STATE, t)] == jittered[::2]  # 0.01 s: every other cycle
        assert all(rec.due(T.LOG, t) for t in times)  # period 0: every message


def test_misuse_is_a_recording_error(tmp_path: Path) -> None:
    with pytest.raises(RecordingError, match="cannot create"):
        Recorder(tmp_path / "no" / "such" / "dir.mcap", _info())
    rec = Recorder(tmp_path / "m.mcap", _info())
    with pytest.raises(RecordingError, match="not JSON-serialisable"):
        rec.log(T.LOG, {"timestamp": stamp(T0), "message": object()})
    with pytest.raises(RecordingError, match="already recorded with schema"):
        rec.log(T.LOG, _log(0, T0))
        rec.log(T.Topic(T.LOG.name, "foxglove.SceneUpdate", "", "any"), {})
    rec.close()
    with pytest.raises(RecordingError, match="closed"):
        rec.log(T.LOG, _log(1, T0))
    with pytest.raises(RecordingError, match="not JSON-serialisable"):
        SessionInfo.create("r", {"x": object()})
    with pytest.raises(RecordingError, match="compression"):
        RecorderParams(compression="gzip")  # type: ignore[arg-type]


def test_log_handler_forwards_python_logging(tmp_path: Path) -> None:
    path = tmp_path / "log.mcap"
    logger = logging.getLogger("stepopt.test.recorder")
    logger.setLevel(logging.DEBUG)
    with Recorder(path, _info()) as rec:
        handler = RecorderLogHandler(rec, level=logging.DEBUG)
        logger.addHandler(handler)
        logging.getLogger("stepopt.record.writer").addHandler(handler)
        try:
            logger.info("planned %d steps", 12)
            logger.warning("slow solve")
            try:
                raise ValueError("boom")
            except ValueError:
                logger.exception("failed")
            logging.getLogger("stepopt.record.writer").warning("about the recorder itself: not forwarded")
        finally:
            logger.removeHandler(handler)
            logging.getLogger("stepopt.record.writer").removeHandler(handler)
    msgs = [m.data for m in open_session(path).messages(T.LOG.name)]
    assert [(m["level"], m["message"].splitlines()[0]) for m in msgs] == [
        (2, "planned 12 steps"),
        (3, "slow solve"),
        (4, "failed"),
    ]
    assert "ValueError: boom" in msgs[2]["message"]
    assert msgs[0]["name"] == "stepopt.test.recorder" and msgs[0]["file"].endswith("test_record_writer.py")
    assert check_session(path).ok


def test_log_message_levels() -> None:
    rec = logging.LogRecord("n", logging.CRITICAL, "f.py", 3, "x", None, None)
    assert log_message(T0, rec)["level"] == 5
    rec.levelno = 5  # below DEBUG
    assert log_message(T0, rec)["level"] == 0
