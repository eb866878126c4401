"""The planner service on real Zenoh sessions over loopback (services/planner.py).

One in-process service (robots ``alpha`` and ``beta``) serves most tests; its planners pass a
gate (tests/servicekit.py) that a test closes to hold requests provably in flight. The signal
and crash tests run ``python -m services.planner`` as a separate process, or worker processes.
Every test picks free ports; no test waits on a sleep.
"""

from __future__ import annotations

import copy
import json
import math
import multiprocessing
import os
import signal
import subprocess
import sys
import threading
import time
from pathlib import Path
from typing import Any

import jsonschema
import pytest
import zenoh

from services.client import PlannerClient, ServiceError
from services.config import ServiceConfig
from services.launch import free_endpoint
from services.planner import PlannerService
from services.protocol import Keys
from services.protocol.schemas import validator
from services.zenoh_session import ZenohConfig, open_session

from servicekit import Gate, GatedPlannerService, JsonLog, Replies, probe, wait_for

pytestmark = pytest.mark.service

ROOT = Path(__file__).resolve().parents[1]
SCENE = json.loads((ROOT / "models/scenes/example.json").read_text())
HAND_SCENE = json.loads((ROOT / "models/scenes/grasp_table_front.json").read_text())
ZENOH_LEASE_S = 10.0
"""Zenoh's default lease [s]: a peer that vanishes without closing its link is noticed after it."""


def scene_with_goal(x: float, y: float, theta: float = 0.0) -> dict:
    s = copy.deepcopy(SCENE)
    s["goal"] = {"x": x, "y": y, "theta": theta}
    return s


def final_stance(plan: dict) -> tuple[float, float]:
    """Midpoint of the last two footprints [m]."""
    a, b = plan["footsteps"][-2:]
    return (a["x"] + b["x"]) / 2, (a["y"] + b["y"]) / 2


def validate(message: str, obj: dict) -> None:
    """Validate against the protocol schema, and the scene and plan schemas it references."""
    validator(message).validate(obj)


def sync(client: PlannerClient) -> None:
    """A round trip to the service on the client's session (a request it refuses at once).

    Zenoh delivers a session's declarations before its later queries: once this is answered,
    the service routes to every subscriber the client declared before.
    """
    with pytest.raises(ServiceError) as e:
        client.plan({"version": 1}, timeout=10.0)
    assert e.value.code == "invalid_request"


def plan_request(scene: dict, request_id: str, client_id: str | None = None) -> dict[str, Any]:
    out: dict[str, Any] = {"version": 1, "scene": scene, "request_id": request_id}
    if client_id is not None:
        out["client_id"] = client_id
    return out


@pytest.fixture(scope="module")
def endpoint() -> str:
    return free_endpoint()


@pytest.fixture(scope="module")
def service(endpoint: str):
    cfg = ServiceConfig(
        zenoh=ZenohConfig(mode="peer", listen=(endpoint,), connect=()), robots=("alpha", "beta"), workers=2
    )
    with GatedPlannerService(cfg) as svc:
        yield svc


@pytest.fixture(scope="module")
def gate(service: GatedPlannerService) -> Gate:
    """Open unless a test closes it; the service's planners (queries and streams) pass it."""
    return service.gate


@pytest.fixture(scope="module")
def alpha(service, endpoint: str):
    with PlannerClient(ZenohConfig(connect=(endpoint,)), robot="alpha", client_id="test-alpha") as c:
        assert c.wait_ready(10.0)
        c.plan(SCENE, timeout=30.0)  # cold: builds the NLP once for this client
        yield c


@pytest.fixture(scope="module")
def raw(service, endpoint: str):
    """A bare Zenoh session, to send payloads the client would never build."""
    s = open_session(ZenohConfig(connect=(endpoint,)))
    with PlannerClient(robot="alpha", session=s) as watcher:
        assert watcher.wait_ready(10.0)
    yield s
    s.close()


def raw_query(session: zenoh.Session, payload: bytes, key: str = "stepopt/alpha/plan") -> tuple[bool, dict]:
    replies = list(session.get(key, payload=payload, timeout=10.0))
    assert len(replies) == 1, "exactly one reply per query"
    r = replies[0]
    sample = r.ok if r.ok is not None else r.err
    assert str(sample.encoding).startswith("application/json")
    return r.ok is not None, json.loads(sample.payload.to_bytes())


