"""What recording costs: per recorded plan on the producer thread, writer throughput, file size per minute.

Reported (median, p99, max, count), never asserted as absolute limits; what is asserted is
that nothing was dropped and that every message arrived. Run alone for a table::

    PYTHONPATH=. nice -n 10 python tests/benchmarks/test_record_costs.py
"""

from __future__ import annotations

import os
import threading
import time
from pathlib import Path
from tempfile import TemporaryDirectory

import numpy as np
import pinocchio as pin
import pytest

from services.recording import PlannerRecording, plan_reply_message, plan_request_message, protocol_schemas
from stepopt.planner import FootstepPlanner
from stepopt.planner.plan import Plan
from stepopt.record import topics as T
from stepopt.record.convert.robot import frame_transforms, link_frames
from stepopt.record.convert.state import Sole, robot_state_message
from stepopt.record.session import SessionInfo
from stepopt.record.writer import Recorder, RecorderParams
from stepopt.robot import load_robot
from stepopt.scene import Scene, load_scene
from stepopt.walking import generate_walk

ROOT = Path(__file__).resolve().parents[2]
PLANS = 2000
STATE_HZ = 200
TF_HZ = 50


def _summary(samples_us: list[float]) -> dict[str, float]:
    a = np.asarray(samples_us)
    return {
        "median_us": float(np.median(a)),
        "p99_us": float(np.percentile(a, 99)),
        "max_us": float(a.max()),
        "count": len(a),
    }


def _plan() -> tuple[Plan, Scene]:
    scene = load_scene(ROOT / "models" / "scenes" / "sim_bar_moved.json")
    return FootstepPlanner().plan(scene), scene


def plan_cost(directory: Path, n: int = PLANS, pace: float = 0.0) -> dict[str, float]:
    """Producer-side time of recording one plan: request + reply + stats + footsteps SceneUpdate, built and queued
    (:meth:`services.recording.PlannerRecording.call`, as the planner service records each query).

    ``pace`` [s] between plans (0: back to back, the writer thread competing for the GIL all along; the
    planner service answers a few plans per second).
    """
    plan, scene = _plan()
    committed = list(plan.footsteps[:4])
    samples = []
    idle = threading.Event()  # never set: its wait is the pacing
    with Recorder(directory / "plans.mcap", SessionInfo.create("hrp2like"), references=protocol_schemas()) as rec:
        recording = PlannerRecording(rec)
        for i in range(n):
            rid = f"r{i}"
            t0 = time.perf_counter()
            t = rec.now()
            recording.call(plan_request_message(scene, committed, rid), plan_reply_message(plan, rid, 1.0), t, t, 1.0)
            samples.append((time.perf_counter() - t0) * 1e6)
            if pace:
                idle.wait(pace)
    assert not rec.stats.dropped and rec.stats.written[T.PLAN_REPLY.name] == n
    return {**_summary(samples), "steps": len(plan.footsteps)}


def _states(seconds: float) -> list[dict]:
    """Robot state messages of a real walk (pattern generator) plus sensor-like noise, at STATE_HZ."""
    robot = load_robot()
    scene = load_scene(ROOT / "models" / "scenes" / "sim_bar_moved.json")
    plan = FootstepPlanner().plan(scene)
    walk = generate_walk(scene.to_json()["start"], [f.to_json() for f in plan.footsteps])
    rng = np.random.default_rng(3)
    n = int(seconds * STATE_HZ)
    out = []
    for i in range(n):
        k = i % len(walk.t)
        q = robot.q0.copy()
        q[7:] += rng.normal(0.0, 0.002, len(robot.joint_names))
        q[:2] += walk.com[k, :2]
        sole = Sole(float(walk.left[k, 0]), float(walk.left[k, 1]), 0.0, float(walk.left[k, 3]), True, 280.0)
        out.append(
            robot_state_message(
                i * 5_000_000,
                i / STATE_HZ,
                q,
                robot.joint_names,
                walk.com[k] + rng.normal(0, 0.002, 3),
                walk.com[k],
                walk.zmp_ref[k] + rng.normal(0, 0.005, 2),
                walk.zmp_ref[k],
                sole,
                sole,
                [(0.1, 0.1), (-0.1, 0.1), (-0.1, -0.1), (0.1, -0.1)],
                True,
            )
        )
    return out


