"""services.client: PlannerClient and ``stepopt query`` against a real service on loopback."""

from __future__ import annotations

import json
import threading
import time
from pathlib import Path

import pytest

from services.client import PlannerClient, ServiceError
from services.commands.query import main as query_main
from services.config import ServiceConfig
from services.launch import free_endpoint
from services.planner import PlannerService
from services.zenoh_session import ZenohConfig

from servicekit import GatedPlannerService

pytestmark = pytest.mark.service

ROOT = Path(__file__).resolve().parents[1]
SCENE_FILE = ROOT / "models/scenes/example.json"


@pytest.fixture(scope="module")
def service() -> GatedPlannerService:
    ep = free_endpoint()
    cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()), robots=("cli",))
    with GatedPlannerService(cfg) as svc:
        yield svc


@pytest.fixture(scope="module")
def endpoint(service: GatedPlannerService) -> str:
    return service.config.zenoh.listen[0]


def test_wait_ready_is_false_after_the_timeout_when_no_service_runs() -> None:
    with PlannerClient(ZenohConfig(connect=(free_endpoint(),))) as c:
        t0 = time.monotonic()
        assert not c.wait_ready(0.3)
        assert time.monotonic() - t0 >= 0.3, "it waited the whole timeout"
        with pytest.raises(ServiceError) as e:
            c.plan(json.loads(SCENE_FILE.read_text()), timeout=0.2)
        assert e.value.code == "unavailable"


def test_a_client_opened_before_the_service_sees_it_appear() -> None:
    ep = free_endpoint()
    with PlannerClient(ZenohConfig(connect=(ep,)), robot="late") as c:
        gone = threading.Event()
        c.on_liveliness(lambda alive: None if alive else gone.set())
        assert not c.alive
        cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()), robots=("late",))
        with PlannerService(cfg):
            assert c.wait_ready(10.0)
        assert gone.wait(10.0), "the token is withdrawn when the service stops"
        assert not c.alive


def test_reply_slower_than_the_client_timeout_is_a_timeout(service: GatedPlannerService, endpoint: str) -> None:
    with PlannerClient(ZenohConfig(connect=(endpoint,)), robot="cli", client_id="slow") as c:
        assert c.wait_ready(10.0)
        with service.gate.closed():  # the service cannot answer until the client has given up
            with pytest.raises(ServiceError) as e:
                c.plan(json.loads(SCENE_FILE.read_text()), timeout=0.2)
            assert service.gate.wait_held(1, 30.0), "the request reached a planner and is still unanswered"
        assert e.value.code == "timeout"
        assert c.plan(json.loads(SCENE_FILE.read_text()), timeout=60.0)["stats"]["verified"], "and later ones work"


def test_query_prints_the_plan_and_exits_0(endpoint: str, capsys: pytest.CaptureFixture[str]) -> None:
    rc = query_main([str(SCENE_FILE), "--prefix", "cli", "--connect", endpoint, "--timeout", "30"])
    out = capsys.readouterr()
    assert rc == 0, out.err
    plan = json.loads(out.out)
    assert plan["stats"]["verified"] and len(plan["footsteps"]) >= 2


@pytest.mark.parametrize(
    ("goal", "rc", "code"),
    [
        ({"x": 40.0, "y": 0.0, "theta": 0.0}, 1, "infeasible"),
        ({"x": "far", "y": 0.0, "theta": 0.0}, 2, "invalid_request"),
    ],
)
def test_query_exit_code_and_error_json_on_stderr(
    goal: dict, rc: int, code: str, endpoint: str, tmp_path: Path, capsys: pytest.CaptureFixture[str]
) -> None:
    scene = {**json.loads(SCENE_FILE.read_text()), "goal": goal}
    f = tmp_path / "scene.json"
    f.write_text(json.dumps(scene))
    assert query_main([str(f), "--prefix", "cli", "--connect", endpoint, "--timeout", "30"]) == rc
    out = capsys.readouterr()
    assert out.out == ""
    assert json.loads(out.err)["error"]["code"] == code


def test_query_of_an_unreadable_file_exits_2(tmp_path: Path, capsys: pytest.CaptureFixture[str]) -> None:
    f = tmp_path / "bad.json"
    f.write_text("{not json")
    assert query_main([str(f), "--connect", free_endpoint(), "--timeout", "0.2"]) == 2
    assert json.loads(capsys.readouterr().err)["error"]["field"] == "file"


def test_query_with_no_service_exits_3_after_the_timeout(capsys: pytest.CaptureFixture[str]) -> None:
    t0 = time.monotonic()
    assert query_main([str(SCENE_FILE), "--connect", free_endpoint(), "--timeout", "0.3"]) == 3
    assert time.monotonic() - t0 >= 0.3, "it waited the whole timeout"
    assert json.loads(capsys.readouterr().err)["error"]["code"] == "unavailable"