def test_plan_by_query_is_verified_and_answers_its_request_id(alpha: PlannerClient) -> None:
    plan = alpha.plan(scene_with_goal(1.9, 0.25, 0.2), request_id="req-1", timeout=10.0)
    assert plan["request_id"] == "req-1"
    assert plan["stats"]["verified"] and plan["stats"]["warm"]
    x, y = final_stance(plan)
    assert math.hypot(x - 1.9, y - 0.25) < 0.02
    validate("plan-reply", plan)


def test_the_protocol_schemas_check_the_scene_and_plan_they_reference(alpha: PlannerClient) -> None:
    plan = alpha.plan(SCENE, timeout=10.0)
    validate("plan-reply", plan)
    bad_plan = copy.deepcopy(plan)
    bad_plan["footsteps"][0]["side"] = "middle"
    with pytest.raises(jsonschema.ValidationError, match="middle"):
        validate("plan-reply", bad_plan)
    validate("plan-request", {"version": 1, "scene": SCENE})
    bad_scene = {**SCENE, "obstacles": [{"type": "circle_hole", "x": 1.0, "y": 0.0, "radius": "big"}]}
    with pytest.raises(jsonschema.ValidationError, match="big"):
        validate("plan-request", {"version": 1, "scene": bad_scene})


BAD_PAYLOADS = {
    "malformed JSON": (b'{"version": 1, "scene": ', ""),
    "not an object": (b"[1, 2, 3]", ""),
    "not UTF-8": (b"\xff\xfe{}", ""),
    "NaN": (json.dumps({"version": 1, "scene": SCENE}).replace('"x": 2.0', '"x": NaN').encode(), ""),
    "overflowing number": (
        json.dumps({"version": 1, "scene": SCENE}).replace('"x": 2.0', '"x": 1e999').encode(),
        "scene.goal.x",
    ),
    "wrong type": (
        json.dumps(
            {"version": 1, "scene": {**SCENE, "obstacles": [{"type": "circle_hole", "x": 1, "y": 0, "radius": "big"}]}}
        ).encode(),
        "scene.obstacles[0].radius",
    ),
    "missing scene": (json.dumps({"version": 1}).encode(), "scene"),
    "unknown version": (json.dumps({"version": 7, "scene": SCENE}).encode(), "version"),
    "huge obstacle array": (
        json.dumps(
            {
                "version": 1,
                "scene": {
                    **SCENE,
                    "obstacles": [{"type": "circle_hole", "x": 5.0 + i, "y": 0.0, "radius": 0.1} for i in range(1000)],
                },
            }
        ).encode(),
        "scene.obstacles",
    ),
    "huge committed array": (
        json.dumps(
            {"version": 1, "scene": SCENE, "committed": [{"side": "left", "x": 0.0, "y": 0.1, "theta": 0.0}] * 500}
        ).encode(),
        "committed",
    ),
    "oversized payload": (json.dumps({"version": 1, "scene": SCENE, "pad": "x" * 400_000}).encode(), ""),
    "bad committed step": (
        json.dumps(
            {"version": 1, "scene": SCENE, "committed": [{"side": "middle", "x": 0.0, "y": 0.1, "theta": 0.0}]}
        ).encode(),
        "committed[0].side",
    ),
    "hand goal with a bad side": (
        json.dumps({"version": 1, "scene": {**SCENE, "goal": {"hand": [1.0, 0.0, 0.8], "side": "middle"}}}).encode(),
        "scene.goal.side",
    ),
}


@pytest.mark.parametrize("case", list(BAD_PAYLOADS))
def test_bad_request_gets_invalid_request_then_service_still_plans(
    case: str, raw: zenoh.Session, alpha: PlannerClient
) -> None:
    payload, field = BAD_PAYLOADS[case]
    ok, body = raw_query(raw, payload)
    assert not ok
    validate("error", body)
    assert body["error"]["code"] == "invalid_request"
    assert body["error"]["field"] == field
    assert body["error"]["message"]
    assert alpha.plan(scene_with_goal(2.0, 0.3, 0.3), timeout=10.0)["stats"]["verified"]


def test_infeasible_goal_is_answered_infeasible_with_the_reason(alpha: PlannerClient) -> None:
    too_far = scene_with_goal(30.0, 0.0)
    with pytest.raises(ServiceError) as e:
        alpha.plan(too_far, request_id="too-far", timeout=10.0)
    assert e.value.code == "infeasible" and "intermediate goal" in e.value.message
    assert e.value.request_id == "too-far"
    assert alpha.plan(SCENE, timeout=10.0)["stats"]["verified"]


