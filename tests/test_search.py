"""The global footstep search (stepopt.footsteps.lattice, .reach, .search) and the trap scenes.

What a user of the search relies on:
- every step it proposes is one the NLP and the plan verification accept;
- with ``ε = 1`` and no guide it finds the fewest steps on its lattice (checked against a
  breadth-first count over the same moves and goal tests);
- its bounds never overestimate (checked on random valid steps, greedy walks and random
  states against exact breadth-first costs);
- an enclosed goal is answered ``unreachable`` before any search, with the reason;
- every kind of trap scene gets a verified plan that reaches the goal.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from stepopt.bench.traps import KINDS, make_trap, trap_suite
from stepopt.errors import SceneError
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.lattice import LatticeParams, StepRules, body_samples, build_lattice
from stepopt.footsteps.reach import (
    Grid,
    GuideBars,
    GuideParams,
    StepExtents,
    free_raster,
    guide_field,
    progress_support,
    progress_table,
    reach_field,
    turn_steps,
    turn_table,
)
from stepopt.footsteps.search import AFTER, FootstepSearch, SearchParams, SearchProblem
from stepopt.footsteps.step import Footstep
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import CircleHole
from stepopt.geometry.sat import RoundedPolygons
from stepopt.geometry.se2 import compose, wrap_angle
from stepopt.planner.config import PlannerConfig
from stepopt.planner.verify import goal_error, verify_plan
from stepopt.scene import HandGoal, Scene, load_scene, parse_scene

ROOT = Path(__file__).resolve().parents[1]
CFG = PlannerConfig()
BOUNDS = CFG.bounds
FOOT = FootSize()
SMALL = LatticeParams(xy_resolution=0.05, headings=16, dx_samples=3, dy_samples=2, crossing_dx_samples=2)
EXACT = SearchParams(
    lattice=SMALL, guide=0.0, epsilon=1.0, anytime=False, padding=0.3, max_expansions=10**6, time_budget=120.0
)


@pytest.fixture(scope="module")
def exact() -> FootstepSearch:
    """A search on a small lattice, ordered by the admissible bound alone (ε = 1): it must be optimal."""
    return FootstepSearch(BOUNDS, CFG.margins, EXACT)


@pytest.fixture(scope="module")
def default() -> FootstepSearch:
    return FootstepSearch(BOUNDS, CFG.margins)


def stance_scene(
    goal: tuple[float, float, float],
    obstacles: list[dict] | tuple = (),
    start: tuple[float, float, float] = (0.0, 0.0, 0.0),
) -> Scene:
    x, y, th = start
    c, s = math.cos(th), math.sin(th)
    return parse_scene(
        {
            "version": 1,
            "start": {
                "left": {"x": x - s * 0.095, "y": y + c * 0.095, "theta": th},
                "right": {"x": x + s * 0.095, "y": y - c * 0.095, "theta": th},
            },
            "goal": dict(zip(("x", "y", "theta"), goal)),
            "obstacles": list(obstacles),
        }
    )


def every_kind_scene() -> Scene:
    """A goal 2 m ahead past one obstacle of each kind: a circle hole, a polygon hole, a box and a bar."""
    return stance_scene(
        (2.0, 0.3, 0.5),
        [
            {"type": "circle_hole", "x": 0.7, "y": 0.1, "radius": 0.15},
            {"type": "polygon_hole", "vertices": [[1.2, -0.6], [1.5, -0.6], [1.5, -0.2], [1.2, -0.25]]},
            {"type": "box", "x": 1.0, "y": 0.8, "z": 0.4, "sx": 0.4, "sy": 0.3, "sz": 0.8, "yaw": 0.3},
            {"type": "bar", "x0": 1.6, "y0": -1.0, "x1": 1.7, "y1": 1.0, "radius": 0.03},
        ],
    )


def bfs_steps(problem: SearchProblem, limit: int = 40) -> float:
    """Fewest steps by breadth-first search over the problem's successors and closings (no heuristic)."""
    frontier = problem.start_keys()
    seen = set(frontier)
    best, depth = math.inf, 0
    while frontier and depth + 1 < best and depth < limit:
        nxt = []
        for key in frontier:
            keys, poses, flags, _, _ = problem.successors(key)
            for cost, _ in problem.closings(key, poses, flags):
                best = min(best, depth + cost)
            for k in keys.tolist():
                if k not in seen:
                    seen.add(k)
                    nxt.append(k)
        frontier = nxt
        depth += 1
    return best


