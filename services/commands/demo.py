"""``stepopt demo``: the main job on the embedded loopback default: plan, serve, walk.

1. plan the example scene in this process, replan warm, draw the plan;
2. start the planner service in this process (Zenoh peer on a free loopback port, no
   scouting) and query it: a warm replan and a hand goal (whole body);
3. walk a scene whose goal moves while walking, in PyBullet (DIRECT), the controller
   asking that service for plans (skip with ``--no-walk``).

Everything is recorded to ``out/demo.mcap`` (``--record FILE``, ``--no-record``): the plans
of all three parts, and the walk. Each part prints one line on stdout; progress goes to stderr.
"""

from __future__ import annotations

import argparse
import json
import time
from pathlib import Path
from typing import Any

from services.commands.common import import_pybullet_quietly, repo_file
from services.commands.output import CommandError, Exit, epilog, writable, write_json
from services.commands.progress import Progress

IMAGE_SUFFIXES = (".png", ".svg", ".pdf")


def add_parser(sub: argparse._SubParsersAction) -> None:
    pd = sub.add_parser(
        "demo",
        help="plan the example scene (picture), query the planner service on loopback, walk in PyBullet",
        description=(__doc__ or "").split("\n\n", 1)[1],
        epilog=epilog(Exit.INFEASIBLE, Exit.INVALID, Exit.UNAVAILABLE, Exit.OUTPUT, Exit.SIMULATION),
    )
    pd.add_argument(
        "--scene", default=None, metavar="SCENE.json", help="scene of part 1 (default models/scenes/example.json)"
    )
    pd.add_argument(
        "--out",
        default="out",
        metavar="DIR|FILE.png",
        help="where the plan picture goes: a folder (created; the picture is DIR/demo_plan.png) or a "
        ".png/.svg/.pdf file (default out/)",
    )
    pd.add_argument("--no-service", action="store_true", help="only plan in this process (no Zenoh, no walk)")
    pd.add_argument("--no-walk", action="store_true", help="skip the PyBullet walk")
    pd.add_argument("--json", metavar="FILE", help="also write the figures of every part as JSON to FILE")
    pd.add_argument(
        "--record",
        metavar="FILE.mcap",
        default=None,
        help="the session file (default DIR/demo.mcap next to the picture): every plan request and "
        "reply, and the walk; open it in Foxglove or Lichtblick with docs/foxglove_layout.json",
    )
    pd.add_argument("--no-record", action="store_true", help="record nothing")
    pd.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    pd.set_defaults(func=run)


def picture_path(out: str) -> Path:
    """The picture of ``--out``: the file itself when it has an image suffix, else ``DIR/demo_plan.png``
    (the folder is created).

    Raises:
        CommandError: exit 4 when the folder cannot be created or written.
    """
    p = Path(out)
    if p.suffix.lower() in IMAGE_SUFFIXES:
        folder, path = p.parent, p
    else:
        folder, path = p, p / "demo_plan.png"
    try:
        folder.mkdir(parents=True, exist_ok=True)
    except OSError as exc:
        raise CommandError(
            Exit.OUTPUT, "output", f"cannot create the folder {folder}: {exc.strerror}", "--out"
        ) from None
    return writable(path, "--out")


def run(args: argparse.Namespace) -> int:
    """The three parts (see the module docstring); each prints its line; the session is recorded."""
    out = picture_path(args.out)
    if args.json:
        writable(args.json, "--json")
    if args.no_record:
        return _run(args, out, None)
    from services.recording import open_recording, record_path, session_config
    from stepopt.record.errors import RecordingError

    target = args.record or str(out.parent / "demo.mcap")
    try:
        path = record_path(str(writable(target, "--record")))
        assert path is not None
        with open_recording(path, "demo", session_config(demo={"scene": args.scene, "walk": not args.no_walk})) as rec:
            code = _run(args, out, rec)
    except RecordingError as exc:
        raise CommandError(Exit.OUTPUT, "output", str(exc), "--record") from None
    n = sum(rec.stats.written.values())
    print(
        f"session    {path}: {n} messages, {path.stat().st_size / 1e6:.1f} MB. Open it in Foxglove or Lichtblick "
        "(Open local file), then Layouts > Import docs/foxglove_layout.json; or: stepopt report "
        f"{path} -o {path.parent / 'report'}; stepopt replay {path}",
        flush=True,
    )
    return code


