"""A recording process killed with SIGKILL leaves a file readable up to its last complete chunk."""

from __future__ import annotations

import os
import select
import signal
import subprocess
import sys
import textwrap
import time
from pathlib import Path

from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.reader import open_session
from stepopt.record.session import SESSION_METADATA

ROOT = Path(__file__).resolve().parents[1]
CHUNKS_BEFORE_KILL = 4

CHILD = textwrap.dedent("""
    import sys
    from stepopt.record import topics as T
    from stepopt.record.foxglove import stamp
    from stepopt.record.session import SessionInfo
    from stepopt.record.writer import Recorder, RecorderParams

    rec = Recorder(sys.argv[1], SessionInfo.create("hrp2like", {"case": "sigkill"}, role="test"),
                   RecorderParams(chunk_size=64 * 1024, flush_interval=3600.0))
    reported, i = 0, 0
    while True:  # until killed
        t = 1_000_000_000 + i * 5_000_000
        rec.log(T.LOG, {"timestamp": stamp(t), "level": 2, "message": "x" * 200, "name": "child",
                        "file": "", "line": i}, t)
        i += 1
        stats = rec.stats
        if stats.chunks > reported:
            reported = stats.chunks
            print(f"chunks {stats.chunks} flushed {stats.flushed}", flush=True)
""")


def test_sigkill_mid_session_leaves_every_complete_chunk_readable(tmp_path: Path) -> None:
    path = tmp_path / "killed.mcap"
    env = {**os.environ, "PYTHONPATH": str(ROOT)}
    proc = subprocess.Popen([sys.executable, "-c", CHILD, str(path)], stdout=subprocess.PIPE, env=env, text=True)
    flushed = 0
    try:
        deadline = time.monotonic() + 60.0
        while True:  # wait for the child to report enough finished chunks (a condition, not a sleep)
            ready, _, _ = select.select([proc.stdout], [], [], max(0.0, deadline - time.monotonic()))
            assert ready, "the child did not finish its chunks within 60 s"
            line = proc.stdout.readline()
            assert line, f"the child exited early (code {proc.poll()})"
            chunks, flushed = int(line.split()[1]), int(line.split()[3])
            if chunks >= CHUNKS_BEFORE_KILL:
                break
        proc.send_signal(signal.SIGKILL)
    finally:
        if proc.poll() is None:
            proc.kill()
        proc.wait(timeout=30)
        proc.stdout.close()
    assert proc.returncode == -signal.SIGKILL

    session = open_session(path)
    assert not session.complete
    assert session.metadata(SESSION_METADATA)["robot"] == "hrp2like"
    assert session.config == {"case": "sigkill"}
    lines = [m.data["line"] for m in session.messages(T.LOG.name)]
    assert len(lines) >= flushed > 0  # everything in the finished chunks, at least
    assert lines == list(range(len(lines)))  # a gapless prefix: only the tail is lost

    report = check_session(path)
    assert not report.complete
    assert report.kinds() == {"structure"}  # only "ends before its footer"; every record read is valid
    assert report.counts[T.LOG.name] == len(lines)
    assert report.chunks >= CHUNKS_BEFORE_KILL