# ------------------------------------------------------------------ lattice
def test_every_lattice_move_keeps_the_step_bounds() -> None:
    """Each move's exact relative step is inside the box, the couplings and the feet margin (both feet, all bins)."""
    lat = build_lattice(BOUNDS, FOOT, CFG.margins.feet, LatticeParams())
    rules = StepRules(BOUNDS, FOOT, CFG.margins.feet)
    h, dth = lat.params.xy_resolution, lat.params.dtheta
    for k, pair in enumerate(lat.moves):
        for side, m in zip(("left", "right"), pair, strict=True):
            c, s = math.cos(k * dth), math.sin(k * dth)
            ox, oy = m.di * h, m.dj * h
            q = np.column_stack([c * ox + s * oy, -s * ox + c * oy, m.dk * dth])
            assert np.allclose(q, m.q)
            assert (m.normal | m.crossing).all()
            assert rules.valid(side, q[m.normal]).all()
            assert rules.valid(side, q[m.crossing], crossing=True).all()
            assert (q[m.short, 0] <= BOUNDS.dx_max_beside_bar + 1e-9).all()
    # the set is rich enough: full stride, side step, turns both ways, back step
    m = lat.moves[0][0].q
    assert m[:, 0].max() >= BOUNDS.dx_max - lat.params.xy_resolution and m[:, 0].min() < -0.1
    assert m[:, 1].max() >= BOUNDS.width_max - 0.05 and m[:, 2].min() < 0 < m[:, 2].max()


def test_lattice_parameters_are_checked() -> None:
    with pytest.raises(SceneError, match=r"lattice\.xy_resolution"):
        LatticeParams(xy_resolution=0.0)
    with pytest.raises(SceneError, match=r"lattice\.headings"):
        LatticeParams(headings=4)
    with pytest.raises(SceneError, match=r"search\.epsilon"):
        SearchParams(epsilon=0.5)


def test_successors_pass_the_plan_verification(default: FootstepSearch) -> None:
    """Successors of states reached in a scene with holes, a box and a bar are one-step plans verify_plan accepts."""
    scene = every_kind_scene()
    problem = default.problem(scene)
    result = problem.run()
    assert result.status == "found" and result.crossings
    rng = np.random.default_rng(0)
    reached = [k for k in problem.hv if k >= 0]
    bar = np.array([1.65, 0.0])
    beside = [k for k in reached if problem.pose_of(k)[2] == 1 and abs(problem.pose_of(k)[1][0] - bar[0]) < 0.45]
    sample = rng.choice(reached, size=min(40, len(reached)), replace=False).tolist()
    checked = crossings = 0
    for key, strides_only in [(k, False) for k in sample] + [(k, True) for k in beside]:
        si, pose, _, _ = problem.pose_of(key)
        _, poses, flags, _, sj = problem.successors(key)
        side = ("left", "right")[si]
        other = compose(pose, np.array([0.0, -0.19 if side == "left" else 0.19, 0.0]))
        start = Scene(
            pose if side == "left" else other,
            other if side == "left" else pose,
            scene.goal,
            scene.obstacles,
            scene.foot,
        )
        pick = np.nonzero(flags == AFTER)[0] if strides_only else np.arange(0, len(poses), max(1, len(poses) // 15))
        for p, f in zip(poses[pick], flags[pick], strict=True):
            th = float(pose[2] + wrap_angle(p[2] - pose[2]))
            step = Footstep(("left", "right")[sj], float(p[0]), float(p[1]), th)
            ver = verify_plan([step], start, CFG, {0} if f == AFTER else set())
            assert ver.ok, ver.violations
            checked += 1
            crossings += int(f == AFTER)
    assert checked > 300 and crossings > 0
    # a stride only follows a short step: states whose last step was long have none
    long_last = [k for k in reached if problem.pose_of(k)[2] == 0 and abs(problem.pose_of(k)[1][0] - bar[0]) < 0.45]
    assert long_last
    for key in long_last:
        assert not (problem.successors(key)[2] == AFTER).any()


# ------------------------------------------------------------------ optimality
@pytest.mark.parametrize(
    "goal, obstacles",
    [
        ((0.7, 0.1, 0.0), []),
        ((0.2, 0.4, 0.8), []),
        ((0.75, 0.0, 0.0), [{"type": "circle_hole", "x": 0.38, "y": -0.05, "radius": 0.08}]),
        ((0.5, 0.05, 0.0), [{"type": "bar", "x0": 0.25, "y0": -0.4, "x1": 0.25, "y1": 0.4, "radius": 0.02}]),
    ],
    ids=["ahead", "turn_left", "hole", "bar"],
)
def test_fewest_steps_equal_a_breadth_first_count(exact: FootstepSearch, goal, obstacles) -> None:
    """A* (ε = 1, admissible bound) returns exactly the breadth-first fewest steps, and a verified plan."""
    scene = stance_scene(goal, obstacles)
    want = bfs_steps(exact.problem(scene))
    result = exact.search(scene)
    assert result.status == "found" and result.epsilon == 1.0
    assert len(result.footsteps) == want
    assert verify_plan(list(result.footsteps), scene, CFG, result.crossing_steps).ok
    if obstacles and obstacles[0]["type"] == "bar":
        assert len(result.crossings) == 1


def test_heuristic_is_admissible_on_random_states(exact: FootstepSearch) -> None:
    """From random start stances, the bound at the start never exceeds the breadth-first fewest steps."""
    rng = np.random.default_rng(1)
    hole = {"type": "circle_hole", "x": 0.3, "y": 0.3, "radius": 0.07}
    finite = 0
    for _ in range(4):
        start = (float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-0.2, 0.2)), float(rng.uniform(-math.pi, math.pi)))
        goal = (float(rng.uniform(0.1, 0.4)), float(rng.uniform(-0.3, 0.3)), start[2] + float(rng.uniform(-0.8, 0.8)))
        scene = stance_scene(goal, [hole] if rng.random() < 0.5 else [], start)
        problem = exact.problem(scene)
        want = bfs_steps(problem, limit=8)
        finite += math.isfinite(want)
        for key in problem.start_keys():
            si, pose, flag, _ = problem.pose_of(key)
            h, _ = problem.heuristic(pose[0:1], pose[1:2], pose[2:3], si, flag)
            assert h[0] <= want
    assert finite >= 2


