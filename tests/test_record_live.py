"""The live view (``--live``): the recorded messages streamed by foxglove-sdk's WebSocket server.

A real WebSocket client (``websockets``) speaks the server's subprotocol: it reads ``serverInfo``
and ``advertise`` (JSON text frames), subscribes to a channel and decodes the binary message
frames (opcode 1, subscription id u32, log time u64, payload), whose payload must be the bytes
the MCAP file holds for that message.
"""

from __future__ import annotations

import json
import socket
import struct
import subprocess
import sys
import time
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import websockets.sync.client as ws_client  # in the [test] extra, with foxglove-sdk: a missing one fails, not skips
from mcap.reader import make_reader

from stepopt.record import topics as T
from stepopt.record.foxglove import stamp
from stepopt.record.session import SessionInfo
from stepopt.record.writer import Recorder
from tests.clikit import ROOT, STEPOPT, error_of, marked_env, run

pytestmark = pytest.mark.service


SUBPROTOCOL = "foxglove.sdk.v1"
MESSAGE_DATA = 1  # binary opcode of a message frame


def log_message(t_ns: int, i: int) -> dict[str, Any]:
    return {"timestamp": stamp(t_ns), "level": 2, "message": f"live {i}", "name": "test", "file": "", "line": i}


class Viewer:
    """A minimal Foxglove WebSocket client: what a viewer does on connecting and subscribing."""

    def __init__(self, ws: Any) -> None:
        self.ws = ws
        assert ws.subprotocol == SUBPROTOCOL
        self.server_info: dict[str, Any] | None = None
        self.channels: dict[str, dict[str, Any]] = {}
        self.frames: list[tuple[int, int, bytes]] = []

    def _read(self, timeout: float) -> None:
        frame = self.ws.recv(timeout=timeout)
        if isinstance(frame, str):
            op = json.loads(frame)
            if op["op"] == "serverInfo":
                self.server_info = op
            elif op["op"] == "advertise":
                self.channels.update({c["topic"]: c for c in op["channels"]})
        else:
            opcode, sub, log_time = struct.unpack_from("<BIQ", frame)
            assert opcode == MESSAGE_DATA, frame[:16]
            self.frames.append((sub, log_time, bytes(frame[13:])))

    def read_until(self, done: Any, timeout: float = 20.0, between: Any = None) -> None:
        """Read frames until ``done()``, at most ``timeout`` s; ``between()`` runs when none came for 50 ms."""
        deadline = time.monotonic() + timeout
        while not done():
            if time.monotonic() > deadline:
                raise AssertionError(f"timed out; channels {sorted(self.channels)}, {len(self.frames)} frames")
            try:
                self._read(0.05)
            except TimeoutError:
                if between is not None:
                    between()

    def subscribe(self, topic: str, sub_id: int) -> None:
        channel = self.channels[topic]
        self.ws.send(json.dumps({"op": "subscribe", "subscriptions": [{"id": sub_id, "channelId": channel["id"]}]}))


@contextmanager
def viewer_of(url: str) -> Iterator[Viewer]:
    """A :class:`Viewer` connected to ``url`` with the server's subprotocol (closed at the end)."""
    with ws_client.connect(url, subprotocols=[SUBPROTOCOL], open_timeout=10) as ws:
        yield Viewer(ws)


@pytest.fixture
def live() -> Iterator[Any]:
    from stepopt.record.live import LiveSink

    sink = LiveSink("127.0.0.1", 0)
    yield sink
    sink.close()


def recorded(path: Path, topic: str) -> tuple[bytes, dict[int, bytes]]:
    """The schema and the messages (log time -> bytes) of ``topic`` in the file."""
    with open(path, "rb") as fh:
        messages: dict[int, bytes] = {}
        schema = b""
        for sch, channel, message in make_reader(fh).iter_messages(topics=[topic]):
            assert channel.topic == topic
            schema = sch.data
            messages[message.log_time] = message.data
    return schema, messages


