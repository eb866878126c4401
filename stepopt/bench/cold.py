"""Cold plans and mid-walk changes: the benchmarks of a prebuilt planner.

- :func:`random_scenes`: a seeded set of scenes: start stance at the origin, goals 0.3–4 m
  away in every direction (behind included), turned up to 180°, up to 6 obstacles of every
  kind (circle and polygon holes, boxes, bars), none on the start soles or the goal stance.
- :func:`bench_cold`: one cold plan per scene (the planner reset before each) on a
  prepared planner: time, success, verified, NLPs built. A scene without a plan is reported
  with the planner's reason (goal enclosed, blocked, …).
- :func:`bench_changes`: mid-walk replans with the first two steps committed while
  obstacles near the path appear, disappear or move by 1–30 cm (what perception sends).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.bench.machine import machine_note
from stepopt.errors import InfeasibleError, PlanningTimeout, SceneError
from stepopt.geometry.exact import footprint_polygons
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import CircleHole, Obstacle
from stepopt.planner import FootstepPlanner, PlannerConfig
from stepopt.scene import Scene, StanceGoal, load_scene, parse_scene

START = {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}}


@dataclass(frozen=True)
class RandomSceneParams:
    """Ranges of the random scenes.

    Attributes:
        goal_distance: Goal distance from the start stance [m].
        max_obstacles: At most this many obstacles.
        clearance: Obstacles keep this far from the start soles and the goal stance's soles [m].
        region: Obstacles lie in the box around start and goal grown by this [m].
    """

    goal_distance: tuple[float, float] = (0.3, 4.0)
    max_obstacles: int = 6
    clearance: float = 0.15
    region: float = 0.6


def _random_obstacle(rng: np.random.Generator, lo: np.ndarray, hi: np.ndarray) -> dict[str, Any]:
    c = rng.uniform(lo, hi)
    kind = rng.choice(["circle_hole", "polygon_hole", "box", "bar"])
    if kind == "circle_hole":
        return {"type": "circle_hole", "x": float(c[0]), "y": float(c[1]), "radius": float(rng.uniform(0.05, 0.3))}
    if kind == "polygon_hole":
        m = int(rng.integers(3, 9))
        ang = np.sort(rng.uniform(0, 2 * math.pi, m))
        r = rng.uniform(0.1, 0.35)
        V = c + r * np.column_stack([np.cos(ang), np.sin(ang)])
        return {"type": "polygon_hole", "vertices": V.round(4).tolist()}
    if kind == "box":
        sz = float(rng.uniform(0.3, 1.0))
        return {
            "type": "box",
            "x": float(c[0]),
            "y": float(c[1]),
            "z": 0.5 * sz,
            "sx": float(rng.uniform(0.2, 0.7)),
            "sy": float(rng.uniform(0.2, 0.7)),
            "sz": sz,
            "yaw": float(rng.uniform(-math.pi, math.pi)),
        }
    half = 0.5 * rng.uniform(0.4, 1.6)
    a = rng.uniform(-math.pi, math.pi)
    d = half * np.array([math.cos(a), math.sin(a)])
    return {
        "type": "bar",
        "x0": float(c[0] - d[0]),
        "y0": float(c[1] - d[1]),
        "x1": float(c[0] + d[0]),
        "y1": float(c[1] + d[1]),
        "radius": float(rng.uniform(0.02, 0.04)),
    }


def _stance_soles(goal: np.ndarray, width: float = 0.19) -> np.ndarray:
    s, c = math.sin(goal[2]), math.cos(goal[2])
    h = 0.5 * width
    return np.array([[goal[0] - s * h, goal[1] + c * h, goal[2]], [goal[0] + s * h, goal[1] - c * h, goal[2]]])


def _clear(o: Obstacle, soles: np.ndarray, foot: FootSize, clearance: float) -> bool:
    import shapely

    polys = footprint_polygons(soles, foot)
    return bool(np.all(shapely.distance(polys, o.ground_shape()) - o.ground_radius > clearance))


def random_scenes(n: int, seed: int = 0, params: RandomSceneParams = RandomSceneParams()) -> list[Scene]:
    """``n`` seeded random scenes (see the module docstring)."""
    rng = np.random.default_rng(seed)
    foot = FootSize()
    start_soles = np.array([[0.0, 0.095, 0.0], [0.0, -0.095, 0.0]])
    out: list[Scene] = []
    while len(out) < n:
        dist = rng.uniform(*params.goal_distance)
        ang = rng.uniform(-math.pi, math.pi)
        goal = np.array([dist * math.cos(ang), dist * math.sin(ang), rng.uniform(-math.pi, math.pi)])
        lo = np.minimum(0.0, goal[:2]) - params.region
        hi = np.maximum(0.0, goal[:2]) + params.region
        goal_soles = _stance_soles(goal)
        obstacles: list[dict[str, Any]] = []
        for _ in range(int(rng.integers(0, params.max_obstacles + 1))):
            for _try in range(20):
                obj = _random_obstacle(rng, lo, hi)
                try:
                    o = parse_scene(
                        {"version": 1, "start": START, "goal": {"x": 1.0, "y": 0.0, "theta": 0.0}, "obstacles": [obj]}
                    ).obstacles[0]
                except SceneError:
                    continue
                if _clear(o, start_soles, foot, params.clearance) and _clear(o, goal_soles, foot, params.clearance):
                    obstacles.append(obj)
                    break
        obj = {
            "version": 1,
            "start": START,
            "goal": {"x": float(goal[0]), "y": float(goal[1]), "theta": float(goal[2])},
            "obstacles": obstacles,
        }
        out.append(parse_scene(obj))
    return out


def repository_scenes(root: Path) -> list[tuple[str, Scene]]:
    """The stance-goal scenes of ``models/scenes`` (hand goals are the whole-body planner's)."""
    out = []
    for p in sorted((root / "models" / "scenes").glob("*.json")):
        if p.name.endswith(".events.json"):
            continue
        try:
            s = load_scene(p)
        except SceneError:
            continue
        if isinstance(s.goal, StanceGoal):
            out.append((p.stem, s))
    return out


def _stats(ms: Sequence[float]) -> dict[str, float | None]:
    if not ms:
        return {"p50_ms": None, "p99_ms": None, "max_ms": None, "mean_ms": None}
    a = np.asarray(ms)
    return {
        "p50_ms": float(np.percentile(a, 50)),
        "p99_ms": float(np.percentile(a, 99)),
        "max_ms": float(a.max()),
        "mean_ms": float(a.mean()),
    }


def bench_cold(
    named: Sequence[tuple[str, Scene]], planner: FootstepPlanner, progress: Callable[[str], None] | None = None
) -> dict[str, Any]:
    """One cold plan per scene (``planner.reset()`` before each): figures and the failures with reasons."""
    rows = []
    for i, (name, scene) in enumerate(named):
        planner.reset()
        t0 = time.perf_counter()
        row: dict[str, Any] = {"scene": name}
        try:
            plan = planner.plan(scene)
            row.update(
                ok=True,
                verified=plan.stats.verified,
                built=plan.stats.built,
                steps=len(plan.footsteps),
                solves=plan.stats.solves,
                goal_error_m=plan.goal_error_xy,
            )
        except (InfeasibleError, PlanningTimeout) as exc:
            row.update(ok=False, verified=False, built=0, reason=str(exc), code=type(exc).__name__)
        row["ms"] = 1e3 * (time.perf_counter() - t0)
        rows.append(row)
        if progress is not None and (i + 1) % 20 == 0:
            progress(f"  {i + 1}/{len(named)} scenes, p50 {np.median([r['ms'] for r in rows]):.1f} ms")
    ok = [r for r in rows if r["ok"]]
    return {
        "machine": machine_note(),
        "scenes": len(rows),
        "success": len(ok) / max(len(rows), 1),
        "verified": sum(r["verified"] for r in rows) / max(len(rows), 1),
        "built": int(sum(r["built"] for r in rows)),
        **_stats([r["ms"] for r in rows]),
        "ok": _stats([r["ms"] for r in ok]),
        "failures": [r for r in rows if not r["ok"]],
        "rows": rows,
    }


def bench_changes(
    named: Sequence[tuple[str, Scene]],
    planner: FootstepPlanner,
    changes: int = 20,
    seed: int = 0,
    progress: Callable[[str], None] | None = None,
) -> dict[str, Any]:
    """Replans with the first two steps committed while obstacles near the path change.

    Per scene (with a plan): ``changes`` times, one of: an obstacle moves by 1–30 cm, a new
    circle hole appears 0.3–0.8 m from a step not started, or an added obstacle disappears.
    A change that makes the goal unreachable is not counted as a failure of the planner but
    reported (``infeasible``).
    """
    rng = np.random.default_rng(seed)
    times: list[float] = []
    built = 0
    rows: list[dict[str, Any]] = []
    for name, scene in named:
        planner.reset()
        try:
            base = planner.plan(scene)
        except (InfeasibleError, PlanningTimeout):
            continue
        committed = list(base.footsteps[:2])
        obstacles = list(scene.obstacles)
        added: list[Obstacle] = []  # holes this run added (the ones that may disappear)
        for _ in range(changes):
            what = str(rng.choice(["move", "appear", "disappear"]) if obstacles else "appear")
            new = list(obstacles)
            new_added = list(added)
            if what == "disappear" and added:
                gone = new_added.pop(int(rng.integers(len(new_added))))
                new.remove(gone)
            elif what == "move" and new:
                k = int(rng.integers(len(new)))
                r, a = rng.uniform(0.01, 0.30), rng.uniform(-math.pi, math.pi)
                old = new[k]
                new[k] = old.moved(r * math.cos(a), r * math.sin(a), 0.0)
                if old in new_added:
                    new_added[new_added.index(old)] = new[k]
            else:
                what = "appear"
                steps = base.footsteps[2:] or base.footsteps
                s = steps[int(rng.integers(len(steps)))]
                r, a = rng.uniform(0.3, 0.8), rng.uniform(-math.pi, math.pi)
                hole = CircleHole(s.x + r * math.cos(a), s.y + r * math.sin(a), float(rng.uniform(0.05, 0.15)))
                new.append(hole)
                new_added.append(hole)
            sc = scene.with_obstacles(tuple(new))
            t0 = time.perf_counter()
            try:
                plan = planner.plan(sc, committed=committed)
                ok, b = True, plan.stats.built
                obstacles, added = new, new_added
            except (InfeasibleError, PlanningTimeout, SceneError) as exc:
                ok, b = False, 0
                rows.append({"scene": name, "change": what, "error": str(exc)[:200]})
            ms = 1e3 * (time.perf_counter() - t0)
            times.append(ms)
            built += b
            if ok:
                rows.append({"scene": name, "change": what, "ms": ms, "built": b})
        if progress is not None:
            progress(f"  {name}: {len(times)} replans, p50 {np.median(times):.2f} ms")
    return {
        "machine": machine_note(),
        "replans": len(times),
        "built": built,
        **_stats(times),
        "failures": [r for r in rows if "error" in r],
        "rows": rows,
    }


def prepared_planner(config: PlannerConfig | None = None) -> FootstepPlanner:
    """A planner with everything built (the compiled library loaded or compiled, every capacity's solvers)."""
    planner = FootstepPlanner(config or PlannerConfig())
    planner.prepare()
    return planner
