"""The ``stepopt`` command line.

``stepopt plan SCENE.json [--plot FILE.png] [--config PLANNER.toml]``
    prints the plan JSON on stdout, exit 0; invalid scene: exit 2 with a JSON error
    on stderr naming the field; infeasible: exit 1 with the reason.
``stepopt bench table1 [--json FILE] [--tests 180]``
    the paper's Table I protocol.
``stepopt demo``
    plans the example scene, prints a summary and writes ``out/demo_plan.png``.
``stepopt serve planner|router|controller``, ``stepopt query``, ``stepopt simulate``
    the processes (see ``services/``).
"""

from __future__ import annotations

import argparse
import json
import sys
from pathlib import Path

from stepopt.errors import InfeasibleError, SceneError, StepoptError


def _error(obj: dict, code: int) -> int:
    print(json.dumps(obj), file=sys.stderr)
    return code


def _load_config(path: str | None):
    from stepopt.planner import PlannerConfig

    if path is None:
        return PlannerConfig()
    try:
        return PlannerConfig.from_toml(path)
    except OSError as exc:
        raise SceneError("config", f"cannot read {path}: {exc.strerror}") from None
    except (TypeError, ValueError) as exc:
        if isinstance(exc, SceneError):
            raise
        raise SceneError("config", str(exc)) from None


def cmd_plan(args: argparse.Namespace) -> int:
    """Plan one scene file: footsteps for a stance goal, the whole body for a hand goal (as the service does)."""
    from stepopt.planning import GoalPlanner
    from stepopt.scene import load_scene

    try:
        scene = load_scene(args.scene)
        plan = GoalPlanner(_load_config(args.config)).plan(scene)
    except SceneError as exc:
        return _error(exc.to_json(), 2)
    except InfeasibleError as exc:
        return _error(exc.to_json(), 1)
    if args.plot:
        from stepopt.plot import plot_plan

        plot_plan(scene, list(plan.footsteps), args.plot)
    print(json.dumps(plan.to_json(), indent=None if args.compact else 2))
    return 0


def cmd_demo(args: argparse.Namespace) -> int:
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
    import socket
    import time

    from services.config import ServiceConfig
    from services.controller import run
    from services.planner import PlannerService
    from stepopt.client import PlannerClient
    from stepopt.sim.runner import SimConfig
    from stepopt.zenoh_session import ZenohConfig

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        endpoint = f"tcp/127.0.0.1:{sock.getsockname()[1]}"
    service_cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(endpoint,), connect=()), log_level="WARNING")
    with PlannerService(service_cfg), PlannerClient(ZenohConfig(connect=(endpoint,))) as client:
        if not client.wait_ready(10.0):
            return _error({"error": {"code": "unavailable", "message": f"planner service on {endpoint} not ready"}}, 3)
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
        summary = run(str(walk_scene), str(events), SimConfig(), ZenohConfig(connect=(endpoint,)), timeout=30.0)
        print(f"walk       {walk_scene.name} (goal moved at 3 s and 5.5 s), PyBullet DIRECT, plans over Zenoh: "
              f"fell={summary['fell']}, {summary['steps_executed']} steps, "
              f"landing error max {1e3 * summary['landing_error_max_m']:.1f} mm, "
              f"ZMP in support {100 * summary['zmp_in_support_ratio']:.1f} %, "
              f"{summary['plan_changes_applied']} plan changes, real-time factor {summary['real_time_factor']:.2f}")
    return 0


def _repo_file(rel: str) -> Path:
    import stepopt

    return Path(stepopt.__file__).resolve().parents[1] / rel


def cmd_bench(args: argparse.Namespace) -> int:
    if args.name == "wholebody":
        from stepopt.wholebody.bench import BenchConfig, format_table, run_wholebody_bench

        if args.tests < 1:
            return _error({"error": {"code": "usage", "message": "--tests must be >= 1"}}, 2)
        progress = None if args.quiet else (lambda s: print(s, file=sys.stderr, flush=True))
        result = run_wholebody_bench(BenchConfig(tests=args.tests, seed=args.seed), progress=progress)
        print(format_table(result))
        if args.json:
            with open(args.json, "w") as f:
                json.dump(result, f, indent=2, default=float)
        return 0
    from stepopt.bench.table1 import main as table1_main

    return table1_main(args)


def _delegate(module: str, func: str, argv: list[str]) -> int:
    import importlib

    try:
        mod = importlib.import_module(module)
    except ModuleNotFoundError as exc:
        return _error({"error": {"code": "unavailable", "message": f"{module} is not available: {exc}"}}, 2)
    return int(getattr(mod, func)(argv) or 0)


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stepopt", description=__doc__.split("\n\n")[0])
    sub = p.add_subparsers(dest="command", required=True)
    pp = sub.add_parser("plan", help="plan a scene file; the plan JSON goes to stdout")
    pp.add_argument("scene")
    pp.add_argument("--plot", metavar="FILE.png", help="draw footprints, obstacles and goal")
    pp.add_argument("--config", metavar="PLANNER.toml", help="planner parameters (see docs/scene.md)")
    pp.add_argument("--compact", action="store_true", help="one-line JSON")
    pp.set_defaults(func=cmd_plan)
    pd = sub.add_parser("demo", help="plan the example scene (PNG), query the planner service on loopback, walk in PyBullet")
    pd.add_argument("--scene", default=None)
    pd.add_argument("--out", default="out/demo_plan.png")
    pd.add_argument("--no-service", action="store_true", help="only plan in this process (no Zenoh, no walk)")
    pd.add_argument("--no-walk", action="store_true", help="skip the PyBullet walk")
    pd.set_defaults(func=cmd_demo)
    pb = sub.add_parser("bench", help="benchmarks")
    pb.add_argument("name", choices=["table1", "wholebody"])
    pb.add_argument("--json", metavar="FILE")
    pb.add_argument("--tests", type=int, default=180)
    pb.add_argument("--seed", type=int, default=1)
    pb.add_argument("--quiet", action="store_true")
    pb.set_defaults(func=cmd_bench)
    for name, text in (("serve", "run a process: serve planner|router|controller [--help]"),
                       ("query", "ask the planner service for a plan: query SCENE.json [--help]"),
                       ("simulate", "walk a scene in PyBullet: simulate SCENE.json [--help]")):
        sub.add_parser(name, help=text, add_help=False)
    return p


DELEGATED = {
    "serve": None,
    "query": ("stepopt.client", "query_main"),
    "simulate": ("stepopt.simulate", "simulate_main"),
}


def main(argv: list[str] | None = None) -> int:
    argv = list(sys.argv[1:] if argv is None else argv)
    if argv and argv[0] == "serve":
        if len(argv) < 2 or argv[1] not in ("planner", "router", "controller"):
            return _error({"error": {"code": "usage", "message": "stepopt serve planner|router|controller"}}, 2)
        return _delegate(f"services.{argv[1]}", "main", argv[2:])
    if argv and argv[0] in DELEGATED and DELEGATED[argv[0]]:
        mod, func = DELEGATED[argv[0]]  # type: ignore[misc]
        return _delegate(mod, func, argv[1:])
    args = build_parser().parse_args(argv)
    try:
        return int(args.func(args))
    except StepoptError as exc:
        return _error({"error": {"code": "error", "message": str(exc)}}, 1)
    except KeyboardInterrupt:
        return 130


if __name__ == "__main__":
    sys.exit(main())
