"""The footstep planner: formulate → seed → solve and verify → plan, on prebuilt NLPs.

``FootstepPlanner.plan(scene, committed)`` is the one entry point:

- **warm** (a :class:`WarmStart` of the same structure exists: same start support, first
  foot, sole, crossed bars): the previous solution is the seed (Algorithm 1 pins the steps
  beside a moved bar), the same NLP is re-solved with the previous multipliers;
- **cold** (or when the warm solve fails or stops short of the goal): footsteps are laid along
  a stance path and the fewest steps that reach the goal are searched — with the *same*
  NLP, since the active step count is a parameter of the capacity (no NLP is built while a
  robot walks).

Every returned plan passed every term's exact check; each call has a time budget
(``config.timeout_ms`` for replans, ``config.cold_timeout_ms`` for cold plans): past it the
best verified plan reaching the goal is returned, or :class:`~stepopt.errors.PlanningTimeout`
is raised (the caller keeps its previous plan).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.crossing import Anchor, anchor
from stepopt.footsteps.initial import fewest_steps
from stepopt.footsteps.step import Footstep, Side
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.se2 import midpose
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.solver import Solver
from stepopt.nlp.term import Term
from stepopt.nlp.terms import FeetSeparation, ObstacleSeparation
from stepopt.planner.attempt import Attempt, initial_point, solve_and_verify
from stepopt.planner.call import Call
from stepopt.planner.config import PlannerConfig
from stepopt.planner.formulate import Request, extended, formulation, request_of, with_crossings
from stepopt.planner.global_seed import GlobalSeeder
from stepopt.planner.plan import Plan, PlanCrossing, PlanStats
from stepopt.planner.seed import blocked_pins, cold_seed, pins_of, relaid_seed, stance_prior, warm_seed
from stepopt.planner.solvers import ProblemSolvers, SolverCache
from stepopt.planner.stepcount import NOTHING_VERIFIED, search_step_count
from stepopt.planner.terms import default_terms
from stepopt.planner.verify import committed_clearance
from stepopt.scene import Scene

GLOBAL_MIN_MS = 100.0
"""[ms] The global search runs after the local seeds failed only when this much of the budget is left."""
GLOBAL_SHARE = 0.6
"""Share of the budget left that the global search may take (the NLP from its seed takes the rest)."""
GIVE_UP_UNVERIFIED = 2
"""A cold search whose first this many counts give no verified plan goes to the global search (the stance-path
seed fails whatever the count)."""
GIVE_UP_UNVERIFIED_USER_TERMS = 3
"""... when the planner has terms of its user's: the search sees only the scene's geometry (its plan may break
those terms), so the local seeds are given one count more."""
STALL_COUNTS = 3
"""A cold plan's step-count ascent hands over to the global search when this many counts in a row did not
reach the goal nor come 20 % closer to it (local minima short of it, or turned too little; see
:func:`search_step_count`); if the search finds nothing, the whole ascent runs after all."""
STALL_TURN_WEIGHT = 0.25
"""[m/rad] The heading error's weight in the distance to the goal that the stall rule watches."""
IPOPT_FALLBACK_MS = 300.0
"""[ms] A cold search where the SQP verified nothing runs again with IPOPT when this much budget is left."""


@dataclass
class WarmStart:
    """What a replan starts from (the only state kept between calls).

    Attributes:
        structure: What must match for a warm replan: start feet, sole, first foot, crossed bars.
        formulation: The last solve's formulation (its capacity, step count, slots).
        x: Its primal solution (6N); ``lam_x``, ``lam_g``: its multipliers.
        anchors: Algorithm 1's anchors of the crossed bars.
        plan: The plan returned.
        searched: The plan came from the global search, whose bar crossings replans keep.
    """

    structure: tuple
    formulation: Formulation
    x: NDArray[np.float64]
    lam_x: NDArray[np.float64]
    lam_g: NDArray[np.float64]
    anchors: tuple[Anchor, ...] = ()
    plan: Plan | None = None
    searched: bool = False

    @property
    def n(self) -> int:
        return self.formulation.n

    @property
    def final_pose(self) -> NDArray[np.float64]:
        """Final stance ``(x, y, θ)`` of the warm solution (heading unwrapped as solved)."""
        f = self.formulation
        P = f.poses_of(self.x)
        prev = P[f.n - 2] if f.n >= 2 else f.support
        return midpose(P[f.n - 1], prev)