@pytest.mark.parametrize(
    "name", ["trap_u_wall_000", "trap_gap_wall_000", "trap_zigzag_000", "trap_bar_holes_000", None]
)
def test_the_bound_never_exceeds_the_steps_left_on_found_plans(default: FootstepSearch, name: str | None) -> None:
    """Along any feasible plan, the steps left bound the fewest steps left, so the heuristic must not exceed them
    (traps: the reachability bound at work; ``None``: a 3 m walk in the open, where the distance bounds are tight)."""
    scene = load_scene(ROOT / "models/scenes" / f"{name}.json") if name else stance_scene((3.0, 0.4, 0.3))
    result = default.search(scene)
    assert result.status == "found"
    problem = default.problem(scene)
    steps = list(result.footsteps)
    support = scene.start_pose("right" if steps[0].side == "left" else "left")
    q = relative_parameters(support, np.array([f.pose for f in steps])).reshape(-1, 3)
    strides = result.crossing_steps
    n = len(steps)
    worst = 0.0
    for i, f in enumerate(steps):
        flag = AFTER if i in strides else (1 if problem.nb and q[i, 0] <= BOUNDS.dx_max_beside_bar + 1e-9 else 0)
        h, _ = problem.heuristic(
            np.array([f.x]), np.array([f.y]), np.array([f.theta]), 0 if f.side == "left" else 1, flag
        )
        assert h[0] <= n - 1 - i
        worst = max(worst, h[0] / max(n - 1 - i, 1))
    assert worst > 0.5  # and it is not vacuous


def test_step_extents_bound_random_valid_steps() -> None:
    """No valid step moves the virtual centre, the sole centre or the final stance further than StepExtents says."""
    ext = StepExtents.from_bounds(BOUNDS)
    rules = StepRules(BOUNDS, FOOT, 0.0)
    rng = np.random.default_rng(2)
    Q = np.column_stack(
        [rng.uniform(-0.2, 0.45, 400_000), rng.uniform(0.1, 0.35, 400_000), rng.uniform(-0.2, 0.45, 400_000)]
    )
    w2 = 0.5 * BOUNDS.width_nominal
    for crossing, short, d_c, d_1 in (
        (False, False, ext.d_c, ext.d_1),
        (True, False, ext.d_c_cross, ext.d_1_cross),
        (False, True, ext.d_c_short, ext.d_1_short),
    ):
        ok = rules.valid("left", Q, crossing=crossing)
        if short:
            ok &= rules.short(Q)
        q = Q[ok]
        assert len(q) > 1000
        dc = np.hypot(q[:, 0] + w2 * np.sin(q[:, 2]), q[:, 1] - w2 * np.cos(q[:, 2]) - w2)
        assert dc.max() <= d_c and dc.max() > d_c - 0.01
        assert np.hypot(q[:, 0], q[:, 1]).max() <= d_1
        if not crossing and not short:
            e = np.hypot(0.5 * q[:, 0] + w2 * np.sin(q[:, 2]), 0.5 * q[:, 1] - w2 * np.cos(q[:, 2]))
            assert e.max() <= ext.e
            angles = rng.uniform(-math.pi, math.pi, 64)
            S = progress_support(BOUNDS, angles)
            dcx = q[:, 0] + w2 * np.sin(q[:, 2])
            dcy = q[:, 1] - w2 * np.cos(q[:, 2]) - w2
            assert (np.outer(np.cos(angles), dcx) + np.outer(np.sin(angles), dcy)).max(axis=1).max() <= S.max()
            assert ((np.outer(np.cos(angles), dcx) + np.outer(np.sin(angles), dcy)).max(axis=1) <= S + 1e-12).all()


