"""The controller and the planner service record in two processes' files on one clock: the controller's topics
(``services.walk_recording.controller_recording``, the ``on_cycle`` of ``services.controller.run``) and the planner's
queries (``PlannerService(recording=...)``) line up in time, and each file passes the check."""

from __future__ import annotations

from pathlib import Path

import pytest

from services.commands.common import import_pybullet_quietly
from services.config import ServiceConfig
from services.launch import free_endpoint
from services.planner import PlannerService
from services.recording import service_recording
from services.walk_recording import controller_recording
from services.zenoh_session import ZenohConfig
from stepopt.record import topics as T
from stepopt.record.check import check_session
from stepopt.record.reader import open_session
from stepopt.scene import load_scene

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "models" / "scenes" / "sim_goal_moving.json"
EVENTS = ROOT / "models" / "scenes" / "sim_goal_moving.events.json"

pytestmark = [pytest.mark.sim, pytest.mark.service]


def test_controller_and_planner_sessions_share_the_wall_clock(tmp_path: Path) -> None:
    import_pybullet_quietly()
    from services.controller import run
    from stepopt.sim.runner import SimConfig

    endpoint = free_endpoint()
    cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(endpoint,), connect=()), log_level="WARNING")
    planner_file, controller_file = tmp_path / "planner.mcap", tmp_path / "controller.mcap"
    with (
        service_recording(planner_file, cfg) as recording,
        PlannerService(cfg, recording),
        controller_recording(controller_file, load_scene(SCENE)) as on_cycle,
    ):
        summary = run(
            str(SCENE),
            str(EVENTS),
            SimConfig(max_time=6.0),
            ZenohConfig(connect=(endpoint,)),
            timeout=30.0,
            on_cycle=on_cycle,
        )
    assert summary["plans_received"] >= 2
    for path in (planner_file, controller_file):
        report = check_session(path)
        assert report.ok, str(report)
    planner, controller = open_session(planner_file), open_session(controller_file)
    assert (planner.session["role"], controller.session["role"]) == ("planner", "controller")
    assert T.PLAN_REQUEST.name not in controller.topics and T.ROBOT_STATE.name not in planner.topics
    state = [m.log_time for m in controller.messages(T.ROBOT_STATE.name)]
    replies = [m.log_time for m in planner.messages(T.PLAN_REPLY.name)]
    assert len(replies) >= 2
    # the replans after the goal moved (3 s and 5.5 s of the walk) were answered while the robot walked
    assert all(state[0] < t < state[-1] for t in replies[1:])
    assert abs((state[-1] - state[0]) * 1e-9 - summary["wall_time_s"]) < 0.5
