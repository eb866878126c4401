"""Re-record the sessions of ``tests/sessions/`` (the regression sessions replayed in CI).

Each is a real simulated walk (in process, PyBullet DIRECT) recorded as ``stepopt simulate
--inprocess --record`` records it, with the controller's topics thinned (robot state at 10 Hz,
no ``/tf``, CoM/ZMP drawings at 2 Hz) so that a file stays well under 1 MB; the plan requests
and replies are complete. ``tests/test_record_sessions.py`` replays them against the current
build: after a deliberate change of the planner's output, re-record them and commit::

    PYTHONPATH=. nice -n 10 python tests/sessions/record.py [NAME ...]
"""

from __future__ import annotations

import json
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
HERE = Path(__file__).resolve().parent
SCENES = ROOT / "models" / "scenes"
SESSIONS = {
    "bar_moved": ("sim_bar_moved.json", "sim_bar_moved.events.json"),
    "goal_moving": ("sim_goal_moving.json", "sim_goal_moving.events.json"),
    "grasp_table": ("sim_grasp_table.json", "sim_grasp_table.events.json"),
}
"""Session name -> scene and events files of models/scenes."""


def record(name: str, directory: Path = HERE) -> Path:
    """Walk the session's scene and record it to ``directory/<name>.mcap``; returns the path."""
    from services.commands.common import import_pybullet_quietly

    import_pybullet_quietly()
    from services.recording import robot_name, session_config
    from services.walk_recording import SimulateRecording
    from stepopt.loop import InProcessPlanner
    from stepopt.loop.events import load_events
    from stepopt.planner import PlannerConfig
    from stepopt.planning import GoalPlanner
    from stepopt.record.simulation import WalkRecordingParams
    from stepopt.robot import load_robot
    from stepopt.scene import load_scene
    from stepopt.sim.runner import Simulation

    scene_file, events_file = SESSIONS[name]
    scene = load_scene(SCENES / scene_file)
    events = load_events(SCENES / events_file, scene)
    robot = load_robot()
    path = directory / f"{name}.mcap"
    config = session_config(
        resolved=PlannerConfig(),
        scene=scene.to_json(),
        events=json.loads((SCENES / events_file).read_text()),
        simulate={
            "scene_file": f"models/scenes/{scene_file}",
            "inprocess": True,
            "script": f"models/scenes/{events_file}",
        },
    )
    params = WalkRecordingParams(state_period=0.1, tf_period=0.0, com_zmp_period=0.5, planned_period=5.0)
    with SimulateRecording(path, config, robot_name(robot), params) as rec:
        sim = Simulation(
            scene, InProcessPlanner(planner=rec.planner(GoalPlanner())), events, robot=robot, on_cycle=rec.on_cycle
        )
        summary = sim.run()
    print(
        f"{path.relative_to(ROOT)}: {path.stat().st_size / 1e3:.0f} kB, {summary.sim_time_s:.1f} s walked, "
        f"fell={summary.fell}, {summary.plans_received} plans"
    )
    return path


if __name__ == "__main__":
    for n in sys.argv[1:] or list(SESSIONS):
        record(n)