def structure_of(scene: Scene, first: Side, req: Request) -> tuple:
    """What fixes a warm start's meaning: start feet, sole, first foot, crossed bars."""
    return (
        tuple(np.round(scene.left, 9)),
        tuple(np.round(scene.right, 9)),
        scene.foot,
        first,
        tuple(c.obstacle for c in req.crossed),
    )


class FootstepPlanner:
    """Plans footsteps for stance goals; one instance per robot (it holds the warm start).

    Args:
        config: Planner parameters.
        solvers: A solver cache shared with other planners of the same config (default: a private one).
        terms: The NLP's terms (default :func:`~stepopt.nlp.terms.default_terms`); add your own
            (``default_terms(config) + [FacePoint(p)]``): they are built, compiled, warm-started and
            verified like the built-in ones.

    Raises:
        ValueError: ``solvers`` was made for another configuration.
    """

    def __init__(
        self,
        config: PlannerConfig | None = None,
        solvers: SolverCache | None = None,
        terms: Sequence[Term] | None = None,
    ) -> None:
        if solvers is not None and config is not None and solvers.config != config:
            raise ValueError("solvers: this SolverCache was built for another PlannerConfig")
        self.config = config or (solvers.config if solvers is not None else PlannerConfig())
        self.solvers = solvers if solvers is not None else SolverCache(self.config)
        self.terms: tuple[Term, ...] = tuple(terms) if terms is not None else tuple(default_terms(self.config))
        self.warm_start: WarmStart | None = None
        self._request: Request | None = None  # the last call's (its obstacle pieces are reused)
        self._by_cap: dict[Capacity, ProblemSolvers] = {}
        self._global = GlobalSeeder(self.config)
        stock = tuple(t.key() for t in default_terms(self.config))
        self._give_up = (
            GIVE_UP_UNVERIFIED if tuple(t.key() for t in self.terms) == stock else GIVE_UP_UNVERIFIED_USER_TERMS
        )

    def prepare(self, progress: Callable[[str], None] | None = None) -> int:
        """Build and compile what planning needs (:meth:`SolverCache.prepare`) so that no call builds
        anything, and the global fallback's lattice and tables; returns how many NLPs were built."""
        built = self.solvers.prepare(self.terms, progress)
        if self.config.global_search:
            if progress is not None:
                progress("footstep search: lattice and tables")
            self._global.prepare()
        return built

    @property
    def global_seeder(self) -> GlobalSeeder:
        """The global fallback (:mod:`stepopt.planner.global_seed`; its ``runs`` count the searches)."""
        return self._global

    def reset(self) -> None:
        """Forget the warm start (the next plan is cold)."""
        self.warm_start = None

    # ------------------------------------------------------------------ public
    def plan(
        self,
        scene: Scene,
        committed: Sequence[Footstep] | None = None,
        min_steps: int | None = None,
        timeout_ms: float | None = None,
    ) -> Plan:
        """Plan (or replan) footsteps from ``scene``'s start to its stance goal.

        Args:
            scene: A validated scene with a stance goal.
            committed: Steps already being executed (held fixed), the first ``k`` of the plan.
            min_steps: Plan at least this many steps (the paper fixes ``n``); by default the fewest
                steps that reach the goal are searched on a cold plan, and a replan keeps its count.
            timeout_ms: Time budget of this call [ms] (default: the config's, warm or cold).

        Raises:
            SceneError: not a footstep request (hand goal, committed steps that do not alternate).
            InfeasibleError: no verified plan reaches the goal (the reason says why).
            PlanningTimeout: the budget ran out before a verified plan reached the goal.
        """
        t0 = time.perf_counter()
        w = self.warm_start
        req = request_of(
            scene, list(committed or []), self.config, w.formulation.sides[0] if w else None, self._request
        )
        self._request = req
        if w is not None and w.searched:  # keep the bars the global search chose to step over
            try:
                req = with_crossings(req, [b.obstacle for b in w.formulation.bars], self.config)
            except SceneError:
                pass  # a bar it crossed is gone: the straight line's crossings
        structure = structure_of(scene, req.first, req)
        warm = w is not None and w.structure == structure and req.k < w.n
        budget = (
            timeout_ms if timeout_ms is not None else (self.config.timeout_ms if warm else self.config.cold_timeout_ms)
        )
        call = Call(t0, t0 + 1e-3 * budget)
        # committed steps of a plan verified among these obstacles are checked only when the warm solve fails
        unchanged = warm and w is not None and w.formulation.scene.obstacles == scene.obstacles
        if not unchanged:
            self._check_committed(req)
        if warm:
            assert w is not None
            att = self._replan_warm(req, w, call, min_steps)
            if att is not None:
                return self._finish(req, structure, att, call, warm=True, searched=w.searched)
            if unchanged:
                self._check_committed(req)
        keep = None
        if warm and w is not None:
            keep = w.n - req.k
        if min_steps is not None:
            keep = max(keep or 0, min_steps - req.k)
        att, used = self._plan_cold(req, call, keep, exact=min_steps is not None)
        if used is not req:
            structure = structure_of(scene, used.first, used)
        return self._finish(used, structure, att, call, warm=False, searched=used is not req)

    # ------------------------------------------------------------------ stages
    def _check_committed(self, req: Request) -> None:
        """Refuse at once when a committed step violates an obstacle margin (an obstacle appeared or moved
        onto it): the step cannot be moved, so every solve would fail the exact check."""
        bad = committed_clearance(list(req.committed), req.scene, self.config) if req.committed else []
        if bad:
            raise InfeasibleError(
                "; ".join(bad) + ": a committed step cannot be moved: stop, or plan from the stance before it"
            )

    def _solvers(self, cap: Capacity, call: Call) -> ProblemSolvers:
        """The solvers of ``cap``; building them (an unprepared process) does not eat the call's budget."""
        solvers = self._by_cap.get(cap)
        if solvers is not None:
            return solvers
        t = time.perf_counter()
        solvers, built = self.solvers.get(self.terms, cap)
        self._by_cap[cap] = solvers
        if built:
            call.built += 1
            call.pause(t)
        return solvers

    def _solver(self, solvers: ProblemSolvers, call: Call, ipopt: bool = False) -> Solver:
        """The solver of this call: the real-time SQP, or IPOPT (``config.solver == "ipopt"``, or the
        cold fallback); building IPOPT's NLP counts as a build and does not eat the budget."""
        if not ipopt and self.config.solver != "ipopt":
            return solvers.rt
        if not solvers.ipopt_built:
            t = time.perf_counter()
            solvers.ipopt.build()
            call.built += 1
            call.pause(t)
        return solvers.ipopt

    def _solve(
        self,
        req: Request,
        f: Formulation,
        call: Call,
        lam_x: NDArray[np.float64] | None = None,
        lam_g: NDArray[np.float64] | None = None,
        share: float = 1.0,
        ipopt: bool = False,
    ) -> Attempt:
        """Solve and verify ``f`` from its poses, within ``share`` of the call's time left; if a step strays
        near an obstacle it was not given, refill its slots from the solution and solve once more."""
        solvers = self._solvers(f.cap, call)
        solver = self._solver(solvers, call, ipopt)
        x0 = initial_point(f)
        now = time.perf_counter()
        deadline = min(call.deadline, now + share * max(call.deadline - now, 0.0))
        att = solve_and_verify(solver, self.terms, f, solvers.layout.pack(f), x0, lam_x, lam_g, deadline)
        call.solves += 1
        if att.result.success and att.violations and _slot_miss(f, att, self.terms):
            f2 = _with_slots_from(f, f.poses_of(att.result.x)[: f.n], self.config, req)
            att = solve_and_verify(
                solver, self.terms, f2, solvers.layout.pack(f2), att.result.x, att.result.lam_x, None, call.deadline
            )
            call.solves += 1
        return att

    def _replan_warm(self, req: Request, w: WarmStart, call: Call, min_steps: int | None) -> Attempt | None:
        """The same NLP from the previous solution (primal and dual), then without the multipliers; when
        a verified solve stops short of the goal, one and then two more active steps, warm (the parked
        steps are there: the same NLP; past its capacity, the next class from the same poses: before, a
        plan at the capacity's last step went to the cold ascent, 25 ms instead of 9).

        None when an obstacle now covers a step Algorithm 1 pins beside a bar: no warm solve can move it,
        and the cold ascent lays the crossing afresh (``bench changes``: those replans took 10-37 ms with
        the two doomed warm solves first, 6-33 ms without)."""
        cfg, f0 = self.config, w.formulation
        if req.scene.obstacles != f0.scene.obstacles and blocked_pins(pins_of(req, w.anchors), req, cfg):
            call.tries.append("warm: an obstacle covers a pinned step")
            return None
        P = f0.poses_of(w.x)[: w.n]
        tol_xy, tol_th = cfg.goal_tolerance_xy, cfg.goal_tolerance_theta
        n0 = max(w.n, min_steps or 0)
        for n in range(n0, min(n0 + 3, cfg.plan_steps_max + 1)):
            # past the capacity: the next class, from the same poses (its multipliers belong to another layout)
            cap = f0.cap if n <= f0.cap.steps else cfg.capacity.for_steps(n, len(f0.bars))
            poses = extended(P, n, req.support)
            bar_sides = tuple(
                np.concatenate([b.sides[: w.n], np.full(max(n - w.n, 0), b.sides[w.n - 1])])[:n] for b in f0.bars
            )
            strides = tuple(b.step for b in f0.bars)
            seed, _x = warm_seed(
                req,
                cfg,
                poses,
                w.final_pose,
                bar_sides,
                strides,
                w.anchors,
                push=req.scene.obstacles != f0.scene.obstacles,
            )
            f = formulation(
                req, cfg, cap, n, seed.poses, seed.goal, seed.bar_sides, seed.strides, seed.pins, previous=f0
            )
            short = False
            for duals in (True, False) if cap == f0.cap else (False,):
                if call.left_ms() <= 0:
                    return None
                call.tries.append(("warm" if duals else "warm-primal") + (f" {n} steps" if n != w.n else ""))
                att = self._solve(
                    req, f, call, w.lam_x if duals else None, w.lam_g if duals else None, share=0.4 if duals else 0.5
                )
                if att.reached(tol_xy, tol_th):
                    return att
                if att.verified:
                    short = True  # a local minimum short of the goal: the multipliers are not the trouble
                    break
                if duals and att.result.status in NOT_THE_MULTIPLIERS:
                    break  # the same solve without them fails the same way: the cold plan gets the time
            if not short:
                return None
        return None

    def _plan_cold(self, req: Request, call: Call, keep: int | None, exact: bool) -> tuple[Attempt, Request]:
        """Lay footsteps along the stance path; the fewest steps that reach the goal (the same NLP for every
        count). When no count gives the SQP a verified plan (a poor seed: e.g. laid through a narrow
        passage), the search runs again with IPOPT if enough of the budget is left (``solver = "auto"``)."""
        cfg = self.config
        prior = stance_prior(req, cfg)
        tol_xy, tol_th = cfg.goal_tolerance_xy, cfg.goal_tolerance_theta
        # the global search follows a failed ascent only with time for it: else the whole ascent is the chance
        global_next = cfg.global_search and cfg.solver == "auto" and call.left_ms() >= 2 * GLOBAL_MIN_MS
        # every count's attempt, per solver: an ascent run again after a stall reuses the counts it tried
        tried: dict[tuple[bool, int], Attempt] = {}
        verified_by: dict[bool, dict[int, Attempt]] = {False: {}, True: {}}

        def search(ipopt: bool, stall: int | None = None) -> Attempt:
            done = verified_by[ipopt]

            def attempt(m: int) -> Attempt:
                if (ipopt, m) not in tried:
                    tried[ipopt, m] = solve(m)
                return tried[ipopt, m]

            def solve(m: int) -> Attempt:
                n = m + req.k
                cap = cfg.capacity.for_steps(n, len(req.crossed))
                above = min((k for k in done if k > m), default=None)
                if above is not None and not ipopt:
                    # fewer steps than a verified plan: its own path re-laid (it went round the obstacles)
                    P = done[above].formulation.poses_of(done[above].result.x)[: done[above].formulation.n]
                    seed = relaid_seed(req, cfg, prior.goal, P, n)
                    f = formulation(req, cfg, cap, n, seed.poses, seed.goal, seed.bar_sides, seed.strides)
                    att = self._solve(req, f, call)
                    if att.verified:
                        done[m] = att
                        return att
                below = max((k for k in done if k < m), default=None)
                near = done[below] if below is not None else None
                if near is not None and not req.crossed and not ipopt:
                    # a verified plan of fewer steps (the ascent's last: one step fewer, or as many fewer as it
                    # skipped): its poses, the new steps in place at its end, are a better seed than a fresh
                    # laid one (a few iterations instead of a cold solve)
                    P = near.formulation.poses_of(near.result.x)[: near.formulation.n]
                    f = formulation(req, cfg, cap, n, extended(P, n, req.support), prior.goal)
                    att = self._solve(req, f, call)
                    if att.verified:
                        done[m] = att
                        return att
                seed = cold_seed(req, cfg, prior, n)
                f = formulation(req, cfg, cap, n, seed.poses, seed.goal, seed.bar_sides, seed.strides)
                att = self._solve(req, f, call, ipopt=ipopt)
                if att.verified:
                    done[m] = att
                return att

            max_free = cfg.plan_steps_max - req.k
            lower = fewest_steps(req.stance, prior.goal, cfg.bounds)  # no plan does with fewer
            n0 = max(prior.estimate, 2) if keep is None else max(keep, 1)
            return search_step_count(
                attempt,
                n0,
                max_free,
                lambda a: a.reached(tol_xy, tol_th, cfg.fresh_plan_slack),
                lambda a: a.goal_error_xy if a.verified else math.inf,
                call.left_ms,
                fewer=not exact and keep is None,
                describe=lambda m, a: f"{m} steps: {a.why}",
                verified=lambda a: a.verified,
                acceptable=lambda a: a.reached(tol_xy, tol_th),
                budget_ms=1e3 * (call.deadline - call.t0),
                tried_before=list(call.tries),
                lower=lower,
                give_up=self._give_up if global_next and not ipopt else None,
                stall=stall,
                progress=lambda a: a.goal_error_xy + STALL_TURN_WEIGHT * a.goal_error_theta if a.verified else math.inf,
                short_by=lambda a: short_by(a, cfg),
            )

        stall = STALL_COUNTS if global_next and not exact and keep is None else None
        try:
            return search(ipopt=cfg.solver == "ipopt", stall=stall), req
        except InfeasibleError as exc:
            if cfg.solver != "auto" or call.left_ms() < GLOBAL_MIN_MS:
                if stall is None or exc.reason.startswith(NOTHING_VERIFIED):
                    raise
                return search(ipopt=False), req  # no time for the search: the whole ascent after all
            local = exc
        got = self._plan_global(req, call) if cfg.global_search else None  # raises InfeasibleError on a proof
        if got is not None:
            return got
        if stall is not None and not local.reason.startswith(NOTHING_VERIFIED):
            call.tries.append("ascent")
            try:
                return search(ipopt=False), req  # the whole ascent after all: more steps may still reach
            except InfeasibleError as exc:
                local = exc
        if local.reason.startswith(NOTHING_VERIFIED) and call.left_ms() >= IPOPT_FALLBACK_MS:
            call.tries.append("IPOPT")
            return search(ipopt=True), req  # the interior point copes with poor seeds
        raise local

    def _plan_global(self, req: Request, call: Call) -> tuple[Attempt, Request] | None:
        """The global fallback (:mod:`stepopt.planner.global_seed`): the lattice search's plan seeds the NLP."""
        cfg = self.config
        call.tries.append("search")
        seeded = self._global.seed(req, budget_s=GLOBAL_SHARE * 1e-3 * call.left_ms())
        if seeded is None:
            return None
        req2, seed = seeded
        n_max = cfg.plan_steps_max
        if seed.n > n_max:
            # the lattice's greedy plan is longer than the NLP holds: its path re-laid with the most steps
            call.tries.append(f"search plan of {seed.n - req.k} steps re-laid to {n_max - req.k}")
            seed = relaid_seed(req2, cfg, seed.goal, seed.poses, n_max)
        cap = cfg.capacity.for_steps(seed.n, len(req2.crossed))
        f = formulation(req2, cfg, cap, seed.n, seed.poses, seed.goal, seed.bar_sides, seed.strides)
        tol_xy, tol_th = cfg.goal_tolerance_xy, cfg.goal_tolerance_theta
        att = self._solve(req2, f, call)
        if not att.reached(tol_xy, tol_th) and call.left_ms() >= IPOPT_FALLBACK_MS:
            call.tries.append("search seed: IPOPT")
            att = self._solve(req2, f, call, ipopt=True)
        return (att, req2) if att.reached(tol_xy, tol_th) else None

    # ------------------------------------------------------------------ results
    def _finish(
        self, req: Request, structure: tuple, att: Attempt, call: Call, warm: bool, searched: bool = False
    ) -> Plan:
        f, res = att.formulation, att.result
        anchors = []
        for b in f.bars:
            bar = req.scene.obstacles[b.obstacle]
            if isinstance(bar, Bar):
                anchors.append(anchor(bar, b.obstacle, b.step, att.steps))
        stats = PlanStats(
            solve_ms=res.solve_ms,
            total_ms=1e3 * (time.perf_counter() - call.t0),
            iterations=res.iterations,
            solver=res.solver,
            status=res.status,
            warm=warm,
            verified=True,
            cost=res.f,
            solves=call.solves,
            built=call.built,
        )
        feet = next((t for t in self.terms if isinstance(t, FeetSeparation)), None)
        obstacles = next((t for t in self.terms if isinstance(t, ObstacleSeparation)), None)
        d_obs = obstacles.distances(f, att.steps) if obstacles is not None else np.zeros((0, 0))
        plan = Plan(
            tuple(att.steps),
            req.scene.foot,
            stats,
            att.goal_error_xy,
            att.goal_error_theta,
            req.k,
            tuple(PlanCrossing(b.obstacle, (b.step - 1, b.step)) for b in f.bars),
            feet.min_distance(f, att.steps) if feet is not None else math.inf,
            float(d_obs.min()) if d_obs.size else math.inf,
        )
        self.warm_start = WarmStart(structure, f, res.x, res.lam_x, res.lam_g, tuple(anchors), plan, searched)
        return plan


