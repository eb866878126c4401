"""``stepopt bench table1|wholebody``: the paper's Table I protocol, footsteps or whole body.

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
from services.commands.progress import LogToProgress, Progress

SMALL_SAMPLE = 100
"""Below this many tests per row, the summary warns that fallbacks dominate."""


def add_parser(sub: argparse._SubParsersAction) -> None:
    pb = sub.add_parser("bench", help="benchmarks: bench table1|wholebody [--help]",
                        description=(__doc__ or "").split("\n\n", 1)[1],
                        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra=(
                            "examples:\n  stepopt bench table1 --json table1.json        # 180 tests per row\n"
                            "  stepopt bench table1 --tests 20 --compile off     # quick look, small sample\n"
                            "  stepopt bench wholebody --tests 10 --walk-repeats 2")))
    benches = pb.add_subparsers(dest="name", metavar="BENCH", required=True, parser_class=type(pb))
    t1 = benches.add_parser(
        "table1", help="warm footstep replanning when the goal moves by d (the paper's Table I, 180 tests)",
        description="The paper's Table I protocol for footsteps: a scene with four holes, the goal moved by "
                    "d in {0.01, 0.02, 0.05, 0.1, 0.2, 0.5} m from the previous goal, each replan warm and "
                    "timed whole (parameters, solve, exact verification), beside cold-start IPOPT on the same "
                    "problem. See docs/benchmarks.md.",
        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra="example:\n  stepopt bench table1 --tests 180 --json t.json"))
    _common(t1)
    t1.add_argument("--compile", choices=("off", "sync", "background"), default="background",
                    help="compile the SQP's derivatives to C (background: the uncompiled solver serves until the "
                         "C library is built; off: never; needs gcc) (default background)")
    t1.set_defaults(func=run_table1)
    wb = benches.add_parser(
        "wholebody", help="warm whole-body replanning (footsteps and posture) when the hand target moves by d",
        description="Whole-body replanning: random grasps 1 to 3 m away, the target moved by d, each replan "
                    "warm (the real-time SQP) and timed whole, beside cold-start IPOPT on a sample; then cold "
                    "plans of a 2 m walk-and-grasp. See docs/wholebody.md.",
        epilog=epilog(Exit.INVALID, Exit.OUTPUT, extra="example:\n  stepopt bench wholebody --tests 20"))
    _common(wb)
    wb.add_argument("--compile", choices=("off", "sync"), default="sync",
                    help="compile the NLP's step and body blocks to C before the timed replans (sync, needs gcc; "
                         "cached on disk, about a minute the first time) or not (off)")
    wb.add_argument("--walk-repeats", type=int, default=10, metavar="N",
                    help="cold plans of the walk-and-grasp scene after the first (default 10)")
    wb.add_argument("--timing-samples", type=int, default=20, metavar="N",
                    help="warm replans per row also solved by cold-start IPOPT, the baseline (default 20)")
    wb.set_defaults(func=run_wholebody)


def _common(p: argparse.ArgumentParser) -> None:
    p.add_argument("--tests", type=int, default=180, metavar="N",
                   help=f"tests per row (default 180, as in the paper; below {SMALL_SAMPLE} the summary warns)")
    p.add_argument("--seed", type=int, default=1, metavar="S", help="random seed of the goal moves (default 1)")
    add_output_options(p, "result")
    p.add_argument("--config", metavar="PLANNER.toml", help=CONFIG_HELP)
    add_robot_option(p)
    p.add_argument("-q", "--quiet", action="store_true", help="no progress on stderr")


def _check(args: argparse.Namespace) -> Progress:
    if args.tests < 1:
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
    return (f"warning: {tests} tests per row is a small sample: a cold fallback costs tens of warm replans, so a "
            f"few of them dominate a row's mean, max and speed-up (this run had {fallbacks}); the paper's protocol "
            "is 180 tests per row (--tests 180)")


def run_table1(args: argparse.Namespace) -> int:
    from stepopt.bench.table1 import COLUMNS, format_table
    from stepopt.bench.table1 import run_table1 as bench
    from stepopt.geometry.footprint import FootSize
    from stepopt.planner import PlannerConfig

    progress = _check(args)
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
    with LogToProgress(progress, "").attached("stepopt.planner.compiled"), progress.phase("running", heartbeat=10.0):
        result = bench(tests=args.tests, seed=args.seed, progress=on_progress, config=config, foot=foot)
    counts = fallback_counts(result)
    text = [format_table(result), "cold fallbacks / failed replans per row: " + ", ".join(
        f"d={d:g}: {c}/{f}" for d, _, c, f in counts)]
    total = sum(c + f for _, _, c, f in counts)
    warning = small_sample_warning(args.tests, total)
    if warning:
        text.append(warning)
    means = [r["mean_ms"] for r in result["rows"]]
    speedups = [r["speedup"] for r in result["rows"] if r["speedup"]]
    line = (f"table1: {args.tests} tests x 6 rows, warm replan mean {min(means):.2f} to {max(means):.2f} ms "
            f"(paper 10.7 to 33.6 ms), speed-up over cold IPOPT {min(speedups, default=math.nan):.1f} to "
            f"{max(speedups, default=math.nan):.1f}x, {total} cold fallbacks or failures")
    result["fallbacks"] = [{"d": d, "tests": n, "cold": c, "failed": f} for d, n, c, f in counts]
    result["small_sample_warning"] = warning
    if args.format == "text":
        print("\n".join(text))
    emit(line, result, args)
    return Exit.OK


def run_wholebody(args: argparse.Namespace) -> int:
    from stepopt.wholebody import WholeBodyConfig
    from stepopt.wholebody.bench import BenchConfig, format_table, run_wholebody_bench

    progress = _check(args)
    robot = load_robot_option(args.robot_config)
    _, wb = planning_configs(args.config, robot)
    bench_cfg = BenchConfig(tests=args.tests, seed=args.seed, compile=args.compile,
                            timing_samples=max(args.timing_samples, 0), walk_repeats=max(args.walk_repeats, 0))
    progress.line(f"{args.tests} base grasps, 6 distances each (compile={args.compile}); progress every 10 grasps")
    with LogToProgress(progress, "").attached("stepopt.planner.compiled"), progress.phase("running", heartbeat=10.0):
        result = run_wholebody_bench(bench_cfg, wb or WholeBodyConfig(), progress=progress.line)
    counts = [(r["d"], r["replans"], len(r["fallbacks"])) for r in result["rows"]]
    total = sum(c for _, _, c in counts)
    text = [format_table(result), "cold fallbacks per row: " + ", ".join(f"d={d:g}: {c}/{n}" for d, n, c in counts)]
    warning = small_sample_warning(args.tests, total)
    if warning:
        text.append(warning)
    means = [r["mean_ms"] for r in result["rows"] if not math.isnan(r["mean_ms"])]
    line = (f"wholebody: {args.tests} grasps x 6 distances, warm replan mean "
            f"{min(means, default=math.nan):.1f} to {max(means, default=math.nan):.1f} ms, {total} cold fallbacks, "
            f"{result['infeasible_bases']} bases infeasible")
    result["small_sample_warning"] = warning
    if args.format == "text":
        print("\n".join(text))
    emit(line, result, args)
    return Exit.OK
