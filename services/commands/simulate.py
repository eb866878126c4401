"""``stepopt simulate SCENE.json``: walk a scene in PyBullet and summarise the run.

- default: the planner service is started as a child process listening on a free loopback
  port, and the controller + PyBullet loop (``services/controller.py``) talks to it over
  Zenoh; the child is stopped at the end, on any error and on Ctrl-C;
- ``--inprocess``: the planner is called in this process (no network).

Progress (simulated time, step k of n) goes to stderr; stdout gets a one-line summary, or the
summary JSON (:class:`stepopt.loop.summary.Summary`) with ``--format json``; ``--json FILE``
writes the JSON to a file. ``--video walk.mp4|walk.gif`` renders the walk headless from a
camera that follows the robot. ``--record walk.mcap`` records the session (the controller's
topics and every plan request and reply, on the walk's clock: :mod:`services.walk_recording`).

Perception (``services/perception.py``): with ``--perception stereo`` (the default) a scene
with a bar or a ball is seen with the robot's head cameras, in a perception service started
as a child process (in this process with ``--inprocess``); ``--perception truth`` tells the
loop the ground truth. ``--calibration auto|nominal|FILE``, ``--mount-error MM DEG``.
"""

from __future__ import annotations

import argparse
import contextlib
import json
import math
import sys
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

from services.commands.common import (
    CONFIG_HELP,
    add_robot_option,
    check_display,
    explain_infeasible,
    import_pybullet_quietly,
    load_robot_option,
    planning_configs,
    read_scene,
    stdout_to_stderr,
)
from services.commands.output import CommandError, Exit, Parser, add_output_options, emit, epilog, writable
from services.commands.progress import Progress
from stepopt.errors import InfeasibleError
from stepopt.record.errors import RecordingError

DESCRIPTION = """\
Walk a scene in PyBullet and summarise the run. By default the planner service is started as a child process \
on a free loopback port and the controller talks to it over Zenoh (the child is stopped at the end, on any error \
and on Ctrl-C); --inprocess plans in this process. Progress (simulated time, step k of n) goes to stderr; stdout \
gets a one-line summary, or the summary JSON with --format json."""

EXAMPLES = """examples:
  stepopt simulate models/scenes/sim_holes.json
  stepopt simulate models/scenes/sim_bar_moved.json --script models/scenes/sim_bar_moved.events.json \\
      --video walk.gif --video-speed 2
  stepopt simulate scene.json --robot-config kid.robot.toml --inprocess --format json
  stepopt simulate models/scenes/sim_bar_moved.json --script models/scenes/sim_bar_moved.events.json \\
      --record walk.mcap && stepopt report walk.mcap -o report/"""


