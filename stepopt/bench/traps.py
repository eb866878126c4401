"""Seeded trap scenes: where a local footstep optimizer started on the straight line gets stuck.

Every scene is built in a local frame (start stance at the origin facing +x), then
moved by a seeded random rigid motion, and written in the scene format v1
(:mod:`stepopt.scene`). Walls are *walls of holes*: a chain of overlapping circular
holes (radius ``t/2``, centres ``0.8 t/2`` apart) or a rectangular polygon hole, of
thickness ``t`` large enough that no step crosses them (a sideways step leaves at most
``w_max - sole width - 2 margins = 0.12 m`` between the soles). Kinds:

- ``u_wall``: a U of walls opening away from the start, the goal inside it: the straight
  line runs into the U's bottom, the way is round an arm and back in;
- ``gap_wall``: a long wall across the way with a gap off the straight line;
- ``zigzag``: a closed corridor with two baffles from alternate sides;
- ``enclosed``: the goal inside a ring of holes thicker than any step (no path);
- ``bar_holes``: a bar across the way with holes at its ends: step over it;
- ``moving_goal``: a hole between the start and a goal that slides sideways behind it,
  one goal per replanning (the plan must switch sides of the hole).

:func:`trap_suite` draws a seeded mix; :func:`main` is the ``stepopt bench traps``
command (it writes scenes, or times the footstep search and the planner on them).
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from stepopt.errors import InfeasibleError, SceneError
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Obstacle
from stepopt.geometry.sat import RoundedPolygons, rect_polygon_distances
from stepopt.scene import Scene, parse_obstacle, parse_scene

KINDS = ("u_wall", "gap_wall", "zigzag", "enclosed", "bar_holes", "moving_goal")
REACHABLE_KINDS = ("u_wall", "gap_wall", "zigzag", "bar_holes")
HALF_WIDTH = 0.095  # half the nominal stance width [m] (StepBounds.width_nominal / 2)


@dataclass(frozen=True)
class TrapParams:
    """Shape parameters of the trap scenes.

    Attributes:
        thickness: Wall thickness range [m].
        circles: Probability that a wall is a chain of circular holes (else a polygon hole).
        goal_clearance: The nominal goal stance keeps this far from every obstacle [m].
        start_clearance: Obstacles keep this far from the start soles [m].
        motion: Half range of the random translation of the whole scene [m].
        max_tries: Redraws of a scene whose goal or start is not clear.
    """

    thickness: tuple[float, float] = (0.28, 0.36)
    circles: float = 0.5
    goal_clearance: float = 0.08
    start_clearance: float = 0.25
    motion: float = 1.0
    max_tries: int = 50


@dataclass(frozen=True)
class Trap:
    """One trap scene: ``scene`` (JSON, format v1), whether a path exists, and for ``moving_goal``
    the goals of the successive replans (JSON stance goals, the first is the scene's)."""

    kind: str
    seed: int
    scene: dict[str, Any]
    reachable: bool
    goals: tuple[dict[str, float], ...] = field(default_factory=tuple)

    def parsed(self) -> Scene:
        """The validated :class:`Scene`."""
        return parse_scene(self.scene)

    def name(self) -> str:
        return f"trap_{self.kind}_{self.seed:03d}"


class _Builder:
    """Obstacles in the local frame (start at the origin facing +x)."""

    def __init__(self, rng: np.random.Generator, params: TrapParams) -> None:
        self.rng, self.params = rng, params
        self.obstacles: list[dict[str, Any]] = []
        self.circles = bool(rng.random() < params.circles)

    def wall(self, a: Sequence[float], b: Sequence[float], t: float, circles: bool | None = None) -> None:
        """A wall of holes of thickness ``t`` [m] along the segment ``a → b`` [m]."""
        a_, b_ = np.asarray(a, float), np.asarray(b, float)
        use_circles = self.circles if circles is None else circles
        L = float(np.linalg.norm(b_ - a_))
        if use_circles:
            r = 0.5 * t
            n = max(2, int(math.ceil(L / (0.8 * r))) + 1)
            for s in np.linspace(0.0, 1.0, n):
                c = a_ + s * (b_ - a_)
                self.obstacles.append({"type": "circle_hole", "x": float(c[0]), "y": float(c[1]), "radius": r})
        else:
            d = (b_ - a_) / max(L, 1e-9)
            nrm = np.array([-d[1], d[0]]) * 0.5 * t
            ext = d * 0.5 * t  # square ends reach as far as the circles would
            pts = [a_ - ext - nrm, b_ + ext - nrm, b_ + ext + nrm, a_ - ext + nrm]
            self.obstacles.append({"type": "polygon_hole", "vertices": [[float(p[0]), float(p[1])] for p in pts]})

    def circle(self, x: float, y: float, r: float) -> None:
        self.obstacles.append({"type": "circle_hole", "x": x, "y": y, "radius": r})

    def polygon(self, pts: Sequence[Any]) -> None:
        self.obstacles.append({"type": "polygon_hole", "vertices": [[float(p[0]), float(p[1])] for p in pts]})

    def bar(self, a: Any, b: Any, radius: float) -> None:
        self.obstacles.append(
            {
                "type": "bar",
                "x0": float(a[0]),
                "y0": float(a[1]),
                "x1": float(b[0]),
                "y1": float(b[1]),
                "radius": radius,
            }
        )


def _u_wall(rng: np.random.Generator, B: _Builder, t: float) -> tuple[list[float], bool]:
    D, W, A = rng.uniform(0.8, 1.3), rng.uniform(1.1, 1.6), rng.uniform(1.0, 1.5)
    yc = rng.uniform(-0.3, 0.3)
    x0 = D + 0.5 * t  # centre line of the bottom
    B.wall((x0, yc - 0.5 * W - 0.5 * t), (x0, yc + 0.5 * W + 0.5 * t), t)
    for s in (-1.0, 1.0):
        y = yc + s * (0.5 * W + 0.5 * t)
        B.wall((x0, y), (x0 + A, y), t)
    gx = x0 + 0.5 * t + rng.uniform(0.45, max(0.5, A - 0.5))
    gy = yc + rng.uniform(-1.0, 1.0) * max(0.0, 0.5 * W - 0.4)
    return [gx, gy, rng.uniform(-math.pi, math.pi)], True


def _gap_wall(rng: np.random.Generator, B: _Builder, t: float) -> tuple[list[float], bool]:
    D, gap = rng.uniform(0.8, 1.4), rng.uniform(0.6, 0.8)
    off = rng.choice([-1.0, 1.0]) * rng.uniform(0.8, 1.3)
    x = D + 0.5 * t
    half_len = 3.5
    lo, hi = off - 0.5 * gap - 0.5 * t, off + 0.5 * gap + 0.5 * t  # wall centre-line ends at the gap
    B.wall((x, -half_len), (x, lo), t)
    B.wall((x, hi), (x, half_len), t)
    goal = [x + 0.5 * t + rng.uniform(0.7, 1.3), rng.uniform(-0.3, 0.3), rng.uniform(-0.5 * math.pi, 0.5 * math.pi)]
    return goal, True


def _zigzag(rng: np.random.Generator, B: _Builder, t: float) -> tuple[list[float], bool]:
    Wc, gap = rng.uniform(1.3, 1.7), rng.uniform(0.65, 0.8)
    x1 = rng.uniform(0.9, 1.2)
    x2 = x1 + t + rng.uniform(0.9, 1.2)
    Lc = x2 + 0.5 * t + rng.uniform(1.3, 1.6)
    yw = 0.5 * Wc + 0.5 * t
    xb = -0.6
    # closed corridor: polygon walls (a chain of circles this long would exceed the obstacle limit)
    B.wall((xb, -yw), (Lc, -yw), t, circles=False)
    B.wall((xb, yw), (Lc, yw), t, circles=False)
    B.wall((xb, -yw), (xb, yw), t, circles=False)
    B.wall((Lc, -yw), (Lc, yw), t, circles=False)
    s = rng.choice([-1.0, 1.0])
    for xk, sk in ((x1, s), (x2, -s)):
        # a baffle from wall sk, leaving ``gap`` free at the other wall
        B.wall((xk + 0.5 * t, sk * yw), (xk + 0.5 * t, -sk * (0.5 * Wc - gap - 0.5 * t)), t)
    gx = rng.uniform(x2 + t + 0.35, Lc - 0.5 * t - 0.35)
    return [gx, rng.uniform(-0.25, 0.25) * Wc, rng.uniform(-math.pi, math.pi)], True


def _enclosed(rng: np.random.Generator, B: _Builder, t: float) -> tuple[list[float], bool]:
    R_in, thick = rng.uniform(0.5, 0.7), rng.uniform(0.65, 0.85)
    c = np.array([rng.uniform(1.8, 2.6), rng.uniform(-0.5, 0.5)])
    phase = rng.uniform(0.0, math.pi / 4)
    if B.circles:
        r = 0.5 * thick
        n = int(math.ceil(2 * math.pi * (R_in + r) / (0.8 * r)))
        for k in range(n):
            a = phase + 2 * math.pi * k / n
            B.circle(float(c[0] + (R_in + r) * math.cos(a)), float(c[1] + (R_in + r) * math.sin(a)), r)
    else:
        R_out = R_in + thick
        for k in range(8):
            a0, a1 = phase + 2 * math.pi * k / 8, phase + 2 * math.pi * (k + 1) / 8
            # inner corners on the circle's circumscribed octagon so the ring has no slit
            ri = R_in / math.cos(math.pi / 8)
            pts = [
                c + ri * np.array([math.cos(a0), math.sin(a0)]),
                c + R_out * np.array([math.cos(a0), math.sin(a0)]),
                c + R_out * np.array([math.cos(a1), math.sin(a1)]),
                c + ri * np.array([math.cos(a1), math.sin(a1)]),
            ]
            B.polygon(pts)
    return [float(c[0]), float(c[1]), rng.uniform(-math.pi, math.pi)], False


def _bar_holes(rng: np.random.Generator, B: _Builder, t: float) -> tuple[list[float], bool]:
    D, L = rng.uniform(0.7, 1.2), rng.uniform(1.2, 1.8)
    ang = rng.uniform(-0.35, 0.35)  # bar direction off the lateral axis
    yc = rng.uniform(-0.2, 0.2)
    d = np.array([math.sin(ang), math.cos(ang)])
    centre = np.array([D, yc])
    a, b = centre - 0.5 * L * d, centre + 0.5 * L * d
    B.bar(a, b, float(rng.uniform(0.02, 0.05)))
    r = float(rng.uniform(0.25, 0.35))
    for end in (a, b):  # holes at the bar's ends: no way round
        B.circle(float(end[0]), float(end[1]), r)
        out = end + (r * 1.4) * (end - centre) / np.linalg.norm(end - centre)
        B.circle(float(out[0]), float(out[1]), r)
    if rng.random() < 0.5:  # a hole behind the bar, off the straight line
        B.circle(
            float(D + rng.uniform(0.7, 1.0)),
            float(rng.choice([-1, 1]) * rng.uniform(0.3, 0.5)),
            float(rng.uniform(0.12, 0.2)),
        )
    return [D + rng.uniform(1.1, 1.6), rng.uniform(-0.3, 0.3), rng.uniform(-0.4, 0.4)], True


def _moving_goal(rng: np.random.Generator, B: _Builder, t: float) -> tuple[list[float], bool]:
    D, r = rng.uniform(1.0, 1.4), rng.uniform(0.25, 0.4)
    B.circle(D, 0.0, r)
    return [D + r + rng.uniform(0.5, 0.8), -0.9, 0.0], True


_KIND_FN: dict[str, Callable[[np.random.Generator, _Builder, float], tuple[list[float], bool]]] = {
    "u_wall": _u_wall,
    "gap_wall": _gap_wall,
    "zigzag": _zigzag,
    "enclosed": _enclosed,
    "bar_holes": _bar_holes,
    "moving_goal": _moving_goal,
}


def _transform(obj: dict[str, Any], c: float, s: float, tx: float, ty: float) -> dict[str, Any]:
    """An obstacle dict moved by the rigid motion ``(R(φ), t)``."""

    def p(x: float, y: float) -> tuple[float, float]:
        return c * x - s * y + tx, s * x + c * y + ty

    o = dict(obj)
    if o["type"] == "circle_hole":
        o["x"], o["y"] = p(o["x"], o["y"])
    elif o["type"] == "polygon_hole":
        o["vertices"] = [list(p(*v)) for v in o["vertices"]]
    elif o["type"] == "bar":
        (o["x0"], o["y0"]), (o["x1"], o["y1"]) = p(o["x0"], o["y0"]), p(o["x1"], o["y1"])
    return o


def _stance(goal: Sequence[float]) -> np.ndarray:
    x, y, th = goal
    return np.array(
        [
            [x - HALF_WIDTH * math.sin(th), y + HALF_WIDTH * math.cos(th), th],
            [x + HALF_WIDTH * math.sin(th), y - HALF_WIDTH * math.cos(th), th],
        ]
    )


def _clear(obstacles: list[Obstacle], soles: np.ndarray, foot: FootSize, margin: float) -> bool:
    if not obstacles:
        return True
    d = rect_polygon_distances(soles, foot.half_extents, RoundedPolygons.from_obstacles(obstacles))
    return bool(d.min() >= margin)


def make_trap(kind: str, seed: int, params: TrapParams = TrapParams()) -> Trap:
    """The trap scene of ``kind`` for ``seed`` (the same pair always gives the same scene).

    Raises:
        SceneError: unknown ``kind``, or no clear scene in ``params.max_tries`` draws.
    """
    if kind not in _KIND_FN:
        raise SceneError("kind", f"unknown trap kind {kind!r}; expected one of {', '.join(KINDS)}")
    foot = FootSize()
    for attempt in range(params.max_tries):
        rng = np.random.default_rng([KINDS.index(kind), seed, attempt])
        B = _Builder(rng, params)
        t = float(rng.uniform(*params.thickness))
        goal, reachable = _KIND_FN[kind](rng, B, t)
        phi = float(rng.uniform(-math.pi, math.pi))
        c, s = math.cos(phi), math.sin(phi)
        tx, ty = (float(v) for v in rng.uniform(-params.motion, params.motion, 2))
        obstacles = [_transform(o, c, s, tx, ty) for o in B.obstacles]
        gx, gy = c * goal[0] - s * goal[1] + tx, s * goal[0] + c * goal[1] + ty
        gth = math.atan2(math.sin(goal[2] + phi), math.cos(goal[2] + phi))
        left = (tx - s * HALF_WIDTH, ty + c * HALF_WIDTH, phi)
        right = (tx + s * HALF_WIDTH, ty - c * HALF_WIDTH, phi)
        goals: list[dict[str, float]] = []
        if kind == "moving_goal":
            ys = np.arange(-0.9, 0.9 + 1e-9, 0.1)
            for y in ys:
                goals.append({"x": c * goal[0] - s * y + tx, "y": s * goal[0] + c * y + ty, "theta": phi})
        obj: dict[str, Any] = {
            "version": 1,
            "name": f"trap_{kind}_{seed:03d}",
            "description": f"trap scene '{kind}' (seed {seed}): " + ("reachable" if reachable else "no path"),
            "start": {"left": dict(zip(("x", "y", "theta"), left)), "right": dict(zip(("x", "y", "theta"), right))},
            "goal": {"x": gx, "y": gy, "theta": gth},
            "obstacles": obstacles,
        }
        parsed = [parse_obstacle(o, f"obstacles[{i}]") for i, o in enumerate(obstacles)]
        start_ok = _clear(parsed, np.array([left, right]), foot, params.start_clearance)
        goal_list = [obj["goal"]] + goals
        goal_ok = all(
            _clear(parsed, _stance((g["x"], g["y"], g["theta"])), foot, params.goal_clearance) for g in goal_list
        )
        if start_ok and goal_ok:
            parse_scene(obj)
            return Trap(kind, seed, obj, reachable, tuple(goals))
    raise SceneError("seed", f"no clear {kind} scene in {params.max_tries} draws for seed {seed}")


def trap_suite(
    n: int, seed: int = 0, kinds: Sequence[str] = REACHABLE_KINDS, params: TrapParams = TrapParams()
) -> list[Trap]:
    """``n`` trap scenes cycling through ``kinds``, seeds ``seed, seed + 1, …`` per kind."""
    return [make_trap(kinds[i % len(kinds)], seed + i // len(kinds), params) for i in range(n)]


def write_scene(trap: Trap, directory: Path) -> list[Path]:
    """Write ``trap`` as ``<name>.json`` (and ``<name>.events.json`` with the replanning goals, one
    stepping period apart, for ``moving_goal``) into ``directory``."""
    directory.mkdir(parents=True, exist_ok=True)
    path = directory / f"{trap.name()}.json"
    path.write_text(json.dumps(trap.scene, indent=1) + "\n")
    out = [path]
    if trap.goals:
        ev = directory / f"{trap.name()}.events.json"
        ev.write_text(
            json.dumps([{"t": 0.8 * (i + 1), "goal": g} for i, g in enumerate(trap.goals[1:])], indent=1) + "\n"
        )
        out.append(ev)
    return out


def _percentiles(v: Sequence[float]) -> dict[str, float]:
    a = np.asarray(v, dtype=float)
    if a.size == 0:
        return {"n": 0}
    return {
        "n": int(a.size),
        "p50": float(np.percentile(a, 50)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "mean": float(a.mean()),
    }


def bench_search(traps: Sequence[Trap], progress: Callable[[str], None] | None = None) -> dict[str, Any]:
    """Run the footstep search on every trap (one search object, lattice built before timing)."""
    from stepopt.footsteps.search import FootstepSearch
    from stepopt.planner.config import PlannerConfig
    from stepopt.planner.verify import verify_plan

    cfg = PlannerConfig()
    search = FootstepSearch(cfg.bounds, cfg.margins)
    search.prepare(FootSize())
    rows = []
    for tr in traps:
        scene = tr.parsed()
        c0 = time.process_time()
        r = search.search(scene)
        cpu_ms = 1e3 * (time.process_time() - c0)  # this process's CPU time: less sensitive to a loaded machine
        ok = r.status == "found" and verify_plan(list(r.footsteps), scene, cfg, r.crossing_steps).ok
        rows.append(
            {
                "name": tr.name(),
                "kind": tr.kind,
                "reachable": tr.reachable,
                "status": r.status,
                "verified": ok,
                "steps": len(r.footsteps),
                "expanded": r.expanded,
                "time_ms": r.time_ms,
                "cpu_ms": cpu_ms,
                "epsilon": r.epsilon,
                "goal_error": r.goal_error,
                "reason": r.reason,
            }
        )
        if progress:
            progress(f"{tr.name()}: {r.status} {len(r.footsteps)} steps {r.expanded} expanded {r.time_ms:.1f} ms")
    return {"rows": rows, "summary": _summary(rows)}


def bench_planner(
    traps: Sequence[Trap], progress: Callable[[str], None] | None = None, global_search: bool = True, config: Any = None
) -> dict[str, Any]:
    """Plan every trap cold with the planner (prepared: nothing built while timing), its global fallback on
    (``global_search``) or off (the NLP-only planner); the moving-goal traps then replan every goal warm."""
    from dataclasses import replace

    from stepopt.errors import PlanningTimeout
    from stepopt.planner.config import PlannerConfig
    from stepopt.planning import GoalPlanner
    from stepopt.scene import StanceGoal

    cfg = replace(config or PlannerConfig(compile="sync"), global_search=global_search)
    planner = GoalPlanner(cfg)
    planner.footsteps.prepare()
    rows = []
    for tr in traps:
        scene = tr.parsed()
        planner.footsteps.reset()
        t0, c0 = time.perf_counter(), time.process_time()
        searched = False
        runs = planner.footsteps.global_seeder.runs
        try:
            plan = planner.plan(scene)
            ok = (
                plan.stats.verified
                and plan.goal_error_xy <= cfg.goal_tolerance_xy
                and plan.goal_error_theta <= cfg.goal_tolerance_theta
            )
            status, steps, reason = ("found" if ok else "off_goal"), len(plan.footsteps), ""
            searched = planner.footsteps.global_seeder.runs > runs  # the global search ran during this plan
        except (InfeasibleError, PlanningTimeout) as exc:
            status = "infeasible" if isinstance(exc, InfeasibleError) else "timeout"
            steps, reason, ok = 0, str(exc), False
        ms, cpu = 1e3 * (time.perf_counter() - t0), 1e3 * (time.process_time() - c0)
        row: dict[str, Any] = {
            "name": tr.name(),
            "kind": tr.kind,
            "reachable": tr.reachable,
            "status": status,
            "verified": ok,
            "steps": steps,
            "time_ms": ms,
            "cpu_ms": cpu,
            "searched": searched,
            "reason": reason,
        }
        if tr.goals and ok:  # the moving goal: Table I-style replans sliding behind a hole
            replans = []
            for g in tr.goals[1:]:
                t1 = time.perf_counter()
                try:
                    p = planner.plan(scene.with_goal(StanceGoal(g["x"], g["y"], g.get("theta", 0.0))))
                    good = p.stats.verified
                except (InfeasibleError, PlanningTimeout):
                    good = False
                replans.append({"ok": good, "ms": 1e3 * (time.perf_counter() - t1)})
            row["replans"] = replans
        rows.append(row)
        if progress:
            progress(
                f"{tr.name()}: planner {status} {steps} steps {ms:.0f} ms{' (search seed)' if searched else ''}"
                f" {reason[:80]}"
            )
    return {"rows": rows, "summary": _summary(rows)}


def _summary(rows: list[dict[str, Any]]) -> dict[str, Any]:
    out: dict[str, Any] = {}
    for reach in (True, False):
        sub = [r for r in rows if r["reachable"] == reach]
        if not sub:
            continue
        key = "reachable" if reach else "unreachable"
        good = [r for r in sub if (r["verified"] if reach else r["status"] in ("unreachable", "infeasible"))]
        out[key] = {
            "count": len(sub),
            "success": len(good),
            "time_ms": _percentiles([r["time_ms"] for r in sub]),
            "cpu_ms": _percentiles([r["cpu_ms"] for r in sub if "cpu_ms" in r]),
            "steps": _percentiles([r["steps"] for r in good if reach]),
            "expanded": _percentiles([r.get("expanded", 0) for r in sub]),
        }
    return out


def plot_traps(path: Path, seed: int = 0) -> None:
    """One figure of the search's plans on a trap of each kind (``seed``), saved as a PNG to ``path``."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.patches import Circle, Polygon

    from stepopt.footsteps.search import FootstepSearch
    from stepopt.geometry.obstacles import Bar, CircleHole, PolygonHole
    from stepopt.planner.config import PlannerConfig
    from stepopt.scene import StanceGoal

    cfg = PlannerConfig()
    search = FootstepSearch(cfg.bounds, cfg.margins)
    fig, axes = plt.subplots(2, 3, figsize=(13, 8.5), dpi=80)
    for ax, kind in zip(axes.ravel(), KINDS, strict=True):
        trap = make_trap(kind, seed)
        scene = trap.parsed()
        goals = [
            StanceGoal(g["x"], g["y"], g["theta"])
            for g in ([trap.scene["goal"]] if not trap.goals else [trap.goals[0], trap.goals[-1]])
        ]
        for o in scene.obstacles:
            if isinstance(o, CircleHole):
                ax.add_patch(Circle((o.x, o.y), o.radius, color="0.3", alpha=0.8))
            elif isinstance(o, PolygonHole):
                ax.add_patch(Polygon(np.array(o.vertices), closed=True, color="0.3", alpha=0.8))
            elif isinstance(o, Bar):
                ax.plot([o.x0, o.x1], [o.y0, o.y1], color="#ff7f0e", lw=4, solid_capstyle="round")
        notes = []
        for goal, colour in zip(goals, ("#1f77b4", "#2ca02c"), strict=False):
            r = search.search(scene.with_goal(goal))
            notes.append(f"{r.status}, {len(r.footsteps)} steps, {r.expanded} expanded, {r.time_ms:.0f} ms")
            for f in r.footsteps:
                ax.add_patch(Polygon(scene.foot.corners(f.pose), closed=True, alpha=0.45, fc=colour, ec=colour))
            ax.plot(goal.x, goal.y, "*", color=colour, ms=14, mec="k")
        for pose in (scene.left, scene.right):
            ax.add_patch(Polygon(scene.foot.corners(pose), closed=True, fill=False, ls="--", ec="k"))
        ax.set_title(f"{kind}\n" + "\n".join(notes), fontsize=9)
        ax.set_aspect("equal")
        ax.autoscale_view()
        ax.grid(alpha=0.3)
    fig.tight_layout()
    fig.savefig(path)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """``stepopt bench traps``: write trap scenes, or benchmark the search (and the planner) on them."""
    ap = argparse.ArgumentParser(prog="stepopt bench traps", description=__doc__.split("\n")[0])
    ap.add_argument("--count", type=int, default=100, help="reachable trap scenes (default 100)")
    ap.add_argument("--unreachable", type=int, default=10, help="enclosed-goal scenes (default 10)")
    ap.add_argument("--seed", type=int, default=0)
    ap.add_argument("--write", type=Path, help="write the scenes into this directory and exit")
    ap.add_argument(
        "--planner",
        type=int,
        default=0,
        help="also run the planner (global fallback on, and off: NLP only) on this many scenes",
    )
    ap.add_argument("--json", type=Path, help="write the results to this file")
    ap.add_argument("--figure", type=Path, help="draw the search's plans on one trap of each kind into this PNG")
    ap.add_argument("--quiet", action="store_true")
    args = ap.parse_args(argv)
    traps = trap_suite(args.count, args.seed) + trap_suite(args.unreachable, args.seed, kinds=("enclosed",))
    if args.figure:
        plot_traps(args.figure, args.seed)
        return 0
    if args.write:
        for tr in traps:
            write_scene(tr, args.write)
        print(f"wrote {len(traps)} scenes to {args.write}")
        return 0
    say = None if args.quiet else (lambda m: print(m, file=sys.stderr))
    result: dict[str, Any] = {"search": bench_search(traps, say)}
    if args.planner:
        step = max(1, args.count // args.planner)
        sample = traps[: args.count][::step][: args.planner] + traps[args.count :][: max(1, args.planner // 10)]
        result["planner"] = bench_planner(sample, say)
        result["nlp_only"] = bench_planner(sample, say, global_search=False)
    print(json.dumps({k: v["summary"] for k, v in result.items()}, indent=1))
    if args.json:
        args.json.write_text(json.dumps(result, indent=1, default=float) + "\n")
    return 0


if __name__ == "__main__":  # pragma: no cover
    raise SystemExit(main())
