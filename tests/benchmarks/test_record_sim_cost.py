"""What recording costs a simulated walk: its real-time factor with and without ``--record``, and per plan.

The same walk (``sim_bar_moved`` with its moved bar, in process, PyBullet DIRECT) runs
alternately with and without :class:`services.walk_recording.SimulateRecording`; the
real-time factor (simulated time / wall time of the walk, the first plan excluded) of each
run is reported, their medians and the loss ``1 - rtf_recorded / rtf_plain``, with the
recording's own time on the control loop's thread (:attr:`WalkRecording.seconds`) and per
recorded plan (:attr:`PlannerRecording.seconds`). Reported, never asserted as limits (the
machine is shared: compare runs of one invocation only). Run alone for a table::

    PYTHONPATH=. nice -n 10 python tests/benchmarks/test_record_sim_cost.py [RUNS] [MAX_TIME] [--full]
"""

from __future__ import annotations

import statistics
import sys
import time
from pathlib import Path
from tempfile import TemporaryDirectory
from typing import Any

import pytest

ROOT = Path(__file__).resolve().parents[2]
SCENE = ROOT / "models" / "scenes" / "sim_bar_moved.json"
EVENTS = ROOT / "models" / "scenes" / "sim_bar_moved.events.json"


def walk_once(record: Path | None, max_time: float, full_rate: bool = False) -> dict[str, Any]:
    """One walk; with ``record`` a session file, the recording's figures too (``full_rate``: robot state every
    control cycle and /tf at 50 Hz instead of the defaults, 100 Hz and 25 Hz)."""
    from services.commands.common import import_pybullet_quietly

    import_pybullet_quietly()
    from services.recording import session_config
    from services.walk_recording import SimulateRecording
    from stepopt.loop import InProcessPlanner
    from stepopt.loop.events import load_events
    from stepopt.planning import GoalPlanner
    from stepopt.scene import load_scene
    from stepopt.sim.runner import SimConfig, Simulation

    scene = load_scene(SCENE)
    events = load_events(EVENTS, scene)
    config = SimConfig(max_time=max_time)
    planner = GoalPlanner()
    if record is None:
        cpu = time.process_time()
        summary = Simulation(scene, InProcessPlanner(planner=planner), events, config).run()
        cpu = time.process_time() - cpu
        return {
            "rtf": summary.real_time_factor,
            "wall_s": summary.wall_time_s,
            "sim_s": summary.sim_time_s,
            "cpu_s": cpu,
        }
    from stepopt.record.simulation import WalkRecordingParams

    params = WalkRecordingParams(state_period=0.0, tf_period=0.02) if full_rate else WalkRecordingParams()
    with SimulateRecording(record, session_config(scene=scene.to_json()), params=params) as rec:
        sim = Simulation(scene, InProcessPlanner(planner=rec.planner(planner)), events, config, on_cycle=rec.on_cycle)
        cpu = time.process_time()
        summary = sim.run()
        cpu = time.process_time() - cpu
    assert rec.walk is not None and rec._planner is not None
    stats = rec.recorder.stats  # type: ignore[union-attr]
    return {
        "rtf": summary.real_time_factor,
        "wall_s": summary.wall_time_s,
        "sim_s": summary.sim_time_s,
        "cpu_s": cpu,
        "loop_s": rec.walk.seconds,
        "loop_cpu_s": rec.walk.cpu_seconds,
        "cycles": rec.walk.cycles,
        "plans": rec._planner.calls,
        "plan_ms": 1e3 * rec._planner.seconds / max(rec._planner.calls, 1),
        "messages": sum(stats.written.values()),
        "dropped": sum(stats.dropped.values()),
        "writer_cpu_s": stats.writer_cpu_s,
        "MB": record.stat().st_size / 1e6,
    }


def compare(runs: int, max_time: float, full_rate: bool = False) -> dict[str, Any]:
    """``runs`` walks of each kind, alternating; medians and the loss of real-time factor."""
    plain: list[dict[str, Any]] = []
    recorded: list[dict[str, Any]] = []
    with TemporaryDirectory() as d:
        for i in range(runs):
            plain.append(walk_once(None, max_time))
            recorded.append(walk_once(Path(d) / f"walk{i}.mcap", max_time, full_rate))
    rtf_plain = statistics.median(r["rtf"] for r in plain)
    rtf_rec = statistics.median(r["rtf"] for r in recorded)
    return {
        "runs": runs,
        "full_rate": full_rate,
        "sim_s": plain[0]["sim_s"],
        "rtf_plain": [round(r["rtf"], 3) for r in plain],
        "rtf_recorded": [round(r["rtf"], 3) for r in recorded],
        "rtf_plain_median": rtf_plain,
        "rtf_recorded_median": rtf_rec,
        "rtf_loss": 1.0 - rtf_rec / rtf_plain,
        "cpu_s_plain": [round(r["cpu_s"], 2) for r in plain],
        "cpu_s_recorded": [round(r["cpu_s"], 2) for r in recorded],
        "cpu_loss": 1.0
        - statistics.median(r["cpu_s"] for r in plain) / statistics.median(r["cpu_s"] for r in recorded),
        "loop_share_median": statistics.median(r["loop_s"] / r["wall_s"] for r in recorded),
        "loop_us_per_cycle_median": statistics.median(1e6 * r["loop_s"] / r["cycles"] for r in recorded),
        "writer_cpu_share_median": statistics.median(r["writer_cpu_s"] / r["wall_s"] for r in recorded),
        "recording_cpu_share_median": statistics.median(
            (r["loop_cpu_s"] + r["writer_cpu_s"]) / p["cpu_s"] for r, p in zip(recorded, plain, strict=True)
        ),
        "loop_cpu_us_per_cycle_median": statistics.median(1e6 * r["loop_cpu_s"] / r["cycles"] for r in recorded),
        "plan_ms": [round(r["plan_ms"], 3) for r in recorded],
        "plans": recorded[0]["plans"],
        "messages": recorded[0]["messages"],
        "dropped": sum(r["dropped"] for r in recorded),
        "MB": recorded[0]["MB"],
    }


@pytest.mark.slow
@pytest.mark.sim
def test_recording_cost_on_a_simulated_walk(benchmark) -> None:
    result = benchmark.pedantic(lambda: compare(2, 8.0), rounds=1, iterations=1)
    assert result["dropped"] == 0
    benchmark.extra_info.update(result)


if __name__ == "__main__":
    runs = int(sys.argv[1]) if len(sys.argv) > 1 else 3
    max_time = float(sys.argv[2]) if len(sys.argv) > 2 else 120.0
    print(f"load average {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
    t0 = time.perf_counter()
    print("default rates:", compare(runs, max_time))
    print(f"load average {' '.join(Path('/proc/loadavg').read_text().split()[:3])}")
    if "--full" in sys.argv:
        print("full rate:", compare(runs, max_time, full_rate=True))
    print(f"load average {' '.join(Path('/proc/loadavg').read_text().split()[:3])}, {time.perf_counter() - t0:.0f} s")