def build_parser() -> argparse.ArgumentParser:
    p = Parser(
        prog="stepopt simulate",
        description=DESCRIPTION,
        epilog=epilog(
            Exit.INFEASIBLE,
            Exit.INVALID,
            Exit.UNAVAILABLE,
            Exit.OUTPUT,
            Exit.NO_DISPLAY,
            Exit.SIMULATION,
            extra="0 means the run completed: the summary's 'fell' says how it went.\n\n" + EXAMPLES,
        ),
    )
    p.add_argument("scene", metavar="SCENE.json", help="scene, format v1 (docs/scene.md)")
    p.add_argument("--script", metavar="EVENTS.json", help="scripted scene changes over time (docs/simulation.md)")
    add_output_options(p, "summary")
    run = p.add_argument_group("the run")
    run.add_argument("--inprocess", action="store_true", help="plan in this process instead of the Zenoh service")
    run.add_argument(
        "--max-time", type=float, default=None, metavar="S", help="stop after S simulated seconds (default 120)"
    )
    run.add_argument(
        "--timeout",
        type=float,
        default=30.0,
        metavar="S",
        help="wait at most S seconds for the planner service and each plan (default 30)",
    )
    run.add_argument("--config", metavar="PLANNER.toml", help=CONFIG_HELP)
    add_robot_option(run)
    run.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    from services.perception import add_perception_arguments

    add_perception_arguments(
        p.add_argument_group("perception", "the bar and the ball seen with the head cameras (docs/perception.md)")
    )
    view = p.add_argument_group("watching it")
    view.add_argument(
        "--gui",
        action="store_true",
        help="PyBullet GUI window (needs a display; exit 5 without one, before anything starts)",
    )
    view.add_argument(
        "--video",
        metavar="FILE",
        help="render the walk headless to FILE: .mp4 or .avi (OpenCV), .gif (Pillow); a camera follows the robot",
    )
    view.add_argument("--video-fps", type=float, default=12.0, metavar="N", help="video frames per second (12)")
    view.add_argument(
        "--video-speed",
        type=float,
        default=1.0,
        metavar="X",
        help="playback speed: 2 plays the walk twice as fast (fewer frames, smaller file)",
    )
    view.add_argument("--video-size", default="320x240", metavar="WxH", help="video frame size in pixels (320x240)")
    from services.recording import add_record_option

    add_record_option(
        view, "robot state, tf, CoM/ZMP, obstacles, landed steps, plan requests and replies, log; on the walk's clock"
    )
    from services.recording import add_live_options

    add_live_options(view)
    view.add_argument(
        "--record-rate",
        type=float,
        metavar="HZ",
        default=None,
        help="with --record: robot state messages per simulated second (default 100; 200: every "
        "control cycle); /tf at a quarter of it",
    )
    view.add_argument(
        "--record-cameras",
        type=float,
        metavar="HZ",
        default=None,
        help="with --record: also the head cameras, the tracked windows and the bar or ball perception "
        "sees, HZ frames per simulated second (rendered in this process: 40-90 ms a frame); with "
        "--perception stereo the loop's own estimates are recorded without it",
    )
    return p


def summary_line(scene_path: str, s: dict[str, Any], max_time: float = math.inf) -> str:
    """One line a person reads: how the walk went, its figures, and how long it took."""
    name = Path(scene_path).name
    mm = lambda v: "n/a" if v is None else f"{1e3 * v:.1f} mm"  # noqa: E731
    cut = s["sim_time_s"] >= max_time - 1e-6 and s["steps_executed"] < (s.get("steps_planned") or 0)
    head = (
        f"{name}: FELL at {s.get('fall_time_s') or 0:.1f} s ({s.get('fall_reason')})"
        if s["fell"]
        else f"{name}: stopped at --max-time {max_time:g} s after"
        if cut
        else f"{name}: walked"
    )
    steps = f"{s['steps_executed']}/{s.get('steps_planned') or s['steps_executed']}"
    parts = [
        f"{head} {steps} steps in {s['sim_time_s']:.1f} s simulated (wall {s['wall_time_s']:.1f} s, "
        f"{s['real_time_factor']:.2f}x real time)",
        f"landing error max {mm(s['landing_error_max_m'])}",
    ]
    if s.get("zmp_in_support_ratio") is not None:
        parts.append(f"ZMP in support {100 * s['zmp_in_support_ratio']:.1f} %")
    if s.get("grasp_error_m") is not None:
        parts.append(f"grasp error {mm(s['grasp_error_m'])}")
    elif s.get("goal_error_m") is not None:
        parts.append(f"goal error {mm(s['goal_error_m'])}")
    parts.append(f"{s.get('plans_received', 0)} plans, {s.get('plan_changes_applied', 0)} changes applied")
    return ", ".join(parts)