def test_a_viewer_gets_the_recorded_messages_live(tmp_path: Path, live: Any) -> None:
    path = tmp_path / "live.mcap"
    rec = Recorder(path, SessionInfo.create("hrp2like", {}, role="test"), live=live)
    t = 1_700_000_000_000_000_000
    sent: dict[int, dict[str, Any]] = {}

    def send() -> None:
        i = len(sent)
        sent[t + i] = log_message(t + i, i)
        rec.log(T.LOG, sent[t + i], t + i)

    send()  # the channel exists from the first message on
    with viewer_of(live.url) as viewer:
        viewer.read_until(lambda: viewer.server_info is not None and T.LOG.name in viewer.channels)
        assert viewer.server_info is not None and viewer.server_info["name"] == "stepopt"
        channel = viewer.channels[T.LOG.name]
        assert (channel["encoding"], channel["schemaName"], channel["schemaEncoding"]) == (
            "json",
            "foxglove.Log",
            "jsonschema",
        )
        viewer.subscribe(T.LOG.name, 7)
        # the subscription takes effect in the server's thread: log until a frame comes back
        viewer.read_until(lambda: len(viewer.frames) >= 3, between=send)
    rec.close()
    schema, messages = recorded(path, T.LOG.name)
    assert json.loads(channel["schema"]) == json.loads(schema)  # the schema the file has
    assert len(messages) == len(sent)
    for sub, log_time, payload in viewer.frames:
        assert sub == 7
        assert payload == messages[log_time]  # the bytes the file holds, at the same log time
        assert json.loads(payload) == sent[log_time]
    assert live.failed == 0 and live.logged == len(sent)


def test_a_viewer_connecting_late_still_gets_the_robot_drawn(tmp_path: Path, live: Any) -> None:
    """The robot's drawing is sent once, at the start: a viewer subscribing later gets it again."""
    from stepopt.record.foxglove import cube, entity, pose, scene_update

    path = tmp_path / "late.mcap"
    t = 1_700_000_000_000_000_000
    drawing = scene_update(
        [entity(t, "robot/base_link", "base_link", cubes=[cube(pose(), (0.2, 0.3, 0.4), (1, 1, 1, 1))])]
    )
    with Recorder(path, SessionInfo.create("hrp2like", {}, role="test"), live=live) as rec:
        rec.log(T.ROBOT_LINKS, drawing, t)
        with viewer_of(live.url) as viewer:
            viewer.read_until(lambda: T.ROBOT_LINKS.name in viewer.channels)
            viewer.subscribe(T.ROBOT_LINKS.name, 2)
            viewer.read_until(lambda: len(viewer.frames) >= 1)  # nothing logged after the subscription
    _, messages = recorded(path, T.ROBOT_LINKS.name)
    assert viewer.frames == [(2, t, messages[t])]


def test_a_failing_live_view_does_not_break_the_recording(tmp_path: Path, live: Any) -> None:
    class Broken:
        def log(self, *args: Any, **kwargs: Any) -> None:
            raise RuntimeError("viewer gone")

    live._channels[T.LOG.name] = Broken()
    path = tmp_path / "broken.mcap"
    with Recorder(path, SessionInfo.create("hrp2like", {}, role="test"), live=live) as rec:
        for i in range(3):
            assert rec.log(T.LOG, log_message(i, i), i)
    assert live.failed == 3 and live.logged == 0
    assert len(recorded(path, T.LOG.name)[1]) == 3


@pytest.mark.sim
def test_simulate_live_streams_the_robot_state(tmp_path: Path) -> None:
    """``stepopt simulate --record --live``: a viewer subscribes to the robot state during the walk."""
    path = tmp_path / "walk.mcap"
    proc = subprocess.Popen(
        [
            *STEPOPT,
            "simulate",
            "models/scenes/sim_holes.json",
            "--inprocess",
            "--max-time",
            "4",
            "--record",
            str(path),
            "--live",
            "--live-port",
            "0",
            "--format",
            "json",
        ],
        cwd=ROOT,
        env=marked_env(),
        stdout=subprocess.PIPE,
        stderr=subprocess.PIPE,
        text=True,
    )
    try:
        assert proc.stderr is not None
        url = None
        for line in proc.stderr:  # the URL comes before the walk starts
            if "live view on " in line:
                url = line.split("live view on ", 1)[1].split()[0]
                break
        assert url is not None and url.startswith("ws://127.0.0.1:"), "no live view line on stderr"
        with viewer_of(url) as viewer:
            topic = T.ROBOT_STATE.name
            viewer.read_until(lambda: topic in viewer.channels, timeout=60)
            viewer.subscribe(topic, 1)
            viewer.read_until(lambda: len(viewer.frames) >= 5, timeout=60)
            schema = json.loads(viewer.channels[topic]["schema"])
        out, err = proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    assert proc.returncode == 0, err
    assert json.loads(out)["recording"]["messages"] > 0
    file_schema, messages = recorded(path, T.ROBOT_STATE.name)
    assert json.loads(file_schema) == schema
    validator = jsonschema.Draft202012Validator(schema)
    for _, log_time, payload in viewer.frames:
        assert payload == messages[log_time]
        validator.validate(json.loads(payload))