@pytest.mark.parametrize("bars", [False, True])
def test_progress_and_turn_bounds_hold_on_greedy_walks(bars: bool) -> None:
    """Walks that greedily push the stance towards a direction (or turn it) never beat the tabulated step counts."""
    ext = StepExtents.from_bounds(BOUNDS)
    table = progress_table(BOUNDS, ext, bars)
    T = turn_table(ext, 60)
    rules = StepRules(BOUNDS, FOOT, 0.0)
    rng = np.random.default_rng(3 + bars)
    w2 = 0.5 * BOUNDS.width_nominal
    cands = {}
    for side in ("left", "right"):
        ordinary, crossing = body_samples(BOUNDS, side, LatticeParams(headings=64, dx_samples=7, dy_samples=4))
        allq = np.vstack([ordinary, crossing]) if bars else ordinary
        keep = rules.valid(side, allq) | (rules.valid(side, allq, crossing=True) if bars else False)
        cands[side] = allq[keep]
    for _ in range(40):
        u = rng.uniform(-math.pi, math.pi)  # world direction to push towards (or turn to, for the turn walks)
        turn = rng.random() < 0.3
        p = np.array([0.0, 0.0, rng.uniform(-math.pi, math.pi)])
        side = "left" if rng.random() < 0.5 else "right"  # the next foot
        first = 0 if side == "left" else 1
        sgn = 1.0 if side == "right" else -1.0  # p is the other foot: its virtual centre is towards `side`
        c0 = compose(p, np.array([0.0, sgn * w2, 0.0]))[:2]
        th0 = p[2]
        for m in range(1, 16):
            q = cands[side]
            P = np.array([compose(p, qi) for qi in q])
            s_new = -1.0 if side == "right" else 1.0
            C = np.column_stack([P[:, 0] + s_new * w2 * np.sin(P[:, 2]), P[:, 1] - s_new * w2 * np.cos(P[:, 2])])
            score = (P[:, 2] - th0) * np.sign(u) if turn else (C - c0) @ np.array([math.cos(u), math.sin(u)])
            i = int(np.argmax(score + 1e-3 * rng.standard_normal(len(score))))
            p, c = P[i], C[i]
            side = "right" if side == "left" else "left"
            d = c - c0
            if not turn and np.hypot(*d) > 0:
                assert table.lookup(first, math.atan2(d[1], d[0]) - th0, np.hypot(*d) - ext.e) <= m + 1
            if turn:  # the stance of the last two footprints has turned by about (θ_{m-1} + θ_m)/2 - θ_0
                assert turn_steps(T, first, np.array([p[2] - th0]), 0.5 * ext.turn_out)[0] <= m


def test_reach_field_bound_holds_for_walks_around_a_hole() -> None:
    """For walks of valid steps pushing past holes (every sole off them), G(start) ≤ m (κ D_1 + √2 h)."""
    ext = StepExtents.from_bounds(BOUNDS)
    rules = StepRules(BOUNDS, FOOT, CFG.margins.feet)
    holes = [CircleHole(0.8, 0.5, 0.25), CircleHole(1.7, -0.5, 0.2)]  # beside the way: walks push past them
    from stepopt.geometry.sat import RoundedPolygons, rect_polygon_overlaps

    rp = RoundedPolygons.from_obstacles(holes)
    rng = np.random.default_rng(5)
    grid = Grid((-0.5, -1.5), 0.04, (115, 76))
    ordinary, _ = body_samples(BOUNDS, "left", LatticeParams(headings=96, dx_samples=9, dy_samples=5))
    walks = 0
    for _ in range(25):
        p = np.array([0.0, -0.095, rng.uniform(-0.5, 0.5)])
        side, poses = "left", [p]
        for _ in range(int(rng.integers(8, 15))):
            q = ordinary if side == "left" else ordinary * np.array([1.0, -1.0, -1.0])
            q = q[rules.valid(side, q)]
            P = np.array([compose(p, qi) for qi in q])
            P = P[~rect_polygon_overlaps(P, FOOT.half_extents, rp, CFG.margins.obstacle).any(axis=1)]
            if len(P) == 0:
                break
            p = P[int(np.argmax(P[:, 0] + 0.05 * rng.standard_normal(len(P))))]  # push on towards +x
            poses.append(p)
            side = "right" if side == "left" else "left"
        if len(poses) < 3:
            continue
        walks += 1
        goal = 0.5 * (poses[-1][:2] + poses[-2][:2])
        start = np.array([poses[0][:2]])
        raster = free_raster(grid, holes, FOOT.width / 2 + CFG.margins.obstacle, start)
        field = reach_field(raster, 0.5 * ext.d_1, ext.d_1, goal, 0.5 * ext.d_1, start)
        assert field.lookup(start[:, 0], start[:, 1])[0] <= (len(poses) - 1) * field.per_step
    assert walks >= 15