def test_solve_over_the_request_deadline_is_answered_timeout(alpha: PlannerClient) -> None:
    with pytest.raises(ServiceError) as e:
        alpha.plan(scene_with_goal(2.05, 0.3, 0.3), solve_timeout_ms=1e-6, timeout=10.0)
    assert e.value.code == "timeout" and e.value.field == "timeout_ms"


def test_two_robot_prefixes_are_planned_independently(alpha: PlannerClient, endpoint: str) -> None:
    with PlannerClient(ZenohConfig(connect=(endpoint,)), robot="beta", client_id="test-alpha") as beta:
        assert beta.wait_ready(5.0)
        pb = beta.plan(scene_with_goal(1.6, 0.35, 0.0), timeout=30.0)
    pa = alpha.plan(scene_with_goal(2.0, 0.3, 0.3), timeout=10.0)
    assert pa["stats"]["warm"], "beta's request (same client id) must not disturb alpha's warm start"
    assert not pb["stats"]["warm"], "beta has its own (cold) warm-start state"
    assert math.hypot(final_stance(pb)[0] - 1.6, final_stance(pb)[1] - 0.35) < 0.02
    assert math.hypot(final_stance(pa)[0] - 2.0, final_stance(pa)[1] - 0.3) < 0.02


def test_queries_beyond_the_workers_are_answered_overloaded_at_once(
    raw: zenoh.Session, gate: Gate, alpha: PlannerClient
) -> None:
    key = Keys("alpha").plan
    replies = Replies()
    with gate.closed():
        for k in range(2):  # one per worker, held in flight at the gate
            replies.query(raw, key, f"held-{k}", plan_request(SCENE, f"held-{k}", f"held-{k}"), timeout=60.0)
        assert gate.wait_held(2, 30.0), "both workers hold a request"
        for k in range(10):
            replies.query(raw, key, f"extra-{k}", plan_request(SCENE, f"extra-{k}", "test-alpha"), timeout=60.0)
        extra = replies.wait_all([f"extra-{k}" for k in range(10)], 30.0)
        assert len(extra) == 10, f"answered while both workers were held: {sorted(extra)}"
        assert gate.held == 2, "the extra queries were answered while both held ones were still unsolved"
    for k in range(10):
        ok, body = extra[f"extra-{k}"]
        assert not ok and body["error"]["code"] == "overloaded" and body["request_id"] == f"extra-{k}"
        validate("error", body)
    for k in range(2):
        got = replies.wait(f"held-{k}", 60.0)
        assert got is not None and got[0] and got[1]["request_id"] == f"held-{k}" and got[1]["stats"]["verified"]
    assert replies.order()[-2:] in (["held-0", "held-1"], ["held-1", "held-0"])
    assert alpha.plan(SCENE, timeout=10.0)["stats"]["verified"]


def test_target_stream_replans_and_publishes_the_answered_seq(alpha: PlannerClient) -> None:
    got: list[dict] = []
    sub = alpha.subscribe_plans(got.append)
    try:
        sync(alpha)  # the service routes plan/current to this subscriber
        alpha.publish_target({"x": 1.8, "y": 0.2, "theta": 0.1}, seq=1, scene=SCENE)
        assert wait_for(lambda: any(u["seq"] == 1 for u in got), 30.0)
        alpha.publish_target({"x": 1.9, "y": 0.25, "theta": 0.1}, seq=2)  # goal only: base scene kept
        assert wait_for(lambda: any(u["seq"] == 2 for u in got), 10.0)
    finally:
        sub.undeclare()
    update = next(u for u in got if u["seq"] == 2)
    validate("plan-update", update)
    assert update["plan"]["stats"]["warm"]
    x, y = final_stance(update["plan"])
    assert math.hypot(x - 1.9, y - 0.25) < 0.02