def progress_callback(progress: Progress, max_time: float) -> Callable[[Any, Any], None]:
    """An ``on_cycle`` callback printing ``t 3.2 s, step 4 of 12, ...`` (throttled by :class:`Progress`)."""
    state = {"first": True, "cycles": 0}
    t0 = time.monotonic()

    def on_cycle(sim: Any, observation: Any) -> None:
        state["cycles"] += 1
        if state["first"]:
            state["first"] = False
            progress.line(f"first plan after {time.monotonic() - t0:.1f} s; walking")
        if state["cycles"] % 20:
            return
        loop = sim.loop
        n = len(loop.current_plan.footsteps) if loop.current_plan is not None else 0
        k = min(int(getattr(loop.sample, "step_index", 0)) + 1, n) if n else 0
        rec = loop.recorder
        fell = ", FELL" if rec.fell else ""
        progress.status(
            f"t {sim.t:5.1f} s (max {max_time:g}), step {k} of {n}, {rec.plans_received} plans, "
            f"{rec.plan_changes_applied} changes{fell}; wall {progress.elapsed:.0f} s"
        )

    return on_cycle


def chain(*callbacks: Callable[[Any, Any], None] | None) -> Callable[[Any, Any], None] | None:
    """One ``on_cycle`` callback calling each of ``callbacks`` (``None`` ones skipped)."""
    cbs = [c for c in callbacks if c is not None]
    if not cbs:
        return None

    def on_cycle(sim: Any, observation: Any) -> None:
        for c in cbs:
            c(sim, observation)

    return on_cycle


def make_video(args: argparse.Namespace, scene: Any) -> Any:
    """The :class:`~stepopt.sim.video.WalkVideo` of ``--video`` (or ``None``); exit 2/4 on a bad option or path."""
    if not args.video:
        return None
    from stepopt.sim.video import SUFFIXES, VideoError, VideoParams, WalkVideo

    path = writable(args.video, "--video")
    if path.suffix.lower() not in SUFFIXES:
        raise CommandError(Exit.INVALID, "usage", f"--video {path}: use a .mp4, .avi or .gif file", "--video")
    try:
        w, h = (int(v) for v in args.video_size.lower().split("x"))
        params = VideoParams(width=w, height=h, fps=args.video_fps, speed=args.video_speed)
    except ValueError:
        raise CommandError(
            Exit.INVALID, "usage", f"--video-size {args.video_size!r}: give WxH, e.g. 320x240", "--video-size"
        ) from None
    except VideoError as exc:
        raise CommandError(Exit.INVALID, "usage", str(exc), "--video") from None
    mid = 0.5 * (scene.left[:2] + scene.right[:2])
    goal = getattr(scene.goal, "pose", None)
    target = goal[:2] if goal is not None else scene.goal.point[:2]
    heading = (
        math.atan2(target[1] - mid[1], target[0] - mid[0])
        if math.dist(target, mid) > 1e-3
        else float(0.5 * (scene.left[2] + scene.right[2]))
    )
    try:
        return WalkVideo(path, heading, params)
    except VideoError as exc:
        raise CommandError(Exit.OUTPUT, "output", str(exc), "--video") from None


def make_recording(args: argparse.Namespace, scene: Any, robot: Any) -> Any:
    """The :class:`~services.walk_recording.SimulateRecording` of ``--record`` (or ``None``); exit 4 on a bad path.

    With ``--live`` its live view is started here, last (exit 2 without foxglove-sdk, 4 when the port is taken).
    """
    from services.recording import open_live

    if not args.record:
        for option in ("record_cameras", "record_rate"):
            if getattr(args, option) is not None:
                name = "--" + option.replace("_", "-")
                raise CommandError(Exit.INVALID, "usage", f"{name} needs --record FILE.mcap", name)
        open_live(args)  # --live without --record: its usage error
        return None
    from services.recording import record_path, robot_name, session_config
    from services.walk_recording import SimulateRecording
    from stepopt.config import read_toml
    from stepopt.planner import PlannerConfig
    from stepopt.record.errors import RecordingError

    try:
        path = record_path(str(writable(args.record, "--record")))
    except RecordingError as exc:
        raise CommandError(Exit.OUTPUT, "output", str(exc), "--record") from None
    assert path is not None
    table = read_toml(args.config) if args.config else {}
    wholebody = table.pop("wholebody", {})
    events = json.loads(Path(args.script).read_text(encoding="utf-8")) if args.script else []
    config = session_config(
        table,
        wholebody,
        str(Path(args.robot_config).resolve()) if args.robot_config else None,
        resolved=PlannerConfig.from_dict(table, "config"),
        scene=scene.to_json(),
        events=events,
        simulate={
            "scene_file": str(args.scene),
            "script": args.script,
            "inprocess": bool(args.inprocess),
            "max_time": args.max_time,
        },
    )
    from stepopt.robot import RobotConfig, default_config_path

    urdf = robot.config.urdf_path if robot is not None else RobotConfig.from_toml(default_config_path()).urdf_path
    for option in ("record_cameras", "record_rate"):
        value = getattr(args, option)
        if value is not None and not (math.isfinite(value) and value > 0):
            name = "--" + option.replace("_", "-")
            raise CommandError(Exit.INVALID, "usage", f"{name} {value}: give a rate > 0 [Hz]", name)
    from stepopt.record.simulation import WalkRecordingParams

    params = WalkRecordingParams()
    if args.record_rate is not None:
        params = WalkRecordingParams(state_period=1.0 / args.record_rate, tf_period=4.0 / args.record_rate)
    live = open_live(args)  # last: nothing after it can fail before the recording owns it
    return SimulateRecording(
        path, config, robot_name(robot), params, urdf=Path(urdf), cameras=args.record_cameras, live=live
    )