def test_batched_expansion_keeps_the_fewest_steps() -> None:
    """Expanding states in batches (one vectorized pass) and one at a time give the same fewest step count."""
    scene = stance_scene((0.75, 0.0, 0.0), [{"type": "circle_hole", "x": 0.38, "y": -0.05, "radius": 0.08}])
    counts = []
    for batch in (1, 16):
        params = SearchParams(
            lattice=SMALL,
            guide=0.0,
            epsilon=1.0,
            anytime=False,
            padding=0.3,
            batch=batch,
            max_expansions=10**6,
            time_budget=120.0,
        )
        r = FootstepSearch(BOUNDS, CFG.margins, params).search(scene)
        assert r.status == "found" and r.epsilon == 1.0
        counts.append(len(r.footsteps))
    assert counts[0] == counts[1]


def test_cell_classes_agree_with_the_exact_checks(default: FootstepSearch) -> None:
    """A cell called free (or blocked) for every heading from its centre's distance is so by the exact check of
    the sole at each of the 48 headings; the cells left to the exact check are the ones near an edge."""
    from stepopt.geometry.sat import rect_polygon_overlaps

    scene = every_kind_scene()
    problem = default.problem(scene)
    rng = np.random.default_rng(11)
    x = rng.uniform(0.2, 2.0, 3000)
    y = rng.uniform(-1.0, 1.2, 3000)
    ix = np.rint(x / problem.h).astype(np.int64) - problem.i0
    iy = np.rint(y / problem.h).astype(np.int64) - problem.j0
    problem._fill(ix, iy, np.zeros_like(ix))
    state = problem.cell_state[ix, iy]
    seen = {int(c): int((state == c).sum()) for c in (1, 2, 3)}
    assert min(seen.values()) > 50, seen
    sure = np.nonzero(state != 3)[0]
    K = problem.K
    xs, ys = (ix[sure] + problem.i0) * problem.h, (iy[sure] + problem.j0) * problem.h
    P = np.column_stack([np.repeat(xs, K), np.repeat(ys, K), np.tile(np.arange(K) * problem.dth, sure.size)])
    hit = rect_polygon_overlaps(P, problem.half, problem.holes, problem.m_hole).any(axis=1) | rect_polygon_overlaps(
        P, problem.half, problem.bars, problem.m_bar
    ).any(axis=1)
    want = np.repeat(state[sure] == 2, K)
    assert (hit == want).all()
    assert (
        problem.free[np.repeat(ix[sure], K), np.repeat(iy[sure], K), np.tile(np.arange(K), sure.size)]
        == np.where(want, 2, 1)
    ).all()


def test_closing_footprints_close_on_the_goal(default: FootstepSearch) -> None:
    """The guide's sources are real closings: from each footprint, the mirrored sole (one step) or the nominal
    goal stance (two steps) is a valid step whose stance is the goal."""
    rules = StepRules(BOUNDS, FOOT, 0.0)
    for goal in ((1.0, 0.5, 2.8), (-0.4, 0.2, -1.0)):
        scene = stance_scene(goal)
        problem = default.problem(scene)
        g = np.array(goal)
        checked = 0
        for si, P, cost in problem.closing_footprints(default.closing_steps()):
            sj = 1 - si
            side = ("left", "right")[sj]
            for p in P:
                if cost == 1:
                    nxt = np.array([2 * g[0] - p[0], 2 * g[1] - p[1], p[2] + 2 * wrap_angle(g[2] - p[2])])
                    a, b = p, nxt
                else:
                    sgn = 1.0 if sj == 0 else -1.0
                    nxt = compose(g, np.array([0.0, sgn * 0.5 * BOUNDS.width_nominal, 0.0]))
                    a, b = nxt, compose(g, np.array([0.0, -sgn * 0.5 * BOUNDS.width_nominal, 0.0]))
                q = relative_parameters(p, nxt[None]).reshape(3)
                assert rules.valid(side, q[None])[0], (cost, q)
                names = ("left", "right")
                steps = (
                    [Footstep(names[si], *a), Footstep(names[sj], *b)]
                    if cost == 1
                    else [Footstep(names[sj], *a), Footstep(names[si], *b)]
                )
                exy, eth = goal_error(steps, scene)
                assert exy < 1e-9 and eth < 1e-9
                checked += 1
        assert checked > 200


def test_the_region_covers_an_arm_beyond_the_padding(default: FootstepSearch) -> None:
    """A wall that the padded start-goal box cuts is covered with room to walk round it (up to the cap)."""
    wall = {"type": "polygon_hole", "vertices": [[1.0, -2.6], [1.3, -2.6], [1.3, 0.4], [1.0, 0.4]]}
    problem = default.problem(stance_scene((2.5, 0.0, 0.0), [wall]))
    p = default.params
    y_lo = problem.j0 * problem.h
    assert y_lo <= -2.6 - p.detour + problem.h
    far = {"type": "polygon_hole", "vertices": [[1.0, -9.0], [1.3, -9.0], [1.3, 0.4], [1.0, 0.4]]}
    problem = default.problem(stance_scene((2.5, 0.0, 0.0), [far]))
    assert problem.j0 * problem.h >= -0.095 - p.padding - p.max_extension - problem.h