def test_100_targets_arriving_during_a_solve_coalesce_to_the_newest(alpha: PlannerClient, gate: Gate) -> None:
    got: list[dict] = []
    sub = alpha.subscribe_plans(got.append)
    try:
        sync(alpha)
        alpha.publish_target({"x": 1.8, "y": 0.2, "theta": 0.0}, seq=1000, scene=SCENE)
        assert wait_for(lambda: any(u["seq"] == 1000 for u in got), 30.0)
        got.clear()
        goals = [(1.7 + 0.003 * i, 0.2 + 0.001 * i) for i in range(100)]
        with gate.closed():
            alpha.publish_target({"x": goals[0][0], "y": goals[0][1], "theta": 0.0}, seq=2000)
            assert gate.wait_held(1, 30.0), "the stream is solving target 2000"
            for i, (x, y) in enumerate(goals[1:], start=1):
                alpha.publish_target({"x": x, "y": y, "theta": 0.0}, seq=2000 + i)
            # A target the subscriber refuses at once: answered after it has taken the 99 before it.
            alpha.publish_target("not a goal", seq=2100)  # type: ignore[arg-type]
            assert wait_for(lambda: any(u["seq"] == 2100 for u in got), 30.0)
        assert wait_for(lambda: any(u["seq"] == 2099 for u in got), 30.0)
        alpha.publish_target({"x": goals[-1][0], "y": goals[-1][1], "theta": 0.0}, seq=3000)
        assert wait_for(lambda: any(u["seq"] == 3000 for u in got), 30.0)
    finally:
        sub.undeclare()
    assert [u["seq"] for u in got] == [2100, 2000, 2099, 3000], (
        "the solve held at the gate, then only the newest target, and nothing else before the next one"
    )
    assert got[0]["error"]["code"] == "invalid_request" and got[0]["error"]["field"] == "goal"
    plans = got[1:3]
    assert [u["coalesced"] for u in plans] == [0, 98], "the 98 targets between were skipped, and counted"
    assert sum(u["coalesced"] for u in plans) + len(plans) == 100
    for u in plans:
        validate("plan-update", u)
    x, y = final_stance(plans[-1]["plan"])
    assert math.hypot(x - goals[-1][0], y - goals[-1][1]) < 0.02


def test_four_clients_at_once_get_every_reply_once_matched_to_its_request() -> None:
    """Short variant of ``services/bench_service.py load``: 4 clients x 20 requests back to back, 4 workers.

    Each client has one request out at a time, so 4 workers are never all busy: any error,
    lost or mismatched reply is a fault, however slow the machine.
    """
    ep = free_endpoint()
    cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()), robots=("load",), workers=4)
    results: dict[int, dict] = {}
    warm = threading.Barrier(4)

    def run(k: int) -> None:
        sent, seen, errors = [], [], []
        with PlannerClient(ZenohConfig(connect=(ep,)), robot="load", client_id=f"load-{k}") as c:
            assert c.wait_ready(10.0)
            c.plan(SCENE, timeout=120.0)  # warm up this client's NLP
            warm.wait(120.0)
            for i in range(20):
                rid = f"load-{k}-{i}"
                sent.append(rid)
                try:
                    seen.append(
                        c.plan(scene_with_goal(2.0 + 0.01 * (i % 5), 0.3), request_id=rid, timeout=60.0)["request_id"]
                    )
                except ServiceError as e:
                    errors.append((rid, e.code))
        results[k] = {"sent": sent, "seen": seen, "errors": errors}

    with PlannerService(cfg):
        threads = [threading.Thread(target=run, args=(k,)) for k in range(4)]
        for t in threads:
            t.start()
        for t in threads:
            t.join(240)
    assert len(results) == 4
    for r in results.values():
        assert r["errors"] == [], "no lost, timed out or refused reply"
        assert r["seen"] == r["sent"], "every reply once, in order, with its own request id"


# ---------------------------------------------------------------- separate processes


def start_service(endpoint: str, *extra: str) -> tuple[subprocess.Popen, JsonLog]:
    """``python -m services.planner`` listening on ``endpoint``, and its JSON log (stderr) as it comes."""
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "services.planner", "--listen", endpoint, *extra],
        cwd=ROOT,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.PIPE,
    )
    assert proc.stderr is not None
    return proc, JsonLog(proc.stderr)


def stop_process(proc: subprocess.Popen) -> None:
    if proc.poll() is None:
        proc.send_signal(signal.SIGTERM)
        try:
            proc.wait(20)
        except subprocess.TimeoutExpired:
            proc.kill()
            proc.wait()