NOT_THE_MULTIPLIERS = frozenset({"line_search_failed", "infeasible", "qp_failed"})
"""How a warm solve fails that its retry without the multipliers fails too: ``bench changes`` (obstacles appearing and
moving), 55 of 55 such retries failed the same way (most in as many iterations), at 5-16 ms each of the 50 ms budget
the cold plan then lacked; a retry helped only past a deadline (2 of 16)."""


def short_by(att: Attempt, config: PlannerConfig) -> int:
    """The steps a verified plan short of the goal still needs at least, were its steps kept: its final stance's
    distance and turn to the goal over one step's reach (:func:`fewest_steps`). The cold ascent goes on from that
    many more (``bench cold``: one step at a time, 5-6 counts on the scenes whose estimate was 4-5 steps short)."""
    error = np.array([att.goal_error_xy, 0.0, att.goal_error_theta])
    return fewest_steps(np.zeros(3), error, config.bounds)


def _slot_miss(f: Formulation, att: Attempt, terms: Sequence[Term]) -> bool:
    """Whether an obstacle violation involves an obstacle the step was not given in its slots."""
    obstacles = next((t for t in terms if isinstance(t, ObstacleSeparation)), None)
    if obstacles is None:
        return False
    d = obstacles.distances(f, att.steps)
    bad = d < obstacles.margins(f)[None, :] - 1e-6
    return any(k not in f.slot_obstacle[i] for i, k in zip(*np.nonzero(bad), strict=True))


def _with_slots_from(f: Formulation, poses: NDArray[np.float64], config: PlannerConfig, req: Request) -> Formulation:
    """``f`` with its obstacle slots filled from ``poses`` (a solution)."""
    from dataclasses import replace

    from stepopt.nlp.slots import SlotAssignment, assign

    prev = SlotAssignment(f.slots, f.slot_active, f.slot_margin, f.slot_obstacle, f.slot_piece)
    s = assign(f.cap, poses, f.n, req.pieces, config.slot_radius, prev)
    return replace(
        f, slots=s.values, slot_active=s.active, slot_margin=s.margin, slot_obstacle=s.obstacle, slot_piece=s.piece
    )