def _run(args: argparse.Namespace, out: Path, rec: Any) -> int:
    from stepopt.planner import FootstepPlanner
    from stepopt.plot import plot_plan
    from stepopt.scene import load_scene

    progress = Progress("demo", enabled=not args.quiet)
    scene_path = Path(args.scene) if args.scene else repo_file("models/scenes/example.json")
    scene = load_scene(scene_path)
    footsteps = FootstepPlanner()
    planner: Any = footsteps
    if rec is not None:
        from services.recording import PlannerRecording, RecordingPlanner

        planner = RecordingPlanner(footsteps, PlannerRecording(rec, "demo"), client_id="demo")
    with progress.phase("planning the example scene (cold: path, step count, solve, verification)"):
        plan = planner.plan(scene)
    s = plan.stats
    report: dict[str, Any] = {"scene": str(scene_path), "plan": plan.to_json()}
    print(f"scene      {scene_path}")
    print(f"footsteps  {len(plan.footsteps)} (first: {plan.footsteps[0].side})")
    print(f"goal error {plan.goal_error_xy * 1000:.1f} mm, {plan.goal_error_theta:.4f} rad")
    print(
        f"clearance  feet {plan.min_feet_distance * 1000:.1f} mm, obstacles {plan.min_obstacle_distance * 1000:.1f} mm"
    )
    print(
        f"cold plan  {s.total_ms:.0f} ms ({s.solves} solves, last {s.solver} {s.iterations} it, verified={s.verified})"
    )
    g = scene.goal.pose  # type: ignore[union-attr]
    moved = scene.with_goal(type(scene.goal)(g[0] + 0.05, g[1] - 0.05, g[2]))  # type: ignore[call-arg]
    warm = planner.plan(moved)
    report["warm_replan"] = warm.to_json()["stats"]
    print(
        f"warm replan after a 7 cm goal move: {warm.stats.total_ms:.2f} ms "
        f"({warm.stats.solver}, {warm.stats.iterations} it, warm={warm.stats.warm}, verified={warm.stats.verified})",
        flush=True,
    )
    try:
        plot_plan(scene, list(plan.footsteps), out, margins=footsteps.config.margins)
    except OSError as exc:
        raise CommandError(Exit.OUTPUT, "output", f"cannot write {out}: {exc.strerror}", "--out") from None
    print(f"plot       {out}", flush=True)
    report["plot"] = str(out)
    if not args.no_service:
        report.update(_demo_service(scene_path, walk=not args.no_walk, progress=progress, rec=rec))
    if args.json:
        write_json(args.json, report)
    return Exit.OK


def _demo_service(scene_path: Path, walk: bool, progress: Progress, rec: Any = None) -> dict[str, Any]:
    """Parts 2 and 3 of the demo: the planner service on loopback, queried, then walked with (recorded to ``rec``)."""
    import_pybullet_quietly()  # before services.controller imports it
    from services.client import PlannerClient
    from services.commands.simulate import progress_callback
    from services.config import ServiceConfig
    from services.controller import run as walk_with_service
    from services.launch import free_endpoint
    from services.planner import PlannerService
    from services.zenoh_session import ZenohConfig

    report: dict[str, Any] = {}
    endpoint = free_endpoint()
    service_cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(endpoint,), connect=()), log_level="WARNING")
    recording = None
    if rec is not None:
        from services.recording import PlannerRecording

        recording = PlannerRecording(rec, "service")
    with PlannerService(service_cfg, recording), PlannerClient(ZenohConfig(connect=(endpoint,))) as client:
        if not client.wait_ready(10.0):
            raise CommandError(Exit.UNAVAILABLE, "unavailable", f"planner service on {endpoint} not ready")
        scene = json.loads(scene_path.read_text())
        with progress.phase(f"planner service on {endpoint}: first (cold) query"):
            client.plan(scene, timeout=60.0)
        scene["goal"]["x"] += 0.05
        t0 = time.perf_counter()
        p = client.plan(scene, timeout=10.0)
        rt = 1e3 * (time.perf_counter() - t0)
        print(
            f"service    {endpoint}: warm replan by query {rt:.2f} ms round trip "
            f"(planning {p['service']['plan_ms']:.2f} ms, warm={p['stats']['warm']})",
            flush=True,
        )
        report["service"] = {
            "endpoint": endpoint,
            "round_trip_ms": rt,
            "plan_ms": p["service"]["plan_ms"],
            "warm": p["stats"]["warm"],
        }
        grasp_path = repo_file("models/scenes/grasp_table_front.json")
        t0 = time.perf_counter()
        with progress.phase(f"hand goal {grasp_path.name}: footsteps and posture (whole body)"):
            g = client.plan(json.loads(grasp_path.read_text()), timeout=120.0)
        err = sum((a - b) ** 2 for a, b in zip(g["hand"], g["target"], strict=True)) ** 0.5
        ms = 1e3 * (time.perf_counter() - t0)
        print(
            f"hand goal  {grasp_path.name}: {len(g['footsteps'])} steps and a posture of {len(g['posture'])} "
            f"joints in {ms:.0f} ms, hand {1e3 * err:.2f} mm from the ball, verified={g['stats']['verified']}",
            flush=True,
        )
        report["hand_goal"] = {
            "scene": grasp_path.name,
            "steps": len(g["footsteps"]),
            "ms": ms,
            "hand_error_m": err,
            "verified": g["stats"]["verified"],
        }
        if not walk:
            return report
        from stepopt.sim.runner import SimConfig

        walk_scene = repo_file("models/scenes/sim_goal_moving.json")
        events = repo_file("models/scenes/sim_goal_moving.events.json")
        config = SimConfig()
        progress.line(f"walking {walk_scene.name} in PyBullet (about 15 s)")
        on_cycle = progress_callback(progress, config.max_time)
        if rec is not None:
            from services.commands.simulate import chain
            from stepopt.record.simulation import WalkRecording

            on_cycle = chain(on_cycle, WalkRecording(rec, lambda t: rec.now()))  # type: ignore[assignment]
        try:
            summary = walk_with_service(
                str(walk_scene), str(events), config, ZenohConfig(connect=(endpoint,)), timeout=30.0, on_cycle=on_cycle
            )
        finally:
            progress.close()
        print(
            f"walk       {walk_scene.name} (goal moved at 3 s and 5.5 s), PyBullet DIRECT, plans over Zenoh: "
            f"fell={summary['fell']}, {summary['steps_executed']} steps, "
            f"landing error max {1e3 * summary['landing_error_max_m']:.1f} mm, "
            f"ZMP in support {100 * summary['zmp_in_support_ratio']:.1f} %, "
            f"{summary['plan_changes_applied']} plan changes, real-time factor {summary['real_time_factor']:.2f}",
            flush=True,
        )
        report["walk"] = summary
    return report


__all__ = ["picture_path", "run"]