def test_internal_solver_failure_is_reported_and_the_service_keeps_serving() -> None:
    ep = free_endpoint()
    cfg = ServiceConfig(
        zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()), planner={"max_iter": -1, "solver": "ipopt"}
    )  # IPOPT refuses this option
    with PlannerService(cfg), PlannerClient(ZenohConfig(connect=(ep,))) as c:
        for _ in range(2):
            with pytest.raises(ServiceError) as e:
                c.plan(SCENE, timeout=30.0)
            assert e.value.code == "internal" and "RuntimeError" in e.value.message


def test_sigterm_answers_the_query_in_flight_withdraws_the_token_and_exits_0() -> None:
    ep = free_endpoint()
    proc, log = start_service(ep, "--workers", "1")
    replies = Replies()
    try:
        session = open_session(ZenohConfig(connect=(ep,)))
        try:
            with PlannerClient(session=session) as c:
                tokens: list[bool] = []
                c.on_liveliness(tokens.append)
                assert c.wait_ready(30.0)
                # The service's first plan builds its NLPs (seconds); the probe after it, on the same
                # session, is refused "busy" while the only worker holds it: it is in flight.
                replies.query(session, Keys(None).plan, "in-flight", plan_request(SCENE, "in-flight"), timeout=120.0)
                assert probe(session, replies, "probe-before") == "busy", "the plan request holds the only worker"
                proc.send_signal(signal.SIGTERM)
                n = 0
                while (state := probe(session, replies, f"probe-{n}")) == "busy":
                    n += 1
                assert state == "draining", f"new requests are refused while the service drains, not {state}"
                got = replies.wait("in-flight", 120.0)
                assert got is not None and got[0], f"the query in flight is answered with its plan: {got}"
                assert got[1]["request_id"] == "in-flight" and got[1]["stats"]["verified"]
                order = replies.order()
                assert order.index(f"probe-{n}") < order.index("in-flight"), (
                    "the plan was answered after the service had begun to drain: it was in flight at the signal"
                )
                assert wait_for(lambda: False in tokens, 10.0), "token withdrawn at shutdown"
        finally:
            session.close()
        assert proc.wait(60) == 0
    finally:
        if proc.poll() is None:
            proc.kill()
            proc.wait()
    records = log.close()
    events = [r["event"] for r in records]
    assert {"ready", "stopping", "stopped"} <= set(events), log.lines[-5:]
    served = [i for i, r in enumerate(records) if r["event"] == "plan" and r.get("request_id") == "in-flight"]
    assert len(served) == 1 and records[served[0]]["status"] == "ok" and records[served[0]]["solve_ms"] > 0
    assert events.index("stopping") < served[0] < events.index("stopped")


def test_sigkill_during_a_stream_is_noticed_from_the_closed_link_and_clients_recover_after_restart(
    tmp_path: Path,
) -> None:
    ep = free_endpoint()
    scene_file = tmp_path / "scene.json"
    scene_file.write_text(json.dumps(SCENE))
    args = ("--stream-scene", str(scene_file))
    proc, _ = start_service(ep, *args)
    try:
        with PlannerClient(ZenohConfig(connect=(ep,))) as c:
            lost: list[float] = []
            c.on_liveliness(lambda alive: None if alive else lost.append(time.monotonic()))
            got: list[dict] = []
            c.subscribe_plans(got.append)
            assert c.wait_ready(20.0)

            def stream_until(seq0: int, pred, timeout: float) -> int:
                seq, deadline = seq0, time.monotonic() + timeout
                while time.monotonic() < deadline and not pred():
                    c.publish_target({"x": 1.9 + 0.001 * (seq % 10), "y": 0.3, "theta": 0.3}, seq=seq)
                    seq += 1
                    time.sleep(0.05)
                return seq

            seq = stream_until(0, lambda: any("plan" in u for u in got), 30.0)
            assert any("plan" in u for u in got)
            killed_at = time.monotonic()
            proc.send_signal(signal.SIGKILL)
            proc.wait(10)
            assert wait_for(lambda: bool(lost), ZENOH_LEASE_S)
            assert lost[0] - killed_at < ZENOH_LEASE_S / 2, "noticed from the closed link, not the lease expiry"
            assert not c.alive

            proc, _ = start_service(ep, *args)
            assert c.wait_ready(20.0), "the same client sees the restarted service"
            n_before = len(got)
            stream_until(seq, lambda: any("plan" in u for u in got[n_before:]), 30.0)
            assert any("plan" in u for u in got[n_before:]), "plans flow again on plan/current"
            assert c.plan(SCENE, timeout=30.0)["stats"]["verified"], "queries work again"
    finally:
        stop_process(proc)