def _run_inprocess(
    args: argparse.Namespace,
    config: Any,
    scene: Any,
    robot: Any,
    planning: tuple[Any, Any],
    on_cycle: Any,
    recording: Any = None,
) -> dict[str, Any]:
    from services.perception import perception_for
    from stepopt.loop import InProcessPlanner
    from stepopt.loop.events import load_events
    from stepopt.planning import GoalPlanner
    from stepopt.sim.runner import Simulation

    events = load_events(args.script, scene) if args.script else ()
    goal_planner = GoalPlanner(planning[0], wholebody=planning[1])
    planner = InProcessPlanner(planner=goal_planner if recording is None else recording.planner(goal_planner))
    with perception_for(args, scene, config, child=False) as (cfg, _):
        sim = Simulation(
            scene, planner, events, cfg, robot=robot, gui=args.gui, on_cycle=on_cycle, plan_timeout=args.timeout
        )
        return sim.run().to_json()


def _run_with_service(
    args: argparse.Namespace,
    config: Any,
    scene: Any,
    robot: Any,
    progress: Progress,
    on_cycle: Any,
    recording: Any = None,
) -> dict[str, Any]:
    from services.controller import run
    from services.launch import ChildService
    from services.perception import perception_for
    from services.zenoh_session import ZenohConfig
    from stepopt.loop.events import load_events

    if args.script:
        load_events(args.script, scene)  # fail on bad events before starting anything
    child_args = ["--log-level", "WARNING"]
    if args.robot_config:
        child_args += ["--robot-config", str(Path(args.robot_config).resolve())]
    if args.config:
        child_args += ["--planner-config", str(Path(args.config).resolve())]
    if recording is not None:
        child_args += recording.child_args()
    with contextlib.ExitStack() as stack:
        from stepopt.sim.perception_link import perceives

        seeing = args.perception == "stereo" and perceives(scene)
        with (
            progress.phase("perception: calibrating and starting the perception service")
            if seeing
            else contextlib.nullcontext()
        ):
            cfg, endpoints = stack.enter_context(perception_for(args, scene, config, child=True))
        with progress.phase("starting the planner service"):
            planner = stack.enter_context(ChildService("planner", "planner", child_args, ready_timeout=args.timeout))
        progress.line(
            f"planner service pid {planner.proc.pid if planner.proc else '?'} on {planner.endpoint}; "
            "waiting for the first plan"
        )
        return run(
            args.scene,
            args.script,
            cfg,
            ZenohConfig(connect=(planner.endpoint, *endpoints)),
            timeout=args.timeout,
            gui=args.gui,
            robot_model=robot,
            scene=scene,
            on_cycle=on_cycle,
        )