def state_file(directory: Path, seconds: float = 60.0, pace: float = 0.0) -> dict[str, float]:
    """Producer cost per control cycle and file size of ``seconds`` of robot state at 200 Hz, with and without tf.

    ``pace`` [s] of idle time after each cycle (0: flat out; 0.004: a 200 Hz loop with 1 ms of work).
    """
    states = _states(seconds)
    idle = threading.Event()
    robot = load_robot()
    data = robot.model.createData()
    frames = link_frames(robot.model)
    out: dict[str, float] = {}
    for label, with_tf in (("state", False), ("state+tf", True)):
        path = directory / f"{label}.mcap"
        samples = []
        t_start = time.perf_counter()
        with Recorder(path, SessionInfo.create("hrp2like"), RecorderParams()) as rec:
            for msg in states:
                t0 = time.perf_counter()
                t = msg["timestamp"]["sec"] * 1_000_000_000 + msg["timestamp"]["nsec"]
                rec.log(T.ROBOT_STATE, msg, t)
                if with_tf and rec.due(T.TF, t):
                    q = np.array(
                        [msg["base"]["position"][k] for k in "xyz"]
                        + [msg["base"]["orientation"][k] for k in "xyzw"]
                        + msg["joint_positions"]
                    )
                    pin.framesForwardKinematics(robot.model, data, q)
                    rec.log(T.TF, frame_transforms(t, robot.model, data, frames), t)
                samples.append((time.perf_counter() - t0) * 1e6)
                if pace:
                    idle.wait(pace)
        wall = time.perf_counter() - t_start
        stats = rec.stats
        assert not stats.dropped
        size = os.path.getsize(path)
        out[f"{label}_cycle_median_us"] = float(np.median(samples))
        out[f"{label}_cycle_p99_us"] = float(np.percentile(samples, 99))
        out[f"{label}_MB_per_min"] = size / 1e6 * 60.0 / seconds
        out[f"{label}_payload_MB_per_min"] = stats.payload_bytes / 1e6 * 60.0 / seconds
        out[f"{label}_msgs"] = float(sum(stats.written.values()))
        out[f"{label}_wall_s"] = wall
    return out


def writer_throughput(directory: Path, n: int = 20_000) -> dict[str, float]:
    """Messages per second the writer thread writes when producers outrun it (robot state messages)."""
    states = _states(n / STATE_HZ)
    t0 = time.perf_counter()
    with Recorder(directory / "throughput.mcap", SessionInfo.create("hrp2like")) as rec:
        for i, msg in enumerate(states):
            rec.log(T.ROBOT_STATE, msg, i)
        queued = time.perf_counter() - t0
    wall = time.perf_counter() - t0
    stats = rec.stats
    assert stats.written[T.ROBOT_STATE.name] == n
    return {
        "msgs_per_s": n / wall,
        "MB_per_s": stats.payload_bytes / 1e6 / wall,
        "producer_s": queued,
        "wall_s": wall,
        "queue_high_water_MB": stats.queue_high_water / 1e6,
    }


def test_cost_per_recorded_plan(tmp_path: Path, benchmark) -> None:
    result = benchmark.pedantic(lambda: plan_cost(tmp_path, 500), rounds=1, iterations=1)
    benchmark.extra_info.update(result)


@pytest.mark.slow
def test_state_file_size_and_writer_throughput(tmp_path: Path, benchmark) -> None:
    result = benchmark.pedantic(
        lambda: {**state_file(tmp_path, 20.0), **writer_throughput(tmp_path, 8000)}, rounds=1, iterations=1
    )
    benchmark.extra_info.update(result)


if __name__ == "__main__":
    with open("/proc/loadavg") as f:
        load = f.read().split()[:3]
    with TemporaryDirectory() as d:
        print(f"load average {' '.join(load)}")
        for pace in (0.0, 0.01):
            print(f"per recorded plan, {pace * 1e3:g} ms between plans:", plan_cost(Path(d), PLANS, pace))
        print("robot state, 60 s at 200 Hz, flat out:", state_file(Path(d)))
        print("robot state, 20 s at 200 Hz, 4 ms idle per cycle:", state_file(Path(d), 20.0, 0.004))
        print("writer thread:", writer_throughput(Path(d)))
        print(f"load average {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