# ------------------------------------------------------------------ unreachable
def test_an_enclosed_goal_is_unreachable_before_any_search(default: FootstepSearch) -> None:
    scene = load_scene(ROOT / "models/scenes/trap_enclosed_000.json")
    result = default.search(scene)
    assert result.status == "unreachable" and result.proof == "enclosed"
    assert result.expanded == 0 and not result.footsteps
    assert "no footstep sequence reaches it" in result.reason


def test_unreachable_when_the_lattice_is_exhausted(exact: FootstepSearch) -> None:
    """A goal inside a ring too thin for the relaxation to see, yet not crossable: every state explored, no path."""
    ring = [
        {"type": "circle_hole", "x": 0.9 + 0.34 * math.cos(a), "y": 0.34 * math.sin(a), "radius": 0.06}
        for a in np.linspace(0, 2 * math.pi, 24)[:-1]
    ]
    result = exact.search(stance_scene((0.9, 0.0, 0.0), ring))
    assert result.status == "unreachable" and result.proof == "lattice" and result.expanded > 1000
    assert "every lattice state" in result.reason


def test_a_wall_beyond_the_region_is_unreachable_only_within_it(default: FootstepSearch) -> None:
    """A wall longer than the search region: no path inside it, but the proof does not claim an enclosure."""
    wall = {"type": "polygon_hole", "vertices": [[1.0, -5.0], [1.6, -5.0], [1.6, 5.0], [1.0, 5.0]]}
    result = default.search(stance_scene((2.5, 0.0, 0.0), [wall]))
    assert result.status == "unreachable" and result.proof == "relaxed" and result.expanded == 0
    assert "within 1.5 m of the start and goal" in result.reason and "0.8 m of the obstacles" in result.reason


def test_relaxed_free_cells_hold_every_step_segment() -> None:
    """Two consecutive soles clear of small holes (one may sit between the feet): every point of the segment
    between their centres is in a free cell of the relaxed reachability (its dilation is what makes it a bound)."""
    from stepopt.geometry.sat import RoundedPolygons, rect_polygon_overlaps

    ext = StepExtents.from_bounds(BOUNDS)
    rules = StepRules(BOUNDS, FOOT, CFG.margins.feet)
    rng = np.random.default_rng(8)
    holes = [CircleHole(float(x), float(y), 0.04) for x, y in rng.uniform(-0.8, 0.8, (12, 2))]
    rp = RoundedPolygons.from_obstacles(holes)
    raster = free_raster(
        Grid((-1.2, -1.2), 0.04, (61, 61)), holes, FOOT.width / 2 + CFG.margins.obstacle, np.zeros((0, 2))
    )
    field = reach_field(raster, 0.5 * ext.d_1, ext.d_1, np.zeros(2), 0.2, np.zeros((0, 2)))
    ordinary, _ = body_samples(BOUNDS, "left", LatticeParams(headings=64, dx_samples=7, dy_samples=4))
    q = ordinary[rules.valid("left", ordinary)]
    P = np.column_stack([rng.uniform(-0.9, 0.9, (4000, 2)), rng.uniform(-math.pi, math.pi, 4000)])
    Q = q[rng.integers(len(q), size=4000)]
    P2 = np.array([compose(p, qq) for p, qq in zip(P, Q, strict=True)])
    clear = ~(
        rect_polygon_overlaps(P, FOOT.half_extents, rp, CFG.margins.obstacle).any(axis=1)
        | rect_polygon_overlaps(P2, FOOT.half_extents, rp, CFG.margins.obstacle).any(axis=1)
    )
    t = np.linspace(0.0, 1.0, 25)
    pts = P[clear, None, :2] + t[None, :, None] * (P2[clear, None, :2] - P[clear, None, :2])
    i, j = field.grid.cell(pts[..., 0].ravel(), pts[..., 1].ravel())
    assert clear.sum() > 500
    assert field.free[i, j].all()


