"""The footstep planner: chooses the step count, builds/caches NLPs, solves warm, verifies.

``FootstepPlanner.plan(scene, committed)`` is the one entry point. The first call
(or any call whose scene structure changed) plans cold: a stance path avoids the
obstacles, footsteps are laid along it and the fewest steps that reach the goal
are searched. Later calls with the same structure re-solve the same NLP with new
parameters from the previous primal/dual solution. Every returned plan passed
:func:`stepopt.planner.verify.verify_plan`; a failed or unverified warm solve
falls back to a cold IPOPT solve, and nothing unverified is returned.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass, field

import numpy as np

from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.initial import (
    StanceTrajectory,
    choose_first,
    lay_footsteps,
    trajectory,
)
from stepopt.footsteps.path import stance_path
from stepopt.footsteps.step import Footstep, Side, other_side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.se2 import compose, relative, wrap_angle
from stepopt.planner.cache import SolverCache
from stepopt.planner.config import PlannerConfig
from stepopt.planner.nlp import NlpLayout, pack_parameters
from stepopt.planner.plan import Plan, PlanCrossing, PlanStats
from stepopt.planner.solve import NlpSolvers, SolveResult
from stepopt.planner.verify import Verification, goal_error, verify_plan
from stepopt.scene import Scene, StanceGoal


@dataclass(frozen=True)
class Crossing:
    """A bar the plan steps over: obstacle index, line point ``a``, unit normal ``n``, radius [m],
    and the goal-side sign ``sg`` (the start side is ``-sg``)."""

    index: int
    a: np.ndarray
    n: np.ndarray
    radius: float
    sg: float


@dataclass
class WarmState:
    """Everything a warm replan reuses (the only state kept between calls)."""

    signature: tuple
    layout: NlpLayout
    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    sigmas: list[np.ndarray]
    crossing_steps: set[int]
    anchors: dict[int, tuple[np.ndarray, list[tuple[int, np.ndarray]]]] = field(default_factory=dict)
    final_heading: float = 0.0
    final_mid: np.ndarray = field(default_factory=lambda: np.zeros(2))


class FootstepPlanner:
    """Plans footsteps for stance goals; one instance per robot (it holds the warm start)."""

    def __init__(self, config: PlannerConfig | None = None, solvers: SolverCache | None = None) -> None:
        """``solvers``: a cache shared with other planners of the same config (default: a private one).

        Raises:
            ValueError: ``solvers`` was made for another configuration.
        """
        if solvers is not None and config is not None and solvers.config != config:
            raise ValueError("solvers: this SolverCache was built for another PlannerConfig")
        self.config = config or (solvers.config if solvers is not None else PlannerConfig())
        self._solvers = solvers if solvers is not None else SolverCache(self.config)
        self._warm: WarmState | None = None
        self.last_problem: tuple | None = None
        self._foot = FootSize()

    # ------------------------------------------------------------------ public
    def reset(self) -> None:
        """Forget the warm start (the next plan is cold)."""
        self._warm = None
        self.last_problem = None

    def wait_compiled(self) -> bool:
        """Block until the compiled solvers of the current plan's problem are in use (if asked for)."""
        if self._warm is None:
            return False
        return self._solvers_for(self._warm.layout, self._foot).wait_compiled()

    def resolve_last(self, solver: str = "ipopt") -> SolveResult:
        """Re-solve the last warm problem from the same primal start, without multipliers.

        This is the cold-start baseline of the benchmarks: same NLP, same parameters,
        same initial point, but no dual warm start (``solver`` ``"ipopt"`` or ``"sqp"``).
        """
        if self.last_problem is None:
            raise RuntimeError("no warm replan yet")
        solvers, P, lbx, ubx, x0 = self.last_problem
        return solvers.solve(solver, P, lbx, ubx, x0)

    def plan(self, scene: Scene, committed: list[Footstep] | None = None, min_steps: int | None = None) -> Plan:
        """Plan (or replan) footsteps from ``scene.start`` to the stance goal.

        Args:
            scene: A validated scene with a stance goal.
            committed: Steps already being executed (held fixed), the first ``k`` of the plan.
            min_steps: Plan at least this many steps (the paper fixes ``n``); by default the fewest
                steps that reach the goal are searched on a cold plan, and a replan keeps its count.

        Raises:
            SceneError: the request is not a footstep-planning request (hand goal, bad committed steps).
            InfeasibleError: no verified plan reaches the goal.
        """
        t0 = time.perf_counter()
        if not isinstance(scene.goal, StanceGoal):
            raise SceneError("goal", "hand goals need the whole-body planner; give a stance goal {x, y, theta}")
        committed = list(committed or [])
        self._check_request(scene, committed)
        if committed:
            first = committed[0].side
        elif scene.first:
            first = scene.first
        elif self._warm is not None:
            first = self._warm.layout.first  # keep the foot of the plan being replanned
        else:
            first = choose_first(scene.left, scene.right, scene.goal.pose)
        crossings, kept = self._classify_obstacles(scene)
        signature = self._signature(scene, first, crossings)
        counter = [0]
        if self._warm is not None and self._warm.signature == signature and len(committed) < self._warm.layout.n:
            plan = self._replan_warm(scene, committed, crossings, kept, counter, t0)
            if plan is not None:
                return plan
            plan = self._replan_reseeded(scene, committed, first, crossings, kept, signature, counter, t0)
            if plan is not None:
                return plan
        # Replanning keeps at least the current number of steps (a changing step count would
        # rebuild the NLP and make the robot's plan jump); a fresh plan searches the fewest.
        keep = (self._warm.layout.n - len(committed)
                if self._warm is not None and self._warm.signature == signature else None)
        if min_steps is not None:
            keep = max(keep or 0, min_steps - len(committed))
        return self._plan_cold(scene, committed, first, crossings, kept, signature, counter, t0, keep)

    # ------------------------------------------------------------ validation
    def _check_request(self, scene: Scene, committed: list[Footstep]) -> None:
        goal = scene.goal.pose  # type: ignore[union-attr]
        mid = 0.5 * (scene.left[:2] + scene.right[:2])
        dist = float(np.linalg.norm(goal[:2] - mid))
        if dist > self.config.max_goal_distance:
            raise InfeasibleError(
                f"goal is {dist:.1f} m from the start stance; the planner plans at most "
                f"{self.config.max_goal_distance} m (PlannerConfig.max_goal_distance): give an intermediate goal")
        b = self.config.bounds
        for k, o in enumerate(scene.obstacles):
            depth = _depth_inside(o, goal[:2])
            if not isinstance(o, Bar) and depth > 0.5 * b.width_max:
                raise InfeasibleError(
                    f"goal stance centre lies {depth:.2f} m inside obstacles[{k}] ({o.kind}); "
                    f"no stance can straddle it: move the goal out of the obstacle")
        if len(committed) >= self.config.max_steps:
            raise SceneError("committed", f"{len(committed)} committed steps; at most {self.config.max_steps - 1}")
        side = committed[0].side if committed else None
        for i, c in enumerate(committed):
            if c.side != side:
                raise SceneError(f"committed[{i}].side", f"expected {side}: committed steps alternate feet")
            side = other_side(c.side)

    def _classify_obstacles(self, scene: Scene) -> tuple[list[Crossing], list[int]]:
        """Bars across the way from start to goal are stepped over; everything else is kept away."""
        goal = scene.goal.pose  # type: ignore[union-attr]
        mid = 0.5 * (scene.left[:2] + scene.right[:2])
        crossings: list[Crossing] = []
        kept: list[int] = []
        from shapely.geometry import LineString
        line = LineString([mid, goal[:2]])
        for k, o in enumerate(scene.obstacles):
            if isinstance(o, Bar) and line.intersects(o.ground_shape()):
                a = np.array([o.x0, o.y0])
                d = np.array([o.x1 - o.x0, o.y1 - o.y0]) / o.length
                n = np.array([-d[1], d[0]])
                sg = 1.0 if float(n @ (goal[:2] - a)) > 0 else -1.0
                crossings.append(Crossing(k, a, n, o.radius, sg))
            else:
                kept.append(k)
        return crossings, kept

    def _signature(self, scene: Scene, first: Side, crossings: list[Crossing]) -> tuple:
        return (
            tuple(np.round(scene.left, 9)), tuple(np.round(scene.right, 9)), scene.foot, first,
            tuple(type(o).__name__ + str(len(o.rounded_polygon()[0])) for o in scene.obstacles),
            tuple(c.index for c in crossings),
        )

    # --------------------------------------------------------------- helpers
    def _solvers_for(self, layout: NlpLayout, foot: FootSize) -> NlpSolvers:
        return self._solvers.get(layout, foot)

    def _bounds(self, layout: NlpLayout, crossing_steps: set[int], q_committed: np.ndarray,
                pinned: bool = False) -> tuple[np.ndarray, np.ndarray]:
        lo, hi = [], []
        for i, s in enumerate(layout.sides()):
            a, b = self.config.bounds.box(s, crossing=i in crossing_steps)
            lo.append(a)
            hi.append(b)
        lbx, ubx = np.concatenate(lo), np.concatenate(hi)
        # Stepping over a bar: the feet come together before the stride (step j-1 lands beside
        # j-2) and after it (step j+1 lands beside j), so no swing foot travels two strides.
        for j in crossing_steps:
            for i in self._beside_bar_steps(j, pinned):
                if 0 <= i < layout.n:
                    ubx[3 * i] = min(ubx[3 * i], self.config.bounds.dx_max_beside_bar)
        k = q_committed.size
        lbx[:k] = ubx[:k] = q_committed
        inf = np.full(3 * layout.n, np.inf)
        return np.concatenate([lbx, -inf]), np.concatenate([ubx, inf])

    @staticmethod
    def _beside_bar_steps(j: int, pinned: bool) -> tuple[int, ...]:
        """Steps held beside their support around the stride ``j`` over a bar: the one before and
        the one after; once the crossing is pinned to a moving bar (Algorithm 1) only the one
        after, or a bar moved forward would leave the approach no room."""
        return (j + 1,) if pinned else (j - 1, j + 1)

    def _parameters(self, layout: NlpLayout, scene: Scene, support: np.ndarray, goal_th: float,
                    kept: list[int], crossings: list[Crossing], sigmas: list[np.ndarray],
                    pin_targets: list[np.ndarray]) -> np.ndarray:
        g = scene.goal.pose  # type: ignore[union-attr]
        polys = [scene.obstacles[k].rounded_polygon() for k in kept]
        bars = [(c.a, c.n, c.radius, s) for c, s in zip(crossings, sigmas, strict=True)]
        return pack_parameters(layout, support, np.array([g[0], g[1], goal_th]), polys, bars, pin_targets)

    def _footsteps(self, layout: NlpLayout, x: np.ndarray) -> list[Footstep]:
        n = layout.n
        poses = np.asarray(x[3 * n:]).reshape(n, 3)
        return [Footstep(s, float(p[0]), float(p[1]), float(p[2])) for s, p in zip(layout.sides(), poses)]

    def _check(self, scene: Scene, layout: NlpLayout, res: SolveResult, crossing_steps: set[int]
               ) -> tuple[list[Footstep], Verification, float, float]:
        steps = self._footsteps(layout, res.x)
        ver = verify_plan(steps, scene, self.config, crossing_steps)
        exy, eth = goal_error(steps, scene)
        return steps, ver, exy, eth

    def _reached(self, exy: float, eth: float, slack: float = 1.0) -> bool:
        """Goal reached within ``slack`` × the tolerances."""
        return (exy <= slack * self.config.goal_tolerance_xy
                and eth <= slack * self.config.goal_tolerance_theta)

    def _order(self, warm: bool) -> list[str]:
        s = self.config.solver
        if s == "ipopt":
            return ["ipopt"]
        if s == "sqp":
            return ["sqp"]
        return ["sqp", "ipopt"]

    # ---------------------------------------------------------------- warm
    def _replan_warm(self, scene: Scene, committed: list[Footstep], crossings: list[Crossing],
                     kept: list[int], counter: list[int], t0: float) -> Plan | None:
        w = self._warm
        assert w is not None
        layout = w.layout
        first = layout.first
        support = scene.start_pose(other_side(first))
        k = len(committed)
        x0 = w.x.copy()
        q_c = np.zeros(0)
        if k:
            cposes = np.array([c.pose for c in committed])
            q_c = relative_parameters(support, cposes)
            x0[:3 * k] = q_c
            x0[3 * layout.n: 3 * layout.n + 3 * k] = cposes.reshape(-1)
        # Algorithm 1: steps that cross a bar follow it: x = T_y ⊕ T_{y0}⁻¹ ⊕ x0.
        pinned: list[tuple[int, int]] = []
        targets: list[np.ndarray] = []
        for ci, c in enumerate(crossings):
            if c.index not in w.anchors:
                continue
            bar_pose0, rel_steps = w.anchors[c.index]
            bar_pose = scene.obstacles[c.index].pose  # type: ignore[union-attr]
            for step, rel in rel_steps:
                if step >= k:
                    pinned.append((step, ci))
                    targets.append(compose(bar_pose, rel))
        playout = NlpLayout(layout.n, first, layout.polygons, layout.n_bars, tuple(pinned), layout.long_steps)
        goal_th = w.final_heading + wrap_angle(scene.goal.pose[2] - w.final_heading)  # type: ignore[union-attr]
        if self.config.deform_warm_start:
            x0 = self._deformed(x0, layout.n, k, support, scene.goal.pose[:2] - w.final_mid,  # type: ignore[union-attr]
                                goal_th - w.final_heading)
        P = self._parameters(playout, scene, support, goal_th, kept, crossings, w.sigmas, targets)
        lbx, ubx = self._bounds(playout, w.crossing_steps, q_c, pinned=bool(pinned))
        solvers = self._solvers_for(playout, scene.foot)
        lam_g = w.lam_g
        ng = solvers.nlp.lbg.size
        lam_g = np.concatenate([lam_g, np.zeros(max(0, ng - lam_g.size))])[:ng]
        self.last_problem = (solvers, P, lbx, ubx, x0)
        # SQP from the previous primal and dual solution; if its first QP is degenerate, SQP from
        # the primal solution alone; then IPOPT warm.
        attempts = [(name, True) for name in self._order(True)]
        if attempts and attempts[0][0] == "sqp":
            attempts.insert(1, ("sqp", False))
        for name, duals in attempts:
            counter[0] += 1
            res = solvers.solve(name, P, lbx, ubx, x0, w.lam_x if duals else None, lam_g if duals else None)
            res.warm = True
            if not res.success:
                continue
            steps, ver, exy, eth = self._check(scene, playout, res, w.crossing_steps)
            if ver.ok and self._reached(exy, eth):
                self._store(w.signature, playout, res, w.sigmas, w.crossing_steps, w.anchors, steps, scene.foot)
                return self._make_plan(scene, steps, res, ver, exy, eth, k, crossings, w.sigmas,
                                       counter, t0)
            if ver.ok:
                break  # converged to a local minimum short of the goal: another solver from here won't help
        return None

    def _replan_reseeded(self, scene: Scene, committed: list[Footstep], first: Side,
                         crossings: list[Crossing], kept: list[int], signature: tuple, counter: list[int],
                         t0: float) -> Plan | None:
        """A warm solve that failed or got stuck: solve the same-size NLP from a fresh laid sequence."""
        w = self._warm
        assert w is not None
        if w.anchors:
            return None  # a bar crossing is anchored (Algorithm 1): re-plan it from scratch
        k = len(committed)
        support, traj, goal_th, q_c, next_side = self._cold_setup(scene, committed, first, kept)
        failures: list[str] = []
        r = self._solve_cold(scene, w.layout.n, k, committed, q_c, next_side, first, support, traj, goal_th,
                             w.layout.polygons, kept, crossings, counter, failures)
        if r is None or not r[5]:
            return None
        layout, res, steps, exy, eth, _, ver, sigmas, crossing_steps = r
        self._store(signature, layout, res, sigmas, crossing_steps, w.anchors, steps, scene.foot)
        return self._make_plan(scene, steps, res, ver, exy, eth, k, crossings, sigmas, counter, t0)

    def _cold_setup(self, scene: Scene, committed: list[Footstep], first: Side, kept: list[int]):
        """Support pose, stance trajectory, unwrapped goal heading, committed q and the next foot."""
        support = scene.start_pose(other_side(first))
        feet = {"left": scene.left, "right": scene.right}
        for c in committed:
            feet[c.side] = c.pose
        next_side = other_side(committed[-1].side) if committed else first
        mid = 0.5 * (feet["left"][:2] + feet["right"][:2])
        th_mid = feet["right"][2] + 0.5 * wrap_angle(feet["left"][2] - feet["right"][2])
        goal = scene.goal.pose  # type: ignore[union-attr]
        goal_th = th_mid + wrap_angle(goal[2] - th_mid)
        path = stance_path(mid, goal, [scene.obstacles[i] for i in kept])
        traj, n_est = trajectory(path, th_mid, goal_th, self.config.bounds)
        q_c = relative_parameters(support, np.array([c.pose for c in committed])) if committed else np.zeros(0)
        self._n_est = n_est
        return support, traj, goal_th, q_c, next_side

    @staticmethod
    def _deformed(x: np.ndarray, n: int, k: int, support: np.ndarray, dxy: np.ndarray, dth: float
                  ) -> np.ndarray:
        """Elastic-band warm start: spread the goal displacement along the free steps.

        ``p_i ← p_i + w_i (Δx, Δy, Δθ)`` with ``w_i = (i - k + 1)/(n - k)`` for the
        uncommitted steps ``i ≥ k``, then ``q`` recomputed from the chain so the lifted
        poses and the links agree. The multipliers are kept as they are.
        """
        if n <= k:
            return x
        poses = x[3 * n:].reshape(n, 3).copy()
        w = np.clip((np.arange(n) - k + 1) / (n - k), 0.0, 1.0)
        poses[:, 0] += w * dxy[0]
        poses[:, 1] += w * dxy[1]
        poses[:, 2] += w * dth
        q = relative_parameters(support, poses)
        # keep the unwrapped relative angles of the chain (relative() wraps them)
        return np.concatenate([q, poses.reshape(-1)])

    # ---------------------------------------------------------------- cold
    def _plan_cold(self, scene: Scene, committed: list[Footstep], first: Side, crossings: list[Crossing],
                   kept: list[int], signature: tuple, counter: list[int], t0: float,
                   min_steps: int | None = None) -> Plan:
        cfg = self.config
        k = len(committed)
        support, traj, goal_th, q_c, next_side = self._cold_setup(scene, committed, first, kept)
        n_est = self._n_est
        polygons = tuple(len(scene.obstacles[i].rounded_polygon()[0]) for i in kept)

        failures: list[str] = []
        tried: dict[int, tuple | None] = {}

        def attempt(m: int) -> tuple | None:
            if m in tried:
                return tried[m]
            out = self._solve_cold(scene, m, k, committed, q_c, next_side, first, support, traj,
                                   goal_th, polygons, kept, crossings, counter, failures)
            tried[m] = out
            return out

        # Fewest steps: from the lower estimate upwards (success is not monotonic in n, as every
        # size starts from its own laid sequence), then geometrically.
        n0 = max(n_est, 2) if min_steps is None else max(min_steps, 2)
        candidates = list(range(n0, n0 + 6))
        while candidates[-1] < cfg.max_steps:
            candidates.append(min(cfg.max_steps, int(math.ceil(candidates[-1] * 1.4))))
        best_m = None
        best_err = float("inf")
        for i, m in enumerate(candidates):
            r = attempt(m + k)
            if r is not None and r[5]:
                best_m = m
                break
            err = r[3] if r is not None else float("inf")
            if i >= 6 and not err < 0.8 * best_err:
                break  # more steps no longer bring the stance closer: the goal is blocked
            best_err = min(best_err, err)
        # The estimate is not a strict lower bound: try fewer while it still works.
        while best_m is not None and best_m > 1 and min_steps is None:
            r = attempt(best_m - 1 + k)
            if r is None or not r[5]:
                break
            best_m -= 1
        if best_m is None:
            reached = [v for v in tried.values() if v is not None]
            if reached:
                r = min(reached, key=lambda v: v[3])
                raise InfeasibleError(
                    f"goal not reachable with up to {max(tried) - k} steps: the best verified plan ends "
                    f"{r[3]:.3f} m / {r[4]:.3f} rad from the goal (obstacles or step bounds block it)")
            raise InfeasibleError("no verified plan found: " + ("; ".join(failures[-3:]) or "solver failed"))
        layout, res, steps, exy, eth, _, ver, sigmas, crossing_steps = tried[best_m + k]  # type: ignore[misc]
        anchors = self._anchors(scene, crossings, sigmas, steps)
        self._store(signature, layout, res, sigmas, crossing_steps, anchors, steps, scene.foot)
        return self._make_plan(scene, steps, res, ver, exy, eth, k, crossings, sigmas, counter, t0)

    def _solve_cold(self, scene: Scene, n: int, k: int, committed: list[Footstep], q_c: np.ndarray,
                    next_side: Side, first: Side, support: np.ndarray, traj: StanceTrajectory,
                    goal_th: float, polygons: tuple[int, ...], kept: list[int], crossings: list[Crossing],
                    counter: list[int], failures: list[str]) -> tuple | None:
        cfg = self.config
        laid = lay_footsteps(traj, n - k, next_side, cfg.bounds.width_nominal)
        poses = np.vstack([np.array([c.pose for c in committed]).reshape(-1, 3), laid])
        sigmas, crossing_steps, poses = self._assign_sides(scene, crossings, poses, k)
        layout = NlpLayout(n, first, polygons, len(crossings), (), tuple(sorted(crossing_steps)))
        q0 = relative_parameters(support, poses)
        x0 = np.concatenate([q0, poses.reshape(-1)])
        P = self._parameters(layout, scene, support, goal_th, kept, crossings, sigmas, [])
        lbx, ubx = self._bounds(layout, crossing_steps, q_c)
        solvers = self._solvers_for(layout, scene.foot)
        for name in self._order(False):
            counter[0] += 1
            res = solvers.solve(name, P, lbx, ubx, x0)
            if not res.success:
                failures.append(f"{name} {res.status} with {n} steps")
                continue
            steps, ver, exy, eth = self._check(scene, layout, res, crossing_steps)
            if not ver.ok:
                failures.append(f"{name} plan with {n} steps failed verification: {ver.violations[0]}")
                continue
            # A fresh plan must reach the goal with room to spare (a quarter of the tolerance),
            # so that the next replanning, with the goal moved a little, is not at the edge.
            return layout, res, steps, exy, eth, self._reached(exy, eth, 0.25), ver, sigmas, crossing_steps
        return None

    def _assign_sides(self, scene: Scene, crossings: list[Crossing], poses: np.ndarray, k: int
                      ) -> tuple[list[np.ndarray], set[int], np.ndarray]:
        """Decide which steps land before and after each crossed bar; push laid steps off the bar."""
        n = len(poses)
        sigmas: list[np.ndarray] = []
        crossing_steps: set[int] = set()
        a_half = 0.5 * scene.foot.length
        poses = poses.copy()
        for c in crossings:
            side = np.sign((poses[:, :2] - c.a) @ c.n)
            after = np.nonzero(side == c.sg)[0]
            j = int(after[0]) if after.size else n - 2
            j = min(max(j, k, 1), n - 2) if n >= 3 else max(n - 1, k)
            sig = np.where(np.arange(n) < j, -c.sg, c.sg)
            clear = c.radius + self.config.margins.bar + a_half + 0.02
            for i in range(k, n):
                s = float((poses[i, :2] - c.a) @ c.n) * sig[i]
                if s < clear:
                    poses[i, :2] += (clear - s) * sig[i] * c.n
            sigmas.append(sig.astype(float))
            crossing_steps.add(j)
        return sigmas, crossing_steps, poses

    def _anchors(self, scene: Scene, crossings: list[Crossing], sigmas: list[np.ndarray],
                 steps: list[Footstep]) -> dict:
        """Algorithm 1's ``x0`` and ``y0``: crossing steps in the bar frame at plan time."""
        out = {}
        for c, sig in zip(crossings, sigmas, strict=True):
            j = int(np.argmax(sig == c.sg))
            pair = [i for i in (j - 1, j) if 0 <= i < len(steps)]
            bar_pose = scene.obstacles[c.index].pose  # type: ignore[union-attr]
            out[c.index] = (bar_pose, [(i, relative(bar_pose, steps[i].pose)) for i in pair])
        return out

    def _store(self, signature: tuple, layout: NlpLayout, res: SolveResult, sigmas: list[np.ndarray],
               crossing_steps: set[int], anchors: dict, steps: list[Footstep], foot: FootSize) -> None:
        self._foot = foot
        self._solvers_for(layout, foot).request_compiled()
        base = NlpLayout(layout.n, layout.first, layout.polygons, layout.n_bars, (), layout.long_steps)
        th = steps[-1].theta if len(steps) < 2 else steps[-2].theta + 0.5 * wrap_angle(
            steps[-1].theta - steps[-2].theta)
        mid = 0.5 * (steps[-1].pose[:2] + (steps[-2].pose[:2] if len(steps) > 1 else steps[-1].pose[:2]))
        converged = res.status in ("Solve_Succeeded", "Solved_To_Acceptable_Level")
        # Multipliers of a run stopped at its iteration limit are not trusted for the next warm start.
        lam_x, lam_g = (res.lam_x, res.lam_g) if converged else (np.zeros_like(res.lam_x), np.zeros_like(res.lam_g))
        self._warm = WarmState(signature, base, res.x, lam_x, lam_g, sigmas, crossing_steps,
                               anchors, th, mid)

    def _make_plan(self, scene: Scene, steps: list[Footstep], res: SolveResult, ver: Verification,
                   exy: float, eth: float, k: int, crossings: list[Crossing], sigmas: list[np.ndarray],
                   counter: list[int], t0: float) -> Plan:
        stats = PlanStats(
            solve_ms=res.solve_ms, total_ms=1e3 * (time.perf_counter() - t0), iterations=res.iterations,
            solver=res.solver, status=res.status, warm=res.warm, verified=ver.ok, cost=res.f,
            solves=counter[0],
        )
        cross = []
        for c, sig in zip(crossings, sigmas, strict=True):
            j = int(np.argmax(sig == c.sg))
            cross.append(PlanCrossing(c.index, (j - 1, j)))
        return Plan(tuple(steps), scene.foot, stats, exy, eth, k, tuple(cross),
                    ver.min_feet_distance, ver.min_obstacle_distance)


def _depth_inside(obstacle, point: np.ndarray) -> float:
    """How deep [m] a point lies inside an obstacle's ground region (≤ 0 outside)."""
    from shapely.geometry import Point

    core = obstacle.ground_shape()
    pt = Point(point)
    if core.geom_type == "Polygon":
        return float(core.exterior.distance(pt)) if core.contains(pt) else -float(core.distance(pt))
    return obstacle.ground_radius - float(core.distance(pt))
