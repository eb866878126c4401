"""``stepopt demo``: the main job on the embedded loopback default: plan, serve, walk."""

from __future__ import annotations

import argparse
import json
from pathlib import Path

from services.commands.output import error


def add_parser(sub: argparse._SubParsersAction) -> None:
    pd = sub.add_parser("demo", help="plan the example scene (PNG), query the planner service on loopback, "
                                     "walk in PyBullet")
    pd.add_argument("--scene", default=None)
    pd.add_argument("--out", default="out/demo_plan.png")
    pd.add_argument("--no-service", action="store_true", help="only plan in this process (no Zenoh, no walk)")
    pd.add_argument("--no-walk", action="store_true", help="skip the PyBullet walk")
    pd.set_defaults(func=run)


def run(args: argparse.Namespace) -> int:
    """The main job, on the embedded loopback default: plan, serve, walk.

    1. plan the example scene in this process, replan warm, write a PNG;
    2. start the planner service in this process (Zenoh peer on a free loopback port,
       no scouting) and query it: a warm replan and a hand goal (whole body);
    3. walk a scene whose goal moves while walking, in PyBullet (DIRECT), the
       controller asking that service for plans (skip with ``--no-walk``).
    """
    from stepopt.planner import FootstepPlanner
    from stepopt.plot import plot_plan
    from stepopt.scene import load_scene

    scene_path = Path(args.scene) if args.scene else _repo_file("models/scenes/example.json")
    scene = load_scene(scene_path)
    planner = FootstepPlanner()
    plan = planner.plan(scene)
    out = Path(args.out)
    out.parent.mkdir(parents=True, exist_ok=True)
    plot_plan(scene, list(plan.footsteps), out)
    s = plan.stats
    print(f"scene      {scene_path}")
    print(f"footsteps  {len(plan.footsteps)} (first: {plan.footsteps[0].side})")
    print(f"goal error {plan.goal_error_xy * 1000:.1f} mm, {plan.goal_error_theta:.4f} rad")
    print(f"clearance  feet {plan.min_feet_distance * 1000:.1f} mm, obstacles {plan.min_obstacle_distance * 1000:.1f} mm")
    print(f"cold plan  {s.total_ms:.0f} ms ({s.solves} solves, last {s.solver} {s.iterations} it, verified={s.verified})")
    g = scene.goal.pose  # type: ignore[union-attr]
    moved = scene.with_goal(type(scene.goal)(g[0] + 0.05, g[1] - 0.05, g[2]))  # type: ignore[call-arg]
    warm = planner.plan(moved)
    print(f"warm replan after a 7 cm goal move: {warm.stats.total_ms:.2f} ms "
          f"({warm.stats.solver}, {warm.stats.iterations} it, warm={warm.stats.warm}, verified={warm.stats.verified})")
    print(f"plot       {out}")
    if args.no_service:
        return 0
    return _demo_service(scene_path, walk=not args.no_walk)


def _demo_service(scene_path: Path, walk: bool) -> int:
    """Parts 2 and 3 of the demo: the planner service on loopback, queried, then walked with."""
    import time

    from services.client import PlannerClient
    from services.config import ServiceConfig
    from services.controller import run as walk_with_service
    from services.launch import free_endpoint
    from services.planner import PlannerService
    from services.zenoh_session import ZenohConfig
    from stepopt.sim.runner import SimConfig

    endpoint = free_endpoint()
    service_cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(endpoint,), connect=()), log_level="WARNING")
    with PlannerService(service_cfg), PlannerClient(ZenohConfig(connect=(endpoint,))) as client:
        if not client.wait_ready(10.0):
            return error({"error": {"code": "unavailable", "message": f"planner service on {endpoint} not ready"}}, 3)
        scene = json.loads(scene_path.read_text())
        client.plan(scene, timeout=60.0)
        scene["goal"]["x"] += 0.05
        t0 = time.perf_counter()
        p = client.plan(scene, timeout=10.0)
        print(f"service    {endpoint}: warm replan by query {1e3 * (time.perf_counter() - t0):.2f} ms round trip "
              f"(planning {p['service']['plan_ms']:.2f} ms, warm={p['stats']['warm']})")
        grasp_path = _repo_file("models/scenes/grasp_table_front.json")
        t0 = time.perf_counter()
        g = client.plan(json.loads(grasp_path.read_text()), timeout=120.0)
        err = sum((a - b) ** 2 for a, b in zip(g["hand"], g["target"], strict=True)) ** 0.5
        print(f"hand goal  {grasp_path.name}: {len(g['footsteps'])} steps and a posture of {len(g['posture'])} joints "
              f"in {1e3 * (time.perf_counter() - t0):.0f} ms, hand {1e3 * err:.2f} mm from the ball, "
              f"verified={g['stats']['verified']}")
        if not walk:
            return 0
        walk_scene = _repo_file("models/scenes/sim_goal_moving.json")
        events = _repo_file("models/scenes/sim_goal_moving.events.json")
        summary = walk_with_service(str(walk_scene), str(events), SimConfig(), ZenohConfig(connect=(endpoint,)), timeout=30.0)
        print(f"walk       {walk_scene.name} (goal moved at 3 s and 5.5 s), PyBullet DIRECT, plans over Zenoh: "
              f"fell={summary['fell']}, {summary['steps_executed']} steps, "
              f"landing error max {1e3 * summary['landing_error_max_m']:.1f} mm, "
              f"ZMP in support {100 * summary['zmp_in_support_ratio']:.1f} %, "
              f"{summary['plan_changes_applied']} plan changes, real-time factor {summary['real_time_factor']:.2f}")
    return 0


def _repo_file(rel: str) -> Path:
    import stepopt

    return Path(stepopt.__file__).resolve().parents[1] / rel