def test_live_without_foxglove_sdk_is_a_clean_usage_error(
    tmp_path: Path, monkeypatch: pytest.MonkeyPatch, capsys: pytest.CaptureFixture[str]
) -> None:
    from services.commands.simulate import simulate_main

    monkeypatch.setitem(sys.modules, "foxglove", None)  # import foxglove raises ImportError
    code = simulate_main(
        ["models/scenes/sim_holes.json", "--inprocess", "-q", "--record", str(tmp_path / "x.mcap"), "--live"]
    )
    err = capsys.readouterr().err
    assert code == 2, err
    error = json.loads(err.strip().splitlines()[-1])["error"]
    assert error["field"] == "--live"
    assert "pip install 'stepopt[live]'" in error["message"]
    assert not (tmp_path / "x.mcap").exists() or (tmp_path / "x.mcap").stat().st_size == 0


def test_live_needs_record() -> None:
    proc = run("simulate", "models/scenes/sim_holes.json", "--live", "-q")
    assert proc.returncode == 2
    assert error_of(proc)["field"] == "--live"


def _free_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def test_serve_planner_live_streams_its_replies(tmp_path: Path) -> None:
    """``stepopt serve planner --record --live``: a viewer subscribed to the replies gets the next one as recorded."""
    from services.client import PlannerClient
    from services.launch import ChildService
    from services.zenoh_session import ZenohConfig

    scene = json.loads((ROOT / "models" / "scenes" / "sim_bar_moved.json").read_text())
    path = tmp_path / "planner.mcap"
    port = _free_port()
    args = ["--record", str(path), "--live", "--live-port", str(port), "--log-level", "INFO"]
    with ChildService("planner", "planner", args) as child, viewer_of(f"ws://127.0.0.1:{port}") as viewer:
        topic = T.PLAN_REPLY.name
        with PlannerClient(ZenohConfig(connect=(child.endpoint,)), client_id="live") as client:
            assert client.wait_ready(20.0)
            client.plan(scene, timeout=60.0, request_id="first")  # the reply channel is made on its first message
            viewer.read_until(lambda: topic in viewer.channels)
            viewer.subscribe(topic, 3)
            goal = {"x": 5.42, "y": 0.0, "theta": 0.0}
            # the first reply's channel is announced as it is made, just before that reply is logged: a viewer
            # that subscribes at once may still get the first reply (seen once in CI); the next one it must get
            viewer.read_until(
                lambda: any(json.loads(p)["request_id"] == "again" for _s, _t, p in viewer.frames),
                timeout=60,
                between=lambda: client.plan({**scene, "goal": goal}, timeout=60.0, request_id="again"),
            )
    _, messages = recorded(path, topic)
    assert viewer.frames
    for sub, log_time, payload in viewer.frames:  # every frame streamed is the message recorded at its log time
        assert sub == 3 and json.loads(payload)["request_id"] in ("first", "again")
        assert payload == messages[log_time]


@pytest.mark.parametrize(
    "command",
    [
        ["serve", "planner"],
        ["serve", "controller", "models/scenes/sim_holes.json"],
        ["simulate", "models/scenes/sim_holes.json", "--inprocess", "-q"],
    ],
    ids=["serve-planner", "serve-controller", "simulate"],
)
def test_each_live_command_without_foxglove_sdk_exits_2(tmp_path: Path, command: list[str]) -> None:
    """The same error from every command with ``--live``, foxglove-sdk hidden from a child process."""
    argv = [*command, "--record", str(tmp_path / "x.mcap"), "--live"]
    code = f"import sys; sys.modules['foxglove'] = None; from services.cli import main; sys.exit(main({argv!r}))"
    proc = subprocess.run(
        [sys.executable, "-c", code],
        cwd=ROOT,
        env=marked_env(),
        capture_output=True,
        text=True,
        timeout=120,
        check=False,
    )
    assert proc.returncode == 2, proc.stderr
    error = error_of(proc)
    assert error["field"] == "--live" and error["code"] == "missing_dependency"
    assert "pip install 'stepopt[live]'" in error["message"]


def test_a_taken_port_is_exit_4_naming_live_port(live: Any) -> None:
    import argparse

    from services.commands.output import CommandError
    from services.recording import open_live

    with pytest.raises(CommandError) as taken:
        open_live(argparse.Namespace(live=True, live_port=live.port, record="x.mcap"))
    assert (taken.value.exit_code, taken.value.field) == (4, "--live-port")
    assert str(live.port) in taken.value.message