def simulate(args: argparse.Namespace) -> int:
    """The command, from parsed options; returns the exit code (failures raise)."""
    if args.gui:
        check_display()  # before anything is started: no child to leave behind
    import_pybullet_quietly()
    from stepopt.sim.runner import SimConfig

    progress = Progress("simulate", enabled=not args.quiet)
    robot = load_robot_option(args.robot_config)
    planning = planning_configs(args.config, robot)
    scene = read_scene(args.scene, robot)
    if args.json:
        writable(args.json, "--json")
    config = SimConfig() if args.max_time is None else SimConfig(max_time=args.max_time)
    video = make_video(args, scene)
    recording = make_recording(args, scene, robot)
    if recording is not None and recording.live is not None:
        progress.line(
            f"live view on {recording.live.url} (foxglove.sdk.v1): Foxglove -> Open connection -> "
            "Foxglove WebSocket; layout docs/foxglove_layout.json"
        )
    try:
        with recording if recording is not None else contextlib.nullcontext():
            on_cycle = chain(
                progress_callback(progress, config.max_time),
                video,
                recording.on_cycle if recording is not None else None,
            )
            try:
                if args.gui:
                    with stdout_to_stderr():  # PyBullet's GUI prints on stdout
                        summary = _dispatch(args, config, scene, robot, planning, progress, on_cycle, recording)
                else:
                    summary = _dispatch(args, config, scene, robot, planning, progress, on_cycle, recording)
            except InfeasibleError as exc:
                raise InfeasibleError(explain_infeasible(exc.reason, scene)) from None
            finally:
                progress.close()
                if video is not None:
                    video.close()
    except RecordingError as exc:
        raise CommandError(Exit.OUTPUT, "output", str(exc), "--record") from None
    if video is not None:
        progress.line(
            f"video {args.video}: {video.writer.frames} frames at {video.params.fps:g} fps, "
            f"{video.params.speed:g}x speed (rendering took {video.render_s:.1f} s)"
        )
    if recording is not None:
        summary["recording"] = recording_summary(recording, summary)
        r = summary["recording"]
        progress.line(
            f"session {args.record}: {r['messages']} messages, {r['bytes'] / 1e6:.1f} MB, recording cost "
            f"{r['cost_per_cycle_us']:.0f} us per control cycle; open it in Foxglove or Lichtblick with "
            "docs/foxglove_layout.json, or: stepopt report " + str(args.record) + " -o DIR"
        )
    emit(summary_line(args.scene, summary, config.max_time), summary, args)
    return Exit.OK


def recording_summary(recording: Any, summary: dict[str, Any]) -> dict[str, Any]:
    """The summary's ``recording`` entry: the file, what it holds, what recording cost the control loop."""
    stats = recording.recorder.stats
    cycles = max(recording.walk.cycles, 1)
    return {
        "file": str(recording.path),
        "messages": sum(stats.written.values()),
        "dropped": sum(stats.dropped.values()),
        "bytes": recording.path.stat().st_size,
        "merged_from_planner": recording.merged,
        "cost_s": recording.cost_s,
        "cost_per_cycle_us": 1e6 * recording.walk.seconds / cycles,
        "cost_fraction_of_wall": recording.cost_s / summary["wall_time_s"] if summary.get("wall_time_s") else None,
    }


def _dispatch(
    args: argparse.Namespace,
    config: Any,
    scene: Any,
    robot: Any,
    planning: tuple[Any, Any],
    progress: Progress,
    on_cycle: Any,
    recording: Any = None,
) -> dict[str, Any]:
    if args.inprocess:
        progress.line("planning in this process; waiting for the first plan")
        return _run_inprocess(args, config, scene, robot, planning, on_cycle, recording)
    return _run_with_service(args, config, scene, robot, progress, on_cycle, recording)


def simulate_main(argv: list[str] | None = None) -> int:
    """Entry point of ``stepopt simulate``; returns the exit code."""
    from services.commands.output import guarded

    return guarded(lambda: simulate(build_parser().parse_args(argv)))


if __name__ == "__main__":
    sys.exit(simulate_main())
