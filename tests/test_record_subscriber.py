"""``stepopt record OUT.mcap`` records the publications under ``stepopt/**``: a child process subscribed on loopback,
the test's session publishing robot states, a plan update, a key the protocol does not name and a JPEG; after SIGINT
the file passes the check and holds exactly what was published, per key, in order, with the liveliness changes as
log lines. Bad outputs and options are one JSON error naming the option.

Nothing sleeps: the test waits on the recorder's liveliness token (declared once it is subscribed) and on its
progress lines (samples received), each with a timeout."""

from __future__ import annotations

import base64
import json
import re
import signal
import subprocess
import threading
from pathlib import Path
from typing import Any

import pytest
from clikit import ROOT, STEPOPT, error_of, marked_env, run

from services.launch import free_endpoint
from services.protocol import Keys, encode, plan_update
from services.protocol.schemas import validator
from services.zenoh_session import ZenohConfig, open_session
from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.reader import open_session as open_mcap

from servicekit import JsonLog, wait_for

pytestmark = pytest.mark.service

N_STATES = 25
JPEG = b"\xff\xd8\xff\xe0 not really a JPEG"
RECEIVED = re.compile(r"\[record\] (\d+) messages from (\d+) keys, (\d+) liveliness changes")


def state(i: int) -> dict[str, Any]:
    """A robot state as ``services.controller.state_message`` builds it."""
    return {
        "version": 1,
        "t": 0.005 * i,
        "base": {"position": [0.01 * i, 0.0, 0.8], "orientation": [0, 0, 0, 1]},
        "joints": {"names": ["l_hip_y", "r_hip_y"], "positions": [0.1 * i, -0.1 * i]},
        "phase": "left",
        "step_index": i // 10 - 1,
        "com": [0.01 * i, 0.0, 0.78],
        "zmp": None if i == 0 else [0.01 * i, 0.0],
        "fell": False,
    }


def a_plan() -> dict[str, Any]:
    """A real plan (format v1): the first reply of a recorded regression session."""
    reply = next(
        m.data
        for m in open_mcap(ROOT / "tests" / "sessions" / "goal_moving.mcap").messages(T.PLAN_REPLY.name)
        if "footsteps" in m.data
    )
    return {k: v for k, v in reply.items() if k not in ("request_id", "service")}


def progress(log: JsonLog) -> tuple[int, int, int]:
    """The recorder's last progress line: (samples received, keys, liveliness changes)."""
    for line in reversed(list(log.lines)):
        m = RECEIVED.search(line)
        if m:
            return int(m[1]), int(m[2]), int(m[3])
    return 0, 0, 0