def test_closings_end_on_the_goal_stance(default: FootstepSearch) -> None:
    """Every closing offered from states around the goal, whatever their heading, makes a stance at the goal."""
    goal = (0.6, 0.2, 2.5)
    scene = stance_scene(goal)
    problem = default.problem(scene)
    rng = np.random.default_rng(9)
    offered = 0
    for _ in range(1500):
        x, y = goal[0] + rng.uniform(-0.3, 0.3), goal[1] + rng.uniform(-0.3, 0.3)
        th = goal[2] + (math.pi if rng.random() < 0.5 else 0.0) + rng.uniform(-0.4, 0.4)  # facing it or away
        ix = int(round(x / problem.h)) - problem.i0
        iy = int(round(y / problem.h)) - problem.j0
        k = int(round(th / problem.dth)) % problem.K
        key = int(problem.encode(ix, iy, k, int(rng.integers(2)), 0, 0))
        si, pose, _, _ = problem.pose_of(key)
        for _, tail in problem.closings(key):
            soles = [pose] + [p for _, p in tail]
            steps = [Footstep(("left", "right")[s_], *p) for s_, p in tail]
            first = Footstep(("left", "right")[si], *pose)
            exy, eth = goal_error([first, *steps], scene) if len(tail) == 1 else goal_error(steps, scene)
            assert exy <= CFG.goal_tolerance_xy + 1e-9 and eth <= CFG.goal_tolerance_theta + 1e-9, soles
            offered += 1
    assert offered > 20


def test_hand_goals_are_refused(default: FootstepSearch) -> None:
    scene = stance_scene((1.0, 0.0, 0.0))
    with pytest.raises(SceneError, match="goal"):
        default.search(scene.with_goal(HandGoal((1.0, 0.0, 0.8))))


# ------------------------------------------------------------------ traps
@pytest.mark.parametrize("name", ["trap_u_wall_000", "trap_gap_wall_000", "trap_zigzag_000", "trap_bar_holes_000"])
def test_each_trap_kind_gets_a_verified_plan_to_the_goal(default: FootstepSearch, name: str) -> None:
    scene = load_scene(ROOT / "models/scenes" / f"{name}.json")
    result = default.search(scene)
    assert result.status == "found", result.reason
    steps = list(result.footsteps)
    ver = verify_plan(steps, scene, CFG, result.crossing_steps)
    assert ver.ok, ver.violations[:3]
    exy, eth = goal_error(steps, scene)
    assert exy <= CFG.goal_tolerance_xy and eth <= CFG.goal_tolerance_theta
    assert (len(result.crossings) > 0) == ("bar" in name)
    # the NLP's bar rules the verification leaves out: the stride is neither the first nor the last step,
    # and the steps beside it stay short
    support = scene.start_pose("right" if steps[0].side == "left" else "left")
    q = relative_parameters(support, np.array([f.pose for f in steps])).reshape(-1, 3)
    for _, j in result.crossings:
        assert 1 <= j <= len(steps) - 2
        assert q[j - 1, 0] <= CFG.bounds.dx_max_beside_bar + 1e-9 and q[j + 1, 0] <= CFG.bounds.dx_max_beside_bar + 1e-9


def test_the_moving_goal_switches_sides_of_the_hole(default: FootstepSearch) -> None:
    """The first and last goals behind the hole are reached round opposite sides of it."""
    trap = make_trap("moving_goal", 0)
    scene = trap.parsed()
    hole = scene.obstacles[0]
    from stepopt.scene import StanceGoal

    sides = []
    for g in (trap.goals[0], trap.goals[-1]):
        r = default.search(scene.with_goal(StanceGoal(g["x"], g["y"], g["theta"])))
        assert r.status == "found"
        P = np.array([f.pose for f in r.footsteps])
        start = 0.5 * (scene.left[:2] + scene.right[:2])
        axis = np.array([hole.x, hole.y]) - start
        # the side of the start-to-hole line on which the footprints pass the hole
        near = P[np.argmin(np.abs((P[:, :2] - start) @ axis / (axis @ axis) - 1.0))]
        sides.append(np.sign(axis[0] * (near[1] - start[1]) - axis[1] * (near[0] - start[0])))
    assert sides[0] == -sides[1]


def test_trap_generator_is_seeded_and_valid() -> None:
    """The same kind and seed give the same scene; every kind parses; enclosed ones say no path."""
    assert make_trap("u_wall", 3).scene == make_trap("u_wall", 3).scene
    assert make_trap("u_wall", 3).scene != make_trap("u_wall", 4).scene
    for kind in KINDS:
        trap = make_trap(kind, 1)
        trap.parsed()
        assert trap.reachable == (kind != "enclosed")
    assert len({t.name() for t in trap_suite(12, 5)}) == 12
    with pytest.raises(SceneError, match="kind"):
        make_trap("spiral", 0)