def test_config_file_and_flags(tmp_path: Path) -> None:
    from services.config import ConfigError, apply_overrides, read_config_file, service_config_from_dict

    f = tmp_path / "planner.toml"
    f.write_text(
        '[zenoh]\nmode = "peer"\nlisten = ["tcp/127.0.0.1:7999"]\n'
        '[service]\nrobots = ["a", "b"]\nworkers = 3\n[planner]\nsolver = "ipopt"\n'
    )
    cfg = service_config_from_dict(read_config_file(f))
    assert cfg.robots == ("a", "b") and cfg.workers == 3 and cfg.zenoh.listen == ("tcp/127.0.0.1:7999",)
    assert not cfg.zenoh.multicast_scouting
    cfg = apply_overrides(cfg, mode="client", connect=["tcp/10.0.0.1:7447"])
    assert cfg.zenoh.mode == "client" and cfg.zenoh.listen == () and cfg.zenoh.connect == ("tcp/10.0.0.1:7447",)
    with pytest.raises(ConfigError, match="workerz"):
        service_config_from_dict({"service": {"workerz": 2}})
    with pytest.raises(ConfigError, match="robot name"):
        service_config_from_dict({"service": {"robots": ["a/b"]}})
    j = tmp_path / "planner.json5"
    j.write_text(
        "// JSON5: comments, unquoted keys, trailing commas\n"
        '{service: {robots: ["c"], workers: 1, worker_processes: true,}, zenoh: {listen: []},}\n'
    )
    cfg = service_config_from_dict(read_config_file(j))
    assert cfg.robots == ("c",) and cfg.workers == 1 and cfg.worker_processes and cfg.zenoh.listen == ()
    bad = tmp_path / "bad.json5"
    bad.write_text("{service: {workers: 2,,}}")
    with pytest.raises(ConfigError, match=r"bad\.json5"):
        read_config_file(bad)


def test_default_session_listens_on_loopback_only() -> None:
    conf = ServiceConfig().zenoh.to_zenoh()
    assert json.loads(conf.get_json("listen/endpoints")) == ["tcp/127.0.0.1:7447"]
    assert json.loads(conf.get_json("scouting/multicast/enabled")) is False
    client = ZenohConfig().to_zenoh()
    assert json.loads(client.get_json("listen/endpoints")) == []
    assert json.loads(client.get_json("connect/endpoints")) == ["tcp/127.0.0.1:7447"]


def test_messages_the_client_sends_match_their_schemas() -> None:
    from services.protocol import PlanRequest, TargetUpdate

    step = {"side": "left", "x": 0.2, "y": 0.1, "theta": 0.0}
    validator("plan-request").validate(PlanRequest(scene=SCENE, committed=(step,), request_id="r").to_json())
    validator("target").validate(
        TargetUpdate(
            seq=3, stamp=1.5, goal={"x": 1.0, "y": 0.0, "theta": 0.0}, scene=SCENE, obstacles=tuple(SCENE["obstacles"])
        ).to_json()
    )


# ---------------------------------------------------------------- worker processes


@pytest.fixture(scope="module")
def process_service():
    ep = free_endpoint()
    cfg = ServiceConfig(
        zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()), workers=2, worker_processes=True, log_level="WARNING"
    )
    with PlannerService(cfg) as svc:
        yield svc, ep


def test_worker_processes_serve_clients_in_separate_processes_and_keep_warm_starts(process_service) -> None:
    _, ep = process_service
    with (
        PlannerClient(ZenohConfig(connect=(ep,)), client_id="proc-a") as a,
        PlannerClient(ZenohConfig(connect=(ep,)), client_id="proc-b") as b,
    ):
        assert a.wait_ready(10.0) and b.wait_ready(10.0)
        plans: dict[str, dict] = {}
        threads = [
            threading.Thread(target=lambda c=c, k=k: plans.__setitem__(k, c.plan(SCENE, timeout=60.0)))
            for k, c in (("a", a), ("b", b))
        ]
        for t in threads:
            t.start()
        for t in threads:
            t.join(90)
        assert plans["a"]["stats"]["verified"] and plans["b"]["stats"]["verified"]
        assert {plans["a"]["service"]["worker"], plans["b"]["service"]["worker"]} == {0, 1}
        again = a.plan(scene_with_goal(SCENE["goal"]["x"] + 0.02, SCENE["goal"]["y"]), timeout=30.0)
        assert again["service"]["worker"] == plans["a"]["service"]["worker"]  # sticks to its process
        assert again["stats"]["warm"]  # whose warm start it reuses
        validate("plan-reply", again)