def test_record_writes_every_publication_it_receives(tmp_path: Path) -> None:
    """The layout of the services: the "planner" session listens, the "controller" session connects to it only
    (it listens nowhere) and the recorder connects to the planner: the controller's robot states still reach the
    recorder (its default loopback listener, learnt by gossip)."""
    keys = Keys()
    endpoint = free_endpoint()
    out = tmp_path / "wire.mcap"
    update = plan_update(7, 1.5, plan=a_plan(), coalesced=1)
    validator("plan-update").validate(update)  # what is published is the protocol's message
    planner = open_session(ZenohConfig(mode="peer", listen=(endpoint,), connect=()))
    controller = open_session(ZenohConfig(connect=(endpoint,)))
    seen = {"planner": threading.Event(), "controller": threading.Event()}
    watches = [
        s.liveliness().declare_subscriber(keys.alive("recorder"), lambda _, e=seen[name]: e.set(), history=True)
        for name, s in (("planner", planner), ("controller", controller))
    ]
    planner_token = planner.liveliness().declare_token(keys.alive("planner"))  # alive before the recorder starts
    proc = subprocess.Popen(
        [*STEPOPT, "record", str(out), "--connect", endpoint, "--progress", "0.05"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=marked_env(),
        cwd=ROOT,
    )
    try:
        assert proc.stderr is not None and proc.stdout is not None
        log = JsonLog(proc.stderr)
        ready = lambda: all(e.is_set() for e in seen.values())  # noqa: E731
        assert wait_for(lambda: ready() or proc.poll() is not None, 30.0) and ready(), log.lines
        pub = controller.declare_publisher(keys.robot_state)
        for i in range(N_STATES):
            pub.put(encode(state(i)))
        planner.put(keys.plan_current, encode(update))
        planner.put("stepopt/experiment/note", encode({"note": "not a protocol key"}))
        planner.put("stepopt/camera/left", JPEG)
        planner_token.undeclare()

        def received_all() -> bool:  # every sample, from 4 keys; planner appeared, the recorder's own, planner gone
            n, n_keys, changes = progress(log)
            return n >= N_STATES + 3 and n_keys >= 4 and changes >= 3

        assert wait_for(received_all, 30.0), log.lines[-3:]
        proc.send_signal(signal.SIGINT)
        proc.wait(timeout=30)
        stdout = proc.stdout.read()
        log.close()
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        for w in watches:
            w.undeclare()
        controller.close()
        planner.close()
    assert proc.returncode == 0, log.lines[-5:]

    report = check_session(out)
    assert report.ok, str(report)
    wire = open_mcap(out)
    assert wire.session["role"] == "recorder"
    got: dict[str, list[dict[str, Any]]] = {}
    for m in wire.messages():
        got.setdefault(m.topic, []).append(m.data)
    assert got["/zenoh/stepopt/robot/state"] == [state(i) for i in range(N_STATES)]  # all, in order, as sent
    assert got["/zenoh/stepopt/plan/current"] == [json.loads(encode(update))]
    assert got["/zenoh/stepopt/experiment/note"] == [{"note": "not a protocol key"}]
    (jpeg,) = got["/zenoh/stepopt/camera/left"]
    assert (base64.b64decode(jpeg["data"]), jpeg["size"], jpeg["key"]) == (JPEG, len(JPEG), "stepopt/camera/left")
    assert set(got) == {
        "/zenoh/stepopt/robot/state",
        "/zenoh/stepopt/plan/current",
        "/zenoh/stepopt/experiment/note",
        "/zenoh/stepopt/camera/left",
        T.LOG.name,
    }
    assert {name: (info.schema, info.count) for name, info in wire.topics.items() if name != T.LOG.name} == {
        "/zenoh/stepopt/robot/state": ("stepopt.ControllerState", N_STATES),
        "/zenoh/stepopt/plan/current": ("stepopt.PlanUpdate", 1),
        "/zenoh/stepopt/experiment/note": ("stepopt.ZenohJson", 1),
        "/zenoh/stepopt/camera/left": ("stepopt.ZenohBytes", 1),
    }
    logs = [m["message"] for m in got[T.LOG.name]]
    assert "liveliness token stepopt/alive/planner appeared" in logs
    assert "liveliness token stepopt/alive/planner disappeared" in logs
    assert sum("stepopt/experiment/note" in line and "does not name" in line for line in logs) == 1

    line = stdout.decode().strip()
    assert line.startswith(f"{out}: ") and f"/zenoh/stepopt/robot/state {N_STATES}" in line, line
    assert "/zenoh/stepopt/plan/current 1" in line and "kB" in line and "0 dropped" in line, line


def test_sigterm_finishes_the_file_and_exits_0(tmp_path: Path) -> None:
    endpoint = free_endpoint()
    out = tmp_path / "term.mcap"
    session = open_session(ZenohConfig(mode="peer", listen=(endpoint,), connect=()))
    ready = threading.Event()
    watch = session.liveliness().declare_subscriber(Keys("r2").alive("recorder"), lambda _: ready.set(), history=True)
    proc = subprocess.Popen(
        [*STEPOPT, "record", str(out), "--connect", endpoint, "--prefix", "r2", "-q"],
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        env=marked_env(),
        cwd=ROOT,
    )
    try:
        assert wait_for(lambda: ready.is_set() or proc.poll() is not None, 30.0) and ready.is_set()
        proc.send_signal(signal.SIGTERM)
        stdout, stderr = proc.communicate(timeout=30)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
        watch.undeclare()
        session.close()
    assert proc.returncode == 0 and stderr == b"", stderr
    assert stdout.decode().startswith(f"{out}: ")
    assert check_session(out).ok and open_mcap(out).config["recorder"]["key_expr"] == "stepopt/r2/**"


def test_record_stops_after_its_duration(tmp_path: Path) -> None:
    out = tmp_path / "quiet.mcap"
    proc = run("record", out, "--connect", free_endpoint(), "--duration", "0.3", "--format", "json", timeout=60)
    assert proc.returncode == 0, proc.stderr
    summary = json.loads(proc.stdout)
    assert summary["stopped"] == "duration" and summary["received"] == 0 and summary["bytes"] == out.stat().st_size
    assert check_session(out).ok


@pytest.mark.parametrize(
    ("args", "code", "field"),
    [
        (["out.json"], 4, "OUT.mcap"),
        (["no/such/folder/out.mcap"], 4, "OUT.mcap"),
        (["out.mcap", "--duration", "0"], 2, "--duration"),
        (["out.mcap", "--key-expr", "stepopt/#"], 2, "--key-expr"),
        (["out.mcap", "--prefix", "plan"], 2, "--prefix"),
        (["out.mcap", "--mode", "client", "--connect", "tcp/127.0.0.1:9"], 3, "--connect"),  # no router: 5 s
    ],
)
def test_record_refuses_bad_input_with_one_json_error(tmp_path: Path, args: list[str], code: int, field: str) -> None:
    proc = run("record", *args, cwd=tmp_path, timeout=60)
    assert proc.returncode == code, proc.stderr
    err = error_of(proc)
    assert err["field"] == field, err
    assert proc.stdout == "" and not list(tmp_path.iterdir())


class FakeSample:
    """What :class:`ZenohRecording` reads of a ``zenoh.Sample``."""

    def __init__(self, key: str, payload: bytes, delete: bool = False) -> None:
        import zenoh

        self.key_expr = key
        self.payload = zenoh.ZBytes(payload)
        self.kind = zenoh.SampleKind.DELETE if delete else zenoh.SampleKind.PUT
        self.encoding = zenoh.Encoding.APPLICATION_JSON if payload[:1] == b"{" else zenoh.Encoding.ZENOH_BYTES
        self.timestamp = None


def test_keys_map_to_topics_with_and_without_a_robot_prefix(tmp_path: Path) -> None:
    from services.recording import open_recording
    from services.zenoh_recording import ZenohRecording, key_kind

    assert [
        key_kind(k)
        for k in (
            "stepopt/robot/state",
            "stepopt/hrp2a/robot/state",
            "stepopt/sim/world",
            "stepopt/sim/sim/world",
            "stepopt/hrp2a/alive/planner",
            "stepopt/hrp2a/target",
            "stepopt/foo/bar",
            "other/robot/state",
        )
    ] == ["robot/state", "robot/state", "sim/world", "sim/world", "alive/planner", "target", None, None]
    out = tmp_path / "mapped.mcap"
    target = {"version": 1, "seq": 3, "stamp": 12.5, "goal": {"x": 1.0, "y": 0.0, "theta": 0.0}}
    with open_recording(out, "recorder", {}, robot="unknown") as recorder:
        rec = ZenohRecording(recorder, clock=lambda sample: 1_000)
        rec.on_sample(FakeSample("stepopt/hrp2a/robot/state", encode(state(1))))  # type: ignore[arg-type]
        rec.on_sample(FakeSample("stepopt/hrp2a/target", encode(target)))  # type: ignore[arg-type]
        rec.on_sample(FakeSample("stepopt/hrp2a/target", b"[1, 2]"))  # type: ignore[arg-type]  # not an object
        rec.on_sample(FakeSample("stepopt/x", b"hello"))  # type: ignore[arg-type]
        rec.on_sample(FakeSample("stepopt/x", b'{"a": 1}'))  # type: ignore[arg-type]
        assert (rec.received, rec.keys, rec.failed) == (5, 3, 0)
    assert check_session(out).ok
    wire = open_mcap(out)
    assert {name: info.schema for name, info in wire.topics.items() if name != T.LOG.name} == {
        "/zenoh/stepopt/hrp2a/robot/state": "stepopt.ControllerState",
        "/zenoh/stepopt/hrp2a/target": "stepopt.TargetUpdate",
        "/zenoh/stepopt/hrp2a/target#bytes": "stepopt.ZenohBytes",
        "/zenoh/stepopt/x": "stepopt.ZenohBytes",
        "/zenoh/stepopt/x#json": "stepopt.ZenohJson",
    }
    assert [m.data for m in wire.messages("/zenoh/stepopt/hrp2a/target")] == [target]
    assert {m.log_time for m in wire.messages() if m.topic != T.LOG.name} == {1_000}
    logs = [m.data["message"] for m in wire.messages(T.LOG.name)]
    assert sum("stepopt/x" in line for line in logs) == 1  # one warning for the unknown key
    assert any("stepopt/hrp2a/target" in line and "not a JSON object" in line for line in logs)