# ------------------------------------------------------------------ seed
def test_seed_is_the_search_plan_in_the_nlp_variables(default: FootstepSearch) -> None:
    """The seed's chain reproduces the plan; each stride has its footprints on one side of the bar before it
    and on the other from it on, in the planner's normal convention; an unreachable result seeds nothing."""
    from stepopt.errors import InfeasibleError
    from stepopt.footsteps.chain import chain_poses
    from stepopt.footsteps.seed import seed_from_search

    scene = load_scene(ROOT / "models/scenes/trap_bar_holes_000.json")
    result = default.search(scene)
    seed = seed_from_search(result, scene)
    assert seed.n == len(result.footsteps) and seed.x0.shape == (6 * seed.n,)
    assert np.allclose(chain_poses(seed.support, seed.q)[:, :2], seed.poses[:, :2])
    assert np.allclose(np.cos(chain_poses(seed.support, seed.q)[:, 2] - seed.poses[:, 2]), 1.0)
    assert seed.long_steps == tuple(j for _, j in result.crossings)
    (stride,) = seed.strides
    bar = scene.obstacles[stride.obstacle]
    a = np.array([bar.x0, bar.y0])
    d = np.array([bar.x1 - bar.x0, bar.y1 - bar.y0]) / bar.length
    side = np.sign((seed.poses[:, :2] - a) @ np.array([-d[1], d[0]]))
    assert (side == stride.sides).all() and stride.sides[0] == -stride.sides[-1]
    assert seed.beside_steps == (stride.step - 1, stride.step + 1)
    assert abs(wrap_angle(seed.goal_heading - scene.goal.theta)) < 1e-9
    with pytest.raises(InfeasibleError, match="no footstep sequence"):
        seed_from_search(default.search(load_scene(ROOT / "models/scenes/trap_enclosed_000.json")), scene)


# ------------------------------------------------------------------ guide and bars
def _guide_across_a_bar(crossable: bool | None):
    """The guide on 3 m × 3 m to a goal at x = 1 m facing +x, past a bar along y at x = 0.5 m from wall to
    wall (``None``: no bar)."""
    region = Grid((-1.5, -1.5), 0.04, (75, 75))
    holes = RoundedPolygons.from_arrays([])
    sources = np.array([[1.0, 0.0, 0.0, 0.0]])
    if crossable is None:
        return guide_field(region, holes, 0.09, sources)
    bars = GuideBars(
        np.array([[0.5, -3.0]]), np.array([[0.5, 3.0]]), np.array([0.03]), np.array([crossable]), 0.02, 0.09
    )
    return guide_field(region, holes, 0.09, sources, GuideParams(), bars)


def test_the_guide_crosses_a_bar_only_facing_it() -> None:
    """Over a bar only forward and facing it, one step dearer; a bar that may not be crossed is a wall."""
    plain, bar, wall = (_guide_across_a_bar(c) for c in (None, True, False))
    x, y = np.array([-0.5]), np.array([0.0])
    facing, along = np.array([0.0]), np.array([math.pi / 2])
    for th in (facing, along):
        assert bar.lookup(x, y, th)[0] >= plain.lookup(x, y, th)[0] + GuideParams().cross_cost - 1e-9
    assert math.isinf(wall.lookup(x, y, facing)[0])
    assert np.isfinite(wall.lookup(np.array([0.8]), y, facing)[0])  # the goal's side of the wall


def test_only_forward_moves_facing_a_bar_pass_over_it() -> None:
    """The moves over a bar's axis (segment crossing, ends padded), and which of them are refused."""
    from stepopt.footsteps.reach import BarFrames, _bar_moves

    bars = GuideBars(np.array([[0.0, -1.0]]), np.array([[0.0, 1.0]]), np.array([0.03]), np.array([True]), 0.02, 0.1)
    X, Y = np.array([-0.12, 0.12, -0.12, 0.12]), np.array([0.0, 0.0, 1.2, 1.2])
    u = np.array([[0], [0], [2], [2]], dtype=np.int32)  # the move into each cell comes from cell u (one heading)
    for phi, forward, refused in ((0.0, True, False), (0.4, True, False), (0.8, True, True), (0.0, False, True)):
        over, bad = _bar_moves(BarFrames.of(X, Y, bars), u, np.full((4, 1), phi), forward, 0.55)
        assert over[:, 0].tolist() == [False, True, False, False]  # 1.2 m up, the move passes beyond the end
        assert bad[:, 0].tolist() == [False, refused, False, False]
    wall = GuideBars(bars.a, bars.b, bars.radius, np.array([False]), 0.02, 0.1)
    assert _bar_moves(BarFrames.of(X, Y, wall), u, np.zeros((4, 1)), True, 0.55)[1][:, 0].tolist() == [
        False,
        True,
        False,
        False,
    ]


@pytest.mark.parametrize("index", [76, 85, 34])
def test_a_goal_behind_a_bar_needs_few_expansions(default: FootstepSearch, index: int) -> None:
    """Goals behind the robot past bars (random cold scenes whose lattice search took 2000–16000 expansions
    when the guide ignored bars, and 0.25–1.7 s): a bar-aware guide finds a plan in a few hundred."""
    from stepopt.bench.cold import random_scenes

    scene = random_scenes(index + 1)[index]
    problem = default.problem(scene)
    result = problem.run()
    assert result.status == "found"
    assert problem.expanded <= 600, problem.expanded
    assert verify_plan(list(result.footsteps), scene, CFG, result.crossing_steps).ok