@pytest.fixture()
def one_worker_process():
    """A service with one worker process; yields its endpoint and the process id of the worker."""
    ep = free_endpoint()
    before = {p.pid for p in multiprocessing.active_children()}
    cfg = ServiceConfig(
        zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()), workers=1, worker_processes=True, log_level="WARNING"
    )
    with PlannerService(cfg):
        workers = {p.pid for p in multiprocessing.active_children()} - before
        assert len(workers) == 1
        yield ep, workers.pop()


def test_a_worker_process_killed_while_solving_is_answered_internal_and_restarted(one_worker_process) -> None:
    ep, victim = one_worker_process
    replies = Replies()
    session = open_session(ZenohConfig(connect=(ep,)))
    try:
        with PlannerClient(session=session, client_id="proc-victim") as c:
            assert c.wait_ready(10.0)
            # The worker's first plan builds its NLPs (seconds); the probe after it is refused
            # "busy" while the only worker holds it.
            replies.query(
                session, Keys(None).plan, "victim", plan_request(SCENE, "victim", "proc-victim"), timeout=120.0
            )
            assert probe(session, replies, "probe") == "busy", "the request is with the worker process"
            os.kill(victim, signal.SIGKILL)
            got = replies.wait("victim", 120.0)
            assert got is not None and not got[0], f"no plan from a killed worker: {got}"
            error = got[1]["error"]
            assert error["code"] == "internal" and "while solving" in error["message"], error
            assert got[1]["request_id"] == "victim"
            p = c.plan(SCENE, timeout=120.0)  # served again by the restarted process
            assert p["stats"]["verified"] and not p["stats"]["warm"], "its warm start died with it"
    finally:
        session.close()
    assert victim not in {q.pid for q in multiprocessing.active_children()}


@pytest.fixture(scope="module")
def first_hand_plan(alpha: PlannerClient) -> dict:
    """The service's first hand goal (alpha's): it builds the whole-body NLPs."""
    return alpha.plan(HAND_SCENE, timeout=120.0)


def test_hand_goal_is_planned_whole_body_by_query_and_by_stream(alpha: PlannerClient, first_hand_plan: dict) -> None:
    """A hand goal gets footsteps plus the final posture, by query and on the target stream."""
    scene, plan = HAND_SCENE, first_hand_plan
    assert plan["stats"]["verified"] and plan["posture"] and plan["hand_side"] == scene["goal"]["side"]
    assert math.dist(plan["hand"], scene["goal"]["hand"]) <= 0.005
    validate("plan-reply", plan)
    got: list[dict] = []
    sub = alpha.subscribe_plans(got.append)
    try:
        sync(alpha)
        moved = [scene["goal"]["hand"][0] + 0.02, *scene["goal"]["hand"][1:]]
        alpha.publish_target({"hand": moved, "side": scene["goal"]["side"]}, seq=9001, scene=scene)
        assert wait_for(lambda: any(u.get("seq") == 9001 for u in got), 120.0)
    finally:
        sub.undeclare()
    update = next(u for u in got if u.get("seq") == 9001)
    assert "plan" in update, update.get("error")
    assert math.dist(update["plan"]["hand"], moved) <= 0.005


def test_a_second_client_plans_its_first_hand_goal_on_the_nlps_already_built(
    first_hand_plan: dict, endpoint: str
) -> None:
    # The service's first hand goal built the whole-body NLP's block libraries, or loaded them compiled from
    # the disk cache (built 0): either way they are in the service's solver cache now.
    assert first_hand_plan["stats"]["verified"]
    with PlannerClient(ZenohConfig(connect=(endpoint,)), robot="alpha", client_id="test-second-hand") as c:
        assert c.wait_ready(10.0)
        plan = c.plan(HAND_SCENE, timeout=120.0)
    assert plan["stats"]["verified"] and not plan["stats"]["warm"]  # cold for this client ...
    assert plan["stats"]["built"] == 0, "... but no NLP was built for it"
