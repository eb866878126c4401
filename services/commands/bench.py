"""``stepopt bench table1|wholebody|cold|changes|traps``: Table I (footsteps or whole body), cold plans, changes, traps.

Rows are printed on stderr as they finish (table1), progress while the first plans are built
and compiled; stdout gets the table and a one-line summary, or the result JSON with
``--format json``. Small samples are flagged: a few cold fallbacks (each tens of times slower
than a warm replan) dominate the mean, the maximum and the speed-up of a row of 20 tests.
"""

from __future__ import annotations

import argparse
import math
from dataclasses import replace
from typing import Any

from services.commands.common import CONFIG_HELP, add_robot_option, load_robot_option, planning_configs
from services.commands.output import CommandError, Exit, add_output_options, emit, epilog, writable
from services.commands.progress import Progress

SMALL_SAMPLE = 100
"""Below this many tests per row, the summary warns that fallbacks dominate."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    pb = sub.add_parser(
        "bench",
        help="benchmarks: bench table1|wholebody|cold|changes|traps [--help]",
        description=(__doc__ or "").split("\n\n", 1)[1],
        epilog=epilog(
            Exit.INVALID,
            Exit.OUTPUT,
            extra=(
                "examples:\n  stepopt bench table1 --json table1.json        # 180 tests per row\n"
                "  stepopt bench table1 --tests 20 --compile off     # quick look, small sample\n"
                "  stepopt bench wholebody --tests 10 --walk-repeats 2"
            ),
        ),
    )
    benches = pb.add_subparsers(dest="name", metavar="BENCH", required=True, parser_class=type(pb))
    t1 = benches.add_parser(
        "table1",
        help="warm footstep replanning when the goal moves by d (the paper's Table I, 180 tests)",
        description="The paper's Table I protocol for footsteps: a scene with four holes, the goal moved by "
        "d in {0.01, 0.02, 0.05, 0.1, 0.2, 0.5} m from the previous goal, each replan warm and "
        "timed whole (parameters, solve, exact verification), beside cold-start IPOPT on the same "
        "problem. See docs/benchmarks.md.",
        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra="example:\n  stepopt bench table1 --tests 180 --json t.json"),
    )
    _common(t1)
    t1.add_argument(
        "--service",
        action="store_true",
        help="as a user meets it: another scene with four holes, through a planner service on loopback "
        "(one client id: warm), the step count chosen by the planner; times are round trips and "
        "the service's plan_ms; no IPOPT baseline",
    )
    t1.add_argument(
        "--compile",
        choices=("off", "sync"),
        default="sync",
        help="compile the NLP's step blocks to C before the timed replans (sync: once per machine, "
        "then loaded from the disk cache; off: CasADi's virtual machine, several times slower; "
        "needs gcc) (default sync)",
    )
    t1.set_defaults(func=run_table1)
    wb = benches.add_parser(
        "wholebody",
        help="warm whole-body replanning (footsteps and posture) when the hand target moves by d",
        description="Whole-body replanning: random grasps 1 to 3 m away, the target moved by d, each replan "
        "warm (the real-time SQP) and timed whole, beside cold-start IPOPT on a sample; then cold "
        "plans of a 2 m walk-and-grasp. See docs/wholebody.md.",
        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra="example:\n  stepopt bench wholebody --tests 20"),
    )
    _common(wb)
    wb.add_argument(
        "--compile",
        choices=("off", "sync"),
        default="sync",
        help="compile the NLP's step and body blocks to C before the timed replans (sync, needs gcc; "
        "cached on disk, about a minute the first time) or not (off)",
    )
    wb.add_argument(
        "--walk-repeats",
        type=int,
        default=10,
        metavar="N",
        help="cold plans of the walk-and-grasp scene after the first (default 10)",
    )
    wb.add_argument(
        "--timing-samples",
        type=int,
        default=20,
        metavar="N",
        help="warm replans per row also solved by cold-start IPOPT, the baseline (default 20)",
    )
    wb.set_defaults(func=run_wholebody)
    cold = benches.add_parser(
        "cold",
        help="cold footstep plans: every scene of models/scenes and seeded random scenes",
        description="One cold plan per scene on a prepared planner (the NLP library loaded, every capacity made): "
        "the stance-goal scenes of models/scenes and --random seeded scenes (up to 6 holes of every "
        "kind and bars, goals 0.3-4 m away in every direction, turns up to 180 deg). Reports p50, p99, "
        "max, success, verified and NLPs built, then the first plan of --fresh new processes. A scene "
        "without a plan is listed with the planner's reason (e.g. the search's proof that the goal "
        "is enclosed). See docs/benchmarks.md.",
        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra="example:\n  stepopt bench cold --random 200 --json cold.json"),
    )
    _scenes(cold)
    cold.add_argument(
        "--fresh",
        type=int,
        default=5,
        metavar="N",
        help="fresh processes timed from interpreter start to their first plan (default 5; 0: none)",
    )
    cold.set_defaults(func=run_cold)
    ch = benches.add_parser(
        "changes",
        help="mid-walk replans while obstacles appear, disappear or move by 1-30 cm",
        description="Per scene with a plan, --changes times: an obstacle moves by 1-30 cm, a circle hole appears "
        "0.3-0.8 m from a step not started, or an added one disappears; each replan keeps the first "
        "two steps committed (what perception sends while the robot walks). Reports p50, p99, max and "
        "NLPs built. See docs/benchmarks.md.",
        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra="example:\n  stepopt bench changes --random 40 --changes 20"),
    )
    _scenes(ch, random_default=40)
    tr = benches.add_parser(
        "traps",
        help="trap scenes (U walls, gaps, zigzags, enclosed goals, bars, moving goals): global fallback",
        description="Seeded trap scenes (stepopt/bench/traps.py): the lattice search alone, the planner with its "
        "global fallback, and the NLP-only planner (fallback off), one cold plan each; enclosed goals "
        "must be answered infeasible; moving goals replan warm while the goal slides behind a hole. "
        "See docs/search.md.",
        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra="example:\n  stepopt bench traps --count 100 --unreachable 20"),
    )
    tr.add_argument("--count", type=int, default=100, metavar="N", help="reachable trap scenes (default 100)")
    tr.add_argument("--unreachable", type=int, default=20, metavar="N", help="enclosed-goal scenes (default 20)")
    tr.add_argument("--moving", type=int, default=10, metavar="N", help="moving-goal scenes (default 10)")
    tr.add_argument("--seed", type=int, default=0, metavar="S", help="random seed of the scenes (default 0)")
    tr.add_argument("--no-nlp-only", action="store_true", help="skip the NLP-only planner (the slow baseline)")
    add_output_options(tr, "result")
    tr.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")
    tr.set_defaults(func=run_traps)
    ch.add_argument("--changes", type=int, default=20, metavar="N", help="changes per scene (default 20)")
    ch.set_defaults(func=run_changes)


def _scenes(p: argparse.ArgumentParser, random_default: int = 200) -> None:
    p.add_argument(
        "--random",
        type=int,
        default=random_default,
        metavar="N",
        help=f"seeded random scenes besides the repository's (default {random_default})",
    )
    p.add_argument("--seed", type=int, default=0, metavar="S", help="random seed of the scenes (default 0)")
    p.add_argument("--no-repository", action="store_true", help="only the random scenes")
    add_output_options(p, "result")
    p.add_argument("--config", metavar="PLANNER.toml", help=CONFIG_HELP)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument(
        "--tests",
        type=int,
        default=180,
        metavar="N",
        help=f"tests per row (default 180, as in the paper; below {SMALL_SAMPLE} the summary warns)",
    )
    p.add_argument("--seed", type=int, default=1, metavar="S", help="random seed of the goal moves (default 1)")
    add_output_options(p, "result")
    p.add_argument("--config", metavar="PLANNER.toml", help=CONFIG_HELP)
    add_robot_option(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")


def _check(args: argparse.Namespace) -> Progress:
    if getattr(args, "tests", 1) < 1:
        raise CommandError(Exit.INVALID, "usage", f"--tests must be >= 1, got {args.tests}", "--tests")
    if args.json:
        writable(args.json, "--json")
    return Progress(f"bench {args.name}", enabled=not args.quiet)


def fallback_counts(result: dict[str, Any]) -> list[tuple[float, int, int, int]]:
    """Per row of a table1 result: ``(d, tests, cold fallbacks, failures)``: replans that were not warm but
    succeeded (cold plans), and replans that gave no plan."""
    out = []
    for r in result["rows"]:
        n = int(r["tests"])
        ok = round(r["success_rate"] * n)
        warm = round(r["warm_rate"] * n)
        out.append((float(r["goal_modification_m"]), n, max(ok - warm, 0), n - ok))
    return out


def small_sample_warning(tests: int, fallbacks: int) -> str | None:
    """The warning of a small sample (``None`` from :data:`SMALL_SAMPLE` tests on)."""
    if tests >= SMALL_SAMPLE:
        return None
    return (
        f"warning: {tests} tests per row is a small sample: a cold fallback costs tens of warm replans, so a "
        f"few of them dominate a row's mean, max and speed-up (this run had {fallbacks}); the paper's protocol "
        "is 180 tests per row (--tests 180)"
    )


def _flag_small_sample(tests: int, fallbacks: int, text: list[str], result: dict[str, Any]) -> None:
    """Record :func:`small_sample_warning` as ``result["small_sample_warning"]`` (``None`` when the sample is
    large enough) and, when there is one, append it to the ``text`` report."""
    warning = small_sample_warning(tests, fallbacks)
    if warning:
        text.append(warning)
    result["small_sample_warning"] = warning


def _report(text: list[str], line: str, result: dict[str, Any], args: argparse.Namespace) -> int:
    """Print the ``text`` report (``--format text``), then :func:`emit` the summary ``line`` or ``result``.

    Returns:
        :attr:`Exit.OK`, the command's exit code.
    """
    if args.format == "text":
        print("\n".join(text))
    emit(line, result, args)
    return Exit.OK


def run_table1_service(args: argparse.Namespace, progress: Progress) -> int:
    """``bench table1 --service``: the protocol through a planner service in this process, on loopback."""
    import socket
    import time

    from services.client import PlannerClient, ServiceError
    from services.config import ServiceConfig
    from services.planner import PlannerService
    from services.zenoh_session import ZenohConfig
    from stepopt.bench.table1 import SCENE_OTHER, Replan, run_table1_through
    from stepopt.scene import parse_scene

    with socket.socket() as sock:
        sock.bind(("127.0.0.1", 0))
        port = sock.getsockname()[1]
    ep = f"tcp/127.0.0.1:{port}"
    cfg = ServiceConfig(zenoh=ZenohConfig(mode="peer", listen=(ep,), connect=()))
    scene = parse_scene(SCENE_OTHER)
    progress.line(f"planner service on {ep}; {args.tests} tests per row, the step count chosen by the planner")
    with PlannerService(cfg), PlannerClient(ZenohConfig(connect=(ep,)), client_id="bench-table1") as client:
        if not client.wait_ready(30.0):
            raise CommandError(Exit.UNAVAILABLE, "unavailable", "the planner service did not come up")

        def replan(sc: object) -> Replan:
            t0 = time.perf_counter()
            try:
                plan = client.plan(sc.to_json(), timeout=30.0)  # type: ignore[attr-defined]
            except ServiceError as e:
                return Replan(1e3 * (time.perf_counter() - t0), None, False, False, None, f"{e.code}: {e.message}")
            ms = 1e3 * (time.perf_counter() - t0)
            stats = plan.get("stats", {})
            return Replan(
                ms,
                plan.get("service", {}).get("plan_ms"),
                bool(stats.get("warm")),
                bool(stats.get("verified")),
                stats.get("iterations"),
            )

        with progress.phase("running", heartbeat=10.0):
            result = run_table1_through(replan, scene, tests=args.tests, seed=args.seed, progress=progress.line)
    rows = result["rows"]
    lines = [
        f"Table I through the planner service ({args.tests} tests per row, automatic step count), times [ms]:",
        f"{'d [m]':>6} {'mean':>7} {'p50':>7} {'max':>7} | {'plan mean':>9} {'plan max':>8} | succ  warm",
    ]
    for r in rows:
        pm = r["plan_ms"] or {}
        lines.append(
            f"{r['goal_modification_m']:>6} {r['mean_ms']:7.2f} {r['p50_ms']:7.2f} {r['max_ms']:7.2f} | "
            f"{pm.get('mean_ms', float('nan')):9.2f} {pm.get('max_ms', float('nan')):8.2f} | "
            f"{r['success_rate']:4.0%} {r['warm_rate']:5.0%}"
        )
    means = [r["mean_ms"] for r in rows]
    line = (
        f"table1 --service: {args.tests} tests x 6 rows, round trip mean {min(means):.2f} to {max(means):.2f} ms, "
        f"success {min(r['success_rate'] for r in rows):.0%} to {max(r['success_rate'] for r in rows):.0%}"
    )
    return _report(lines, line, result, args)


def run_table1(args: argparse.Namespace) -> int:
    from stepopt.bench.table1 import COLUMNS, format_table
    from stepopt.bench.table1 import run_table1 as bench
    from stepopt.geometry.footprint import FootSize
    from stepopt.planner import PlannerConfig

    progress = _check(args)
    if args.service:
        return run_table1_service(args, progress)
    robot = load_robot_option(args.robot_config)
    config, _ = planning_configs(args.config, None, base=PlannerConfig(compile=args.compile))
    if args.config:
        config = replace(config, compile=args.compile)
    foot = FootSize(robot.config.sole_length, robot.config.sole_width) if robot is not None else None
    state = {"header": False}

    def on_progress(line: str) -> None:
        if not state["header"]:
            state["header"] = True
            progress.line(f"first plans ready after {progress.elapsed:.1f} s; rows as they finish:")
            progress.line(COLUMNS)
        progress.line(line)

    progress.line(f"{args.tests} tests per row, 6 rows; building the first plans (NLP, compile={config.compile})")
    with progress.phase("running", heartbeat=10.0):
        result = bench(tests=args.tests, seed=args.seed, progress=on_progress, config=config, foot=foot)
    counts = fallback_counts(result)
    text = [
        format_table(result),
        "cold fallbacks / failed replans per row: " + ", ".join(f"d={d:g}: {c}/{f}" for d, _, c, f in counts),
    ]
    total = sum(c + f for _, _, c, f in counts)
    means = [r["mean_ms"] for r in result["rows"]]
    speedups = [r["speedup"] for r in result["rows"] if r["speedup"]]
    line = (
        f"table1: {args.tests} tests x 6 rows, warm replan mean {min(means):.2f} to {max(means):.2f} ms "
        f"(paper 10.7 to 33.6 ms), speed-up over cold IPOPT {min(speedups, default=math.nan):.1f} to "
        f"{max(speedups, default=math.nan):.1f}x, {total} cold fallbacks or failures"
    )
    result["fallbacks"] = [{"d": d, "tests": n, "cold": c, "failed": f} for d, n, c, f in counts]
    _flag_small_sample(args.tests, total, text, result)
    return _report(text, line, result, args)


def run_wholebody(args: argparse.Namespace) -> int:
    from stepopt.wholebody import WholeBodyConfig
    from stepopt.wholebody.bench import BenchConfig, format_table, run_wholebody_bench

    progress = _check(args)
    robot = load_robot_option(args.robot_config)
    _, wb = planning_configs(args.config, robot)
    bench_cfg = BenchConfig(
        tests=args.tests,
        seed=args.seed,
        compile=args.compile,
        timing_samples=max(args.timing_samples, 0),
        walk_repeats=max(args.walk_repeats, 0),
    )
    progress.line(f"{args.tests} base grasps, 6 distances each (compile={args.compile}); progress every 10 grasps")
    with progress.phase("running", heartbeat=10.0):
        result = run_wholebody_bench(bench_cfg, wb or WholeBodyConfig(), progress=progress.line)
    counts = [(r["d"], r["replans"], len(r["fallbacks"])) for r in result["rows"]]
    total = sum(c for _, _, c in counts)
    text = [format_table(result), "cold fallbacks per row: " + ", ".join(f"d={d:g}: {c}/{n}" for d, n, c in counts)]
    means = [r["mean_ms"] for r in result["rows"] if not math.isnan(r["mean_ms"])]
    line = (
        f"wholebody: {args.tests} grasps x 6 distances, warm replan mean "
        f"{min(means, default=math.nan):.1f} to {max(means, default=math.nan):.1f} ms, {total} cold fallbacks, "
        f"{result['infeasible_bases']} bases infeasible"
    )
    _flag_small_sample(args.tests, total, text, result)
    return _report(text, line, result, args)


def _named_scenes(args: argparse.Namespace) -> list[tuple[str, Any]]:
    from pathlib import Path

    from stepopt.bench.cold import random_scenes, repository_scenes

    if args.random < 0:
        raise CommandError(Exit.INVALID, "usage", f"--random must be >= 0, got {args.random}", "--random")
    root = Path(__file__).resolve().parents[2]
    named = [] if args.no_repository else repository_scenes(root)
    return named + [(f"random_{i:03d}", s) for i, s in enumerate(random_scenes(args.random, seed=args.seed))]


def _prepared(args: argparse.Namespace, progress: Progress) -> Any:
    from stepopt.bench.cold import prepared_planner
    from stepopt.planner import PlannerConfig

    config, _ = planning_configs(args.config, None, base=PlannerConfig(compile="sync"))
    with progress.phase("preparing the planner (the NLP library: compiled once per machine, then loaded)"):
        return prepared_planner(config)


def _fmt(ms: float | None) -> str:
    return "-" if ms is None else f"{ms:.1f}"


def run_cold(args: argparse.Namespace) -> int:
    import json
    import subprocess
    import sys
    import time

    from stepopt.bench.cold import bench_cold

    progress = _check(args)
    named = _named_scenes(args)
    planner = _prepared(args, progress)
    progress.line(f"{len(named)} scenes, one cold plan each")
    with progress.phase("planning", heartbeat=10.0):
        result = bench_cold(named, planner, progress=progress.line)
    fresh = []
    for i in range(max(args.fresh, 0)):
        t0 = time.perf_counter()
        proc = subprocess.run(
            [sys.executable, "-m", "stepopt.bench.fresh"], capture_output=True, text=True, timeout=300, check=False
        )
        wall = 1e3 * (time.perf_counter() - t0)
        try:
            row = json.loads(proc.stdout.strip().splitlines()[-1])
        except (IndexError, ValueError):
            raise CommandError(Exit.INTERNAL, "internal", f"fresh process {i} failed: {proc.stderr[-500:]}") from None
        row["process_ms"] = wall
        fresh.append(row)
        progress.line(
            f"fresh process {i + 1}: {wall:.0f} ms from start to its first plan "
            f"(imports {row['import_ms']:.0f}, load {row['load_ms']:.0f}, plan {row['plan_ms']:.0f} ms)"
        )
    result["fresh"] = fresh
    ok = result["ok"]
    text = [
        f"cold plans: {result['scenes']} scenes, success {result['success']:.1%}, "
        f"verified {result['verified']:.1%}, built {result['built']}",
        f"  all scenes:     p50 {_fmt(result['p50_ms'])}  p99 {_fmt(result['p99_ms'])}  "
        f"max {_fmt(result['max_ms'])} ms",
        f"  planned scenes: p50 {_fmt(ok['p50_ms'])}  p99 {_fmt(ok['p99_ms'])}  max {_fmt(ok['max_ms'])} ms",
    ]
    for f in result["failures"]:
        text.append(f"  no plan: {f['scene']}: {f['reason'][:160]}")
    if fresh:
        ms = sorted(r["process_ms"] for r in fresh)
        text.append(
            f"  fresh process, start to first plan: median {ms[len(ms) // 2]:.0f} ms, max {ms[-1]:.0f} ms "
            f"({len(ms)} runs)"
        )
    line = (
        f"cold: {result['scenes']} scenes, success {result['success']:.1%}, p50 {_fmt(result['p50_ms'])} ms, "
        f"p99 {_fmt(result['p99_ms'])} ms, max {_fmt(result['max_ms'])} ms, built {result['built']}"
    )
    return _report(text, line, result, args)


def run_changes(args: argparse.Namespace) -> int:
    from stepopt.bench.cold import bench_changes

    progress = _check(args)
    if args.changes < 1:
        raise CommandError(Exit.INVALID, "usage", f"--changes must be >= 1, got {args.changes}", "--changes")
    named = _named_scenes(args)
    planner = _prepared(args, progress)
    with progress.phase("replanning", heartbeat=10.0):
        result = bench_changes(named, planner, changes=args.changes, seed=args.seed, progress=progress.line)
    text = [
        f"changes: {result['replans']} replans with 2 steps committed, built {result['built']}",
        f"  p50 {_fmt(result['p50_ms'])}  p99 {_fmt(result['p99_ms'])}  max {_fmt(result['max_ms'])}  "
        f"mean {_fmt(result['mean_ms'])} ms, {len(result['failures'])} without a plan",
    ]
    line = (
        f"changes: {result['replans']} replans, p50 {_fmt(result['p50_ms'])} ms, p99 {_fmt(result['p99_ms'])} ms, "
        f"max {_fmt(result['max_ms'])} ms, built {result['built']}"
    )
    return _report(text, line, result, args)


def run_traps(args: argparse.Namespace) -> int:
    import numpy as np

    from stepopt.bench.traps import bench_planner, bench_search, trap_suite

    progress = _check(args)
    for name in ("count", "unreachable", "moving"):
        if getattr(args, name) < 0:
            raise CommandError(Exit.INVALID, "usage", f"--{name} must be >= 0", f"--{name}")
    reach = trap_suite(args.count, args.seed)
    enclosed = trap_suite(args.unreachable, args.seed, kinds=("enclosed",))
    moving = trap_suite(args.moving, args.seed, kinds=("moving_goal",))
    traps = reach + enclosed + moving
    say = None if args.quiet else progress.line
    with progress.phase("search alone", heartbeat=10.0):
        search = bench_search(traps, say)
    with progress.phase("planner (global fallback)", heartbeat=10.0):
        planner = bench_planner(traps, say)
    nlp = None
    if not args.no_nlp_only:
        with progress.phase("planner, NLP only", heartbeat=10.0):
            nlp = bench_planner(reach + enclosed, say, global_search=False)
    rows = {r["name"]: r for r in planner["rows"]}
    srows = {r["name"]: r for r in search["rows"]}
    reach_names = [t.name() for t in reach]

    def rate(rs: list[dict[str, Any]], names: list[str]) -> float:
        return sum(1 for r in rs if r["name"] in names and r["verified"]) / max(len(names), 1)

    solved = [n for n in reach_names if rows[n]["verified"] and srows[n]["verified"]]
    fewer = sum(1 for n in solved if rows[n]["steps"] <= srows[n]["steps"]) / max(len(solved), 1)
    times = np.array([rows[t.name()]["time_ms"] for t in reach + enclosed])
    unreach = [rows[t.name()] for t in enclosed]
    replans = [rp for t in moving for rp in rows[t.name()].get("replans", [])]
    result: dict[str, Any] = {
        "reachable": len(reach),
        "planner_success": rate(planner["rows"], reach_names),
        "search_success": rate(search["rows"], reach_names),
        "nlp_only_success": rate(nlp["rows"], reach_names) if nlp else None,
        "unreachable": len(enclosed),
        "unreachable_answered": sum(r["status"] == "infeasible" for r in unreach) / max(len(unreach), 1),
        "unreachable_max_ms": max((r["time_ms"] for r in unreach), default=None),
        "steps_at_most_search": fewer,
        "searched_share": sum(rows[n]["searched"] for n in reach_names) / max(len(reach_names), 1),
        "time_p50_ms": float(np.percentile(times, 50)) if times.size else None,
        "time_max_ms": float(times.max()) if times.size else None,
        "moving_replans": len(replans),
        "moving_success": sum(r["ok"] for r in replans) / max(len(replans), 1),
        "moving_max_ms": max((r["ms"] for r in replans), default=None),
        "search": search,
        "planner": planner,
        "nlp_only": nlp,
    }
    pct = lambda v: "-" if v is None else f"{v:.0%}"  # noqa: E731
    text = [
        f"traps: {len(reach)} reachable, {len(enclosed)} enclosed, {len(moving)} moving goals (seed {args.seed})",
        f"  reachable: planner {pct(result['planner_success'])} (global seed on {pct(result['searched_share'])}), "
        f"search alone {pct(result['search_success'])}, NLP only {pct(result['nlp_only_success'])}",
        f"  enclosed: answered infeasible {pct(result['unreachable_answered'])}, max "
        f"{_fmt(result['unreachable_max_ms'])} ms",
        f"  steps <= the search's on {pct(fewer)} of {len(solved)} solved by both",
        f"  cold plan time (reachable and enclosed): p50 {_fmt(result['time_p50_ms'])} ms, max "
        f"{_fmt(result['time_max_ms'])} ms",
        f"  moving goal: {len(replans)} warm replans, {pct(result['moving_success'])} verified, max "
        f"{_fmt(result['moving_max_ms'])} ms",
    ]
    for r in planner["rows"]:
        if r["reachable"] and not r["verified"]:
            text.append(f"  not solved: {r['name']}: {r['status']} {r['reason'][:120]}")
    line = (
        f"traps: planner {pct(result['planner_success'])} of {len(reach)} reachable (NLP only "
        f"{pct(result['nlp_only_success'])}), enclosed answered {pct(result['unreachable_answered'])}, "
        f"p50 {_fmt(result['time_p50_ms'])} ms, max {_fmt(result['time_max_ms'])} ms"
    )
    return _report(text, line, result, args)
