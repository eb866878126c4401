"""The whole-body planner: footsteps and final posture for a hand goal, on prebuilt NLPs from terms.

``WholeBodyPlanner(config).plan(scene)``, the same pipeline as the footstep planner's
(formulate → seed → solve and verify → plan):

- **warm** (a warm start of the same structure: start feet, sole, first foot, hand, mode, frozen
  posture; or a start the previous plan's first steps lead to, whose remaining steps are then the
  seed, without multipliers): the previous solution, shifted with the target
  (:func:`~stepopt.wholebody.formulate.shifted`), is re-solved with the previous multipliers by the
  real-time SQP; when it stops short of the target, once more without them, then with one and two
  more active steps (steps in place: the same NLP, the active count is a parameter), within the
  replan's budget (``timeout_ms``, default ``config.timeout_ms``);
- **cold** (or when the warm replan fails, then within what is left of the replan's budget: a replan never
  blocks past it, :class:`~stepopt.errors.PlanningTimeout`): footsteps are laid towards a stance from which the
  target is in reach and the step count is searched upwards from the estimate minus one
  (:func:`stepopt.planner.stepcount.search_step_count`, shared with the footstep planner) until
  the gripper reaches the target; with ``solver = "auto"`` the search runs again with IPOPT
  when the SQP verified nothing.

The NLP (:mod:`stepopt.wholebody.problem`) is the whole body's footstep terms
(:func:`~stepopt.wholebody.terms.step_terms`) plus body terms
(:func:`~stepopt.wholebody.terms.default_body_terms`, or yours) in one capacity class: nothing is
built for a new step count, obstacle or target. Every returned plan passed every footstep
term's exact check, every body term's check on the posture as Pinocchio places it, and the
URDF shapes' collision check (:mod:`stepopt.wholebody.verify`).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable, Mapping, Sequence
from dataclasses import dataclass, field
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.initial import choose_first, lay_footsteps, trajectory
from stepopt.footsteps.path import stance_path
from stepopt.footsteps.step import Footstep, Side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.se2 import wrap_angle
from stepopt.kinematics import CasadiKinematics
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.solver import IpoptSolver, SolveResult
from stepopt.nlp.term import Term
from stepopt.nlp.terms import FeetSeparation, ObstacleSeparation
from stepopt.planner.attempt import initial_point
from stepopt.planner.call import Call
from stepopt.planner.formulate import extended
from stepopt.planner.plan import LevelStats, Plan, PlanStats, WholeBodyResult
from stepopt.planner.stepcount import NOTHING_VERIFIED, search_step_count
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene
from stepopt.wholebody.body import SoleFrameKinematics, model_digest, sole_frame_kinematics
from stepopt.wholebody.cascade import Level, default_levels, solve_cascade
from stepopt.wholebody.collision import BodyCollisionModel
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.formulate import (
    HandRequest,
    formulation,
    hand_goal_of,
    hand_request,
    shifted,
    stance_goal,
    with_slots_from,
)
from stepopt.wholebody.problem import BodyLayout, WholeBodyPacked
from stepopt.wholebody.solver import (
    AuxiliaryIpopt,
    WholeBodySolverCache,
    WholeBodySolvers,
    kinematics_key,
)
from stepopt.wholebody.sqp import WholeBodyResult as TimedResult
from stepopt.wholebody.sqp import WholeBodySqp
from stepopt.wholebody.term import BodyFormulation, BodyTerm
from stepopt.wholebody.terms import HandTarget, ReferencePosture, default_body_terms, step_terms
from stepopt.wholebody.verify import PostureVerification, verify_posture

__all__ = ["WholeBodyPlanner", "WholeBodySolverCache", "WholeBodyWarm"]

MULTIPLIER_FLOOR = 1e-7
"""Multipliers of a warm start smaller than this are taken as 0 (an interior point's inactive ones are ~1e-9)."""


WALKED_TOL = 1e-6
"""[m, rad] A replan's start feet are the warm plan's steps when they agree this closely (heading modulo 2π)."""
SIDES: tuple[Side, Side] = ("left", "right")


class WarmSignature(NamedTuple):
    """What must match for a warm replan (rounded to 1e-9, so that it compares exactly).

    Attributes:
        left, right: Start feet ``(x, y, θ)`` [m, rad].
        foot: The sole.
        hand: The hand that grasps.
        first: The foot that steps first.
        mode: The whole-body formulation's mode.
        frozen: The frozen posture ``q`` [rad], or ``None``.
    """

    left: tuple[float, ...]
    right: tuple[float, ...]
    foot: FootSize
    hand: Side
    first: Side
    mode: str
    frozen: tuple[float, ...] | None


@dataclass
class WholeBodyWarm:
    """The warm start kept between calls (a public record: assign one read earlier to replan from it again).

    Attributes:
        signature: What must match for a warm replan (:class:`WarmSignature`).
        formulation: The last solve's footstep formulation (its capacity, step count, slots).
        body: Its body formulation.
        x: Its primal solution ``(q, p, z)``; ``lam_x``, ``lam_g``: its multipliers.
        target: The hand target it reached [m].
    """

    signature: WarmSignature
    formulation: Formulation
    body: BodyFormulation
    x: NDArray[np.float64]
    lam_x: NDArray[np.float64] | None
    lam_g: NDArray[np.float64] | None
    target: NDArray[np.float64]

    @property
    def n(self) -> int:
        return self.formulation.n


@dataclass
class WholeBodyAttempt:
    """One solve and its exact checks.

    Attributes:
        formulation, body: What was solved.
        packed: Its numbers; ``x0``: the point the solve started from.
        result: The last solver run; ``runs``: every run (the weighted one, then the cascade's levels).
        steps: Footsteps of the active steps.
        violations: The footstep terms' exact violations.
        posture: The posture's verification (``None`` when the solve failed).
        solvers: The solvers used.
        mode: ``"weighted"`` or ``"cascade"``.
        cascade: The cascade's kept hand residual and level-2 slack (cascade mode).
        deadline: The solver run's deadline [s, ``time.perf_counter()``] (a resumed run keeps it).
    """

    formulation: Formulation
    body: BodyFormulation
    packed: WholeBodyPacked
    x0: NDArray[np.float64]
    result: SolveResult
    runs: list[SolveResult]
    steps: list[Footstep]
    solvers: WholeBodySolvers
    mode: str
    violations: list[str] = field(default_factory=list)
    posture: PostureVerification | None = None
    deadline: float = math.inf
    cascade: dict[str, float] = field(default_factory=dict)

    @property
    def success(self) -> bool:
        return all(r.success for r in self.runs)

    @property
    def verified(self) -> bool:
        """Solved, and every exact check holds (the gripper on the target included)."""
        return self.success and not self.violations and self.posture is not None and self.posture.ok

    @property
    def hand_error(self) -> float:
        """Distance [m] of the gripper to the target (``inf`` when the solve failed)."""
        return self.posture.hand_error if self.posture is not None else math.inf

    @property
    def why(self) -> str:
        """Why the attempt was refused: the solver status, else the first violation."""
        if not self.success:
            return "solver: " + "/".join(r.status for r in self.runs)
        return (self.violations + (self.posture.violations if self.posture else []) + ["?"])[0]


class WholeBodyPlanner:
    """Plans footsteps and the final posture for hand goals; holds the warm start.

    Args:
        config: Planner parameters.
        robot: A loaded robot (default: ``config.robot_config`` or the bundled model).
        solvers: A solver cache shared with other planners of the same config (default: a private one).
        body_terms: The body terms (default :func:`~stepopt.wholebody.terms.default_body_terms`); add your
            own: they are built, compiled, warm-started and verified like the built-in ones.

    Raises:
        ValueError: ``solvers`` was made for another configuration.
    """

    def __init__(
        self,
        config: WholeBodyConfig | None = None,
        robot: Robot | None = None,
        solvers: WholeBodySolverCache | None = None,
        body_terms: Sequence[BodyTerm] | None = None,
    ) -> None:
        if solvers is not None and config is not None and solvers.config != config:
            raise ValueError("solvers: this WholeBodySolverCache was built for another WholeBodyConfig")
        config = config or (solvers.config if solvers is not None else None)
        self.config = config or WholeBodyConfig()
        self.robot = robot or load_robot(self.config.robot_config)
        self.q_ref = self.robot.q0_joints
        self.solvers = solvers if solvers is not None else WholeBodySolverCache(self.config)
        self.step_terms: tuple[Term, ...] = tuple(step_terms(self.config))
        self.body_terms: tuple[BodyTerm, ...] = (
            tuple(body_terms) if body_terms is not None else tuple(default_body_terms(self.config, self.robot))
        )
        self.levels: tuple[Level, ...] = default_levels(self.step_terms, self.body_terms)
        self._kin: dict[Side, SoleFrameKinematics] = {}
        key = kinematics_key(model_digest(self.robot), self.config)
        self.body_layout = BodyLayout(self.body_terms, self.config.capacity, self.robot.model.nq - 7, key)
        self.warm_start: WholeBodyWarm | None = None
        self.last_warm_failure: str | None = None  # why the last warm attempt fell back to a cold plan
        self.last_attempt: WholeBodyAttempt | None = None
        """The attempt the last plan came from (its formulation, numbers, start and solver runs): a record for
        diagnostics and benchmarks (the cold IPOPT baseline solves ``last_attempt.packed`` from ``x0``)."""
        self._request: HandRequest | None = None
        self._by_cap: dict[Capacity, WholeBodySolvers] = {}
        self.collision = BodyCollisionModel(self.robot) if self.config.exact_collision.enabled else None
        self._data = self.robot.model.createData()  # scratch data of the verification
        # Link-shape pairs of the NLP's self-collision sphere pairs (reported apart in the plan).
        self._selected_pairs: frozenset[tuple[str, str]] = (
            frozenset()
            if self.collision is None
            else frozenset(
                pair
                for a, b in self.config.self_pairs
                for pair in self.collision.pairs_between({self.config.sphere(a).frame}, {self.config.sphere(b).frame})
            )
        )

    # ------------------------------------------------------------------ public
    def kinematics(self) -> Mapping[Side, SoleFrameKinematics]:
        """The robot's kinematics in the frame of either sole (built on first use; only building a library
        needs them)."""
        if not self._kin:
            kin = CasadiKinematics(self.robot.model)
            for side in ("left", "right"):
                self._kin[side] = sole_frame_kinematics(self.robot, kin, self.config, side)
        return self._kin

    def prepare(self, progress: Callable[[str], None] | None = None, ipopt: bool = False) -> int:
        """Build and compile what planning needs (:meth:`WholeBodySolverCache.prepare`) so that no call builds
        anything; returns how many things were built."""
        return self.solvers.prepare(self.step_terms, self.body_layout, self.kinematics, progress, ipopt)

    def reset(self) -> None:
        """Forget the warm start (the next plan is cold)."""
        self.warm_start = None

    def posture_vector(self, posture: dict[str, float]) -> np.ndarray:
        """Joint vector [rad] from ``{joint name: angle}`` (missing joints: reference posture)."""
        q = self.q_ref.copy()
        names = list(self.robot.joint_names)
        for k, val in posture.items():
            if k not in names:
                raise SceneError(f"posture.{k}", f"unknown joint; known: {names}")
            q[names.index(k)] = float(val)
        return q

    def plan(
        self, scene: Scene, frozen_posture: dict[str, float] | None = None, timeout_ms: float | None = None
    ) -> Plan:
        """Plan (or replan warm) footsteps and the final posture for ``scene``'s hand goal.

        Args:
            scene: A scene with a :class:`~stepopt.scene.HandGoal`.
            frozen_posture: Fix the posture to these joint angles [rad]; only footsteps move.
            timeout_ms: Time budget of this call [ms] (default: the config's, warm or cold). A warm replan's
                cold fallback runs within it too.

        Raises:
            SceneError: the goal is not a hand goal, or a bar is in the scene.
            InfeasibleError: no verified plan reaches the target.
            PlanningTimeout: the budget ran out before a verified plan reached the target.
        """
        t0 = time.perf_counter()
        goal = hand_goal_of(scene, self.config)
        qf = None if frozen_posture is None else self.posture_vector(frozen_posture)
        w = self.warm_start
        target = np.asarray(goal.point, float)
        first = scene.first or (w.formulation.sides[0] if w is not None else self._first(scene, target, goal.side))
        req = hand_request(scene, self.config, first, qf, self._request)
        self._request = req
        sig = self._signature(scene, goal.side, first, qf)
        self.last_warm_failure = None
        warm = w is not None and w.signature == sig
        walked = 0 if warm or w is None else self._walked(w, scene, sig)
        warm = warm or walked > 0
        budget = (
            timeout_ms
            if timeout_ms is not None
            else (self.config.timeout_ms if warm and not walked else self.config.cold_timeout_ms)
        )
        call = Call(t0, t0 + 1e-3 * budget)
        if warm:
            assert w is not None
            # a replan after walked steps was a cold plan before: it keeps the cold budget, of which its warm
            # attempt takes at most a warm replan's
            end = call.deadline
            cut = min(end, t0 + 1e-3 * self.config.timeout_ms) if walked else end
            call.deadline = cut
            att = self._replan_warm(req, w, call, walked)
            call.deadline = end + (call.deadline - cut)  # builds paused the clock
            if att is not None and att.verified:
                return self._finish(req, sig, att, call, warm=True)
            self.last_warm_failure = att.why if att is not None else "the warm budget ran out"
        att = self._polished(req, self._plan_cold(req, call), call)
        return self._finish(req, sig, att, call, warm=False)

    def _polished(self, req: HandRequest, att: WholeBodyAttempt, call: Call) -> WholeBodyAttempt:
        """A cold plan whose SQP stopped unconverged (iteration limit, deadline) but verified, solved once more
        warm from itself (its primal and duals): the replans that follow then start from an optimum, not from
        the middle of a crawl (measured: such bases made the whole-body bench's slowest replans)."""
        res = att.result
        cfg = self.config
        if not cfg.polish or res.status == "converged" or res.solver != "sqp" or cfg.mode != "weighted":
            return att
        if call.left_ms() <= 0:
            return att
        call.tries.append("polish")
        again = self._solve(req, att.formulation, att.body, res.x, call, res.lam_x, res.lam_g)
        return again if again.verified and again.result.f <= res.f else att

    # ------------------------------------------------------------------ stages
    def _first(self, scene: Scene, target: np.ndarray, side: Side) -> Side:
        return choose_first(scene.left, scene.right, stance_goal(scene, target, side, self.config.stance_reach))

    def _walked(self, w: WholeBodyWarm, scene: Scene, sig: WarmSignature) -> int:
        """How many steps ``j`` of the warm plan lead to ``scene``'s start (its feet and first foot), ``0`` if none do.

        A replan with committed steps starts from the stance they leave (``stepopt.planning.stance_after``); when
        those are the warm plan's first ``j`` steps, its remaining ``n - j`` steps are still the warm start (measured:
        cold, such replans searched the step count again from the estimate, and for a target 1-2 cm off planned
        one to four more steps, which shuffled at the table). ``j < n``: at least one step is left to move.
        """
        ws = w.signature
        if (ws.foot, ws.hand, ws.mode, ws.frozen) != (sig.foot, sig.hand, sig.mode, sig.frozen):
            return 0
        f0 = w.formulation
        P = f0.poses_of(w.x)
        poses = {"left": np.array(ws.left), "right": np.array(ws.right)}
        for j in range(w.n - 1):
            side = f0.sides[j]
            poses[side] = P[j]
            if f0.sides[j + 1] == sig.first and all(
                Footstep.at(s, poses[s]).same_pose(Footstep.at(s, getattr(scene, s)), WALKED_TOL) for s in SIDES
            ):
                return j + 1
        return 0

    def _signature(self, scene: Scene, side: Side, first: Side, qf: np.ndarray | None) -> WarmSignature:
        return WarmSignature(
            tuple(map(float, np.round(scene.left, 9))),
            tuple(map(float, np.round(scene.right, 9))),
            scene.foot,
            side,
            first,
            self.config.mode,
            None if qf is None else tuple(map(float, np.round(qf, 9))),
        )

    def _solvers(self, f: Formulation, call: Call) -> WholeBodySolvers:
        """The solvers of ``f``'s capacity; building them (an unprepared process) does not eat the call's budget."""
        solvers = self._by_cap.get(f.cap)
        if solvers is not None:
            return solvers
        t = time.perf_counter()
        solvers, built = self.solvers.get(self.step_terms, self.body_layout, f.cap, self.kinematics)
        self._by_cap[f.cap] = solvers
        if built:
            call.built += built
            call.pause(t)
        return solvers

    def _solve(
        self,
        req: HandRequest,
        f: Formulation,
        b: BodyFormulation,
        x0: NDArray[np.float64],
        call: Call,
        lam_x: NDArray[np.float64] | None = None,
        lam_g: NDArray[np.float64] | None = None,
        solver: str = "sqp",
        share: float = 1.0,
        soft: float | None = None,
    ) -> WholeBodyAttempt:
        """Solve (``solver``: ``"sqp"``, ``"ipopt"`` or ``"ipopt-warm"``) and verify; if a footprint strays near an
        obstacle it was not given, refill its slots from the solution and solve once more.

        ``soft`` (``perf_counter``, the SQP only): past it the SQP returns its first iterate within ``accept_viol``
        of every row;
        when that one fails the exact checks (say the gripper is still short of the target), the solve goes on
        from it, warm, until the deadline the first run had."""
        att = self._solve_once(req, f, b, x0, call, lam_x, lam_g, solver, share, soft if solver == "sqp" else None)
        res = att.result
        if res.status == "soft" and not att.verified and time.perf_counter() < att.deadline:
            call.tries.append("resumed")
            att = self._solve_once(req, f, b, res.x, call, res.lam_x, res.lam_g, solver, share, until=att.deadline)
        if att.success and att.violations and _slot_miss(f, att.steps, self.step_terms):
            f2 = with_slots_from(f, f.poses_of(att.result.x)[: f.n], req, self.config)
            att = self._solve_once(req, f2, b, att.result.x, call, att.result.lam_x, None, solver, 1.0)
        return att

    def _solve_once(
        self,
        req: HandRequest,
        f: Formulation,
        b: BodyFormulation,
        x0: NDArray[np.float64],
        call: Call,
        lam_x: NDArray[np.float64] | None,
        lam_g: NDArray[np.float64] | None,
        kind: str,
        share: float,
        soft: float | None = None,
        until: float | None = None,
    ) -> WholeBodyAttempt:
        cfg = self.config
        solvers = self._solvers(f, call)
        packed = solvers.layout.pack(f, b)
        solver: WholeBodySqp | AuxiliaryIpopt = solvers.rt
        if kind != "sqp":
            t = time.perf_counter()
            solver, built = solvers.ipopt(b.reference, kind == "ipopt-warm")
            if built:
                call.built += 1
                call.pause(t)
        now = time.perf_counter()
        deadline = min(call.deadline, now + share * max(call.deadline - now, 0.0)) if until is None else until
        res: SolveResult = (
            solver.solve(packed, x0, lam_x, lam_g, deadline, soft_deadline=soft)
            if isinstance(solver, WholeBodySqp)
            else solver.solve(packed, x0, lam_x, lam_g, deadline)
        )
        call.solves += 1
        runs: list[SolveResult] = [res]
        x = res.x
        cascade: dict[str, float] = {}
        if cfg.mode == "cascade":
            # the weighted solution seeds the cascade (its levels then warm-start each other)
            seed = res.x if res.success else np.clip(x0, packed.lbx, packed.ubx)
            problem = solvers.problem(b.reference)
            pe, xe = problem.extend(packed, seed)
            out = solve_cascade(
                problem, self.levels, self._level_solvers(solvers, b.reference, call), pe, xe, cfg.cascade_tolerance
            )
            runs += out.levels
            call.solves += len(out.levels)
            x = problem.strip(out.x)
            hand_level = next(
                (k for k, lv in enumerate(self.levels) if any(isinstance(t, HandTarget) for t in lv.costs)), None
            )
            if hand_level is not None and hand_level in out.residuals:
                hand = next(t for t in self.levels[hand_level].costs if isinstance(t, HandTarget))
                cascade["hand_level3"] = float(np.linalg.norm(out.residuals[hand_level])) / math.sqrt(hand.weight)
            if 1 in out.slack:
                cascade["level2_level2"] = out.slack[1]
            res = SolveResult(
                x,
                problem.strip(runs[-1].lam_x),
                res.lam_g,
                runs[-1].f,
                out.success,
                runs[-1].status,
                runs[-1].iterations,
                runs[-1].solve_ms,
                runs[-1].solver,
                runs[-1].warm,
            )
        steps = f.footsteps(x)
        att = WholeBodyAttempt(
            f,
            b,
            packed,
            np.asarray(x0, dtype=float),
            res,
            runs,
            steps,
            solvers,
            cfg.mode,
            cascade=cascade,
            deadline=deadline,
        )
        if not att.success:
            return att
        for term in self.step_terms:
            att.violations += term.verify(f, steps)
        ground = np.vstack([f.support, f.poses_of(x)[: f.n]])
        z = x[solvers.layout.z_slice()]
        att.posture = verify_posture(
            self.robot,
            cfg,
            f.foot,
            z[self.body_layout.slices["qj"]],
            b.reference,
            ground[f.n - 1],
            ground[f.n],
            b.hand,
            b.target,
            list(req.boxes),
            self.collision,
            self._data,
            self.body_terms,
            self._selected_pairs,
        )
        return att

    def _level_solvers(self, solvers: WholeBodySolvers, reference: Side, call: Call) -> list[IpoptSolver]:
        """IPOPT on every cascade level after the first (built on first use: counted as builds)."""
        t = time.perf_counter()
        out, built = solvers.cascade(reference, self.levels)
        if built:
            call.built += built
            call.pause(t)
        return out

    def _initial(self, f: Formulation, b: BodyFormulation, z: NDArray[np.float64] | None) -> NDArray[np.float64]:
        """``x = (q, p, z)`` from the formulation's poses and ``z`` (default: the reference or frozen posture)."""
        if z is None:
            z = self.body_layout.initial(b, self.q_ref if b.frozen is None else b.frozen)
        return np.concatenate([initial_point(f), z])

    def _replan_warm(self, req: HandRequest, w: WholeBodyWarm, call: Call, walked: int = 0) -> WholeBodyAttempt | None:
        """The previous solution shifted with the target, with its multipliers, then without; then with one and two
        more active steps (in place), warm, while the budget lasts.

        ``walked`` steps of the previous plan lead to the request's start (:meth:`_walked`): its remaining steps are
        the seed, without multipliers (their rows moved)."""
        cfg = self.config
        f0 = w.formulation
        N = f0.cap.steps
        left = w.n - walked
        P = f0.poses_of(w.x)[walked : w.n]
        if cfg.warm_shift:
            P = shifted(P, req.target - w.target)
        z0 = w.x[6 * N :]
        soft = call.t0 + 1e-3 * cfg.warm_soft_ms if cfg.warm_soft_ms > 0 else None
        last: WholeBodyAttempt | None = None
        for n in range(left, min(left + 3, N + 1)):
            poses = extended(P, n, req.support)
            f, b = formulation(req, cfg, f0.cap, n, poses, f0.goal, previous=None if walked else f0)
            x0 = self._initial(f, b, z0)
            for duals in (True, False) if n == w.n and not walked else (False,):
                if call.left_ms() <= 0:
                    return last
                call.tries.append(
                    ("warm" if duals else "warm-primal")
                    + (f" {n} steps" if n != left else "")
                    + (f" after {walked} walked" if walked else "")
                )
                att = self._solve(
                    req,
                    f,
                    b,
                    x0,
                    call,
                    w.lam_x if duals else None,
                    w.lam_g if duals else None,
                    "sqp" if cfg.warm_solver == "sqp" else "ipopt-warm",
                    0.7 if duals else 1.0,
                    soft,
                )
                att.result.warm = True
                last = att
                if att.verified:
                    return att
                if (
                    att.success
                    and not att.violations
                    and att.posture is not None
                    and all(v.startswith("gripper") for v in att.posture.violations)
                ):
                    break  # a solution short of the target: more steps, not other multipliers
        return last

    def _plan_cold(self, req: HandRequest, call: Call) -> WholeBodyAttempt:
        """Lay footsteps towards a stance from which the target is in reach; the fewest steps from the estimate
        minus one that reach it (the same NLP for every count)."""
        cfg = self.config
        b = cfg.footsteps.bounds
        scene = req.scene
        stance = stance_goal(scene, req.target, req.hand, cfg.stance_reach)
        mid = 0.5 * (scene.left[:2] + scene.right[:2])
        th0 = scene.right[2] + 0.5 * wrap_angle(scene.left[2] - scene.right[2])
        path = stance_path(mid, stance, list(scene.obstacles))
        traj, n_est = trajectory(path, th0, stance[2], b)
        classes = cfg.footsteps.capacity
        n0 = max(1, n_est - 1)
        n_max = min(n_est + cfg.max_extra_steps, classes.steps[-1], cfg.footsteps.max_steps)

        tried: list[WholeBodyAttempt] = []

        def search(ipopt: bool) -> WholeBodyAttempt:
            def attempt(n: int) -> WholeBodyAttempt:
                cap = classes.for_steps(max(n, 2))
                laid = lay_footsteps(traj, n, req.first, b.width_nominal).reshape(-1, 3)
                f, bf = formulation(req, cfg, cap, n, laid, stance)
                att = self._solve(req, f, bf, self._initial(f, bf, None), call, solver="ipopt" if ipopt else "sqp")
                tried.append(att)
                return att

            return search_step_count(
                attempt,
                n0,
                max(n_max, n0),
                lambda a: a.verified,
                lambda a: a.hand_error if a.success else math.inf,
                call.left_ms,
                fewer=False,
                describe=lambda n, a: f"{n} steps: {a.why}",
                verified=lambda a: a.verified,
                budget_ms=1e3 * (call.deadline - call.t0),
                tried_before=list(call.tries),
            )

        try:
            return search(ipopt=cfg.solver == "ipopt")
        except InfeasibleError as exc:
            if cfg.solver != "auto" or not exc.reason.startswith(NOTHING_VERIFIED) or call.left_ms() <= 0:
                raise InfeasibleError(
                    "no verified whole-body plan reaches the target: " + exc.reason.removeprefix(NOTHING_VERIFIED)
                ) from None
            if tried and all(_converged_refused(a) for a in tried):
                # every step count converged to a posture the exact check refuses: the seeds were not the trouble, and
                # IPOPT from them lands on the same postures (measured: a plan in 1 of 25 such searches, 1-3.7 s each)
                raise InfeasibleError(
                    "no verified whole-body plan reaches the target (every step count converged; IPOPT not tried): "
                    + exc.reason.removeprefix(NOTHING_VERIFIED)
                ) from None
            call.tries.append("IPOPT")
            try:
                return search(ipopt=True)  # the interior point copes with poor seeds
            except InfeasibleError as exc2:
                raise InfeasibleError(
                    "no verified whole-body plan reaches the target: " + exc2.reason.removeprefix(NOTHING_VERIFIED)
                ) from None

    # ------------------------------------------------------------------ results
    def _residuals(self, att: WholeBodyAttempt) -> dict[str, float]:
        """Residual of every task at the solution: level-2 violation [m], hand [m], posture [rad], steps, λ."""
        f, x, lay = att.formulation, att.result.x, att.solvers.layout
        rows, _res = att.solvers.body_values(att.packed, x)
        lb, ub = att.packed.lbg[lay.body_rows()], att.packed.ubg[lay.body_rows()]
        viol = np.maximum(0.0, np.maximum(lb - rows, rows - ub))
        level2 = [sl for t, sl in zip(lay.body.terms, lay.body.row_slices, strict=True) if t.level == 2]
        z = x[lay.z_slice()]
        qj = z[lay.body.slices["qj"]]
        post = next((t for t in self.body_terms if isinstance(t, ReferencePosture)), None)
        N = f.cap.steps
        q = x[: 3 * N].reshape(N, 3)[: f.n]
        nominal = np.array(
            [
                [0.0, self.config.footsteps.bounds.width_nominal * (1 if s == "left" else -1), 0.0]
                for s in f.sides[: f.n]
            ]
        )
        out = {
            "level2": float(max((viol[sl].max(initial=0.0) for sl in level2), default=0.0)),
            "hand": att.hand_error,
            "posture": float(np.linalg.norm(qj - (post.q_ref if post is not None else self.q_ref))),
            "steps": float(np.linalg.norm(q - nominal)),
        }
        if "com.lam" in lay.body.slices:
            out["lambda"] = float(z[lay.body.slices["com.lam"]][0])
        out.update(att.cascade)
        return out

    def _finish(self, req: HandRequest, sig: WarmSignature, att: WholeBodyAttempt, call: Call, warm: bool) -> Plan:
        self.last_attempt = att
        res = att.result
        f, b = att.formulation, att.body
        self.warm_start = WholeBodyWarm(sig, f, b, res.x, _clean(res.lam_x), _clean(res.lam_g), req.target.copy())
        runs = att.runs
        stats = PlanStats(
            solve_ms=float(sum(r.solve_ms for r in runs)),
            total_ms=1e3 * (time.perf_counter() - call.t0),
            iterations=int(sum(r.iterations for r in runs)),
            solver=res.solver,
            status="/".join(r.status for r in runs),
            warm=warm,
            verified=True,
            cost=res.f,
            solves=call.solves,
            built=call.built,
        )
        pv = att.posture
        assert pv is not None
        qj = res.x[att.solvers.layout.z_slice()][self.body_layout.slices["qj"]]
        result = WholeBodyResult(
            posture={name: float(v) for name, v in zip(self.robot.joint_names, qj, strict=True)},
            base=tuple(float(v) for v in pv.q[:7]),
            hand=tuple(float(v) for v in pv.hand),  # type: ignore[arg-type]
            hand_side=b.hand,
            target=tuple(float(v) for v in b.target),  # type: ignore[arg-type]
            com=tuple(float(v) for v in pv.com),  # type: ignore[arg-type]
            residuals=self._residuals(att),
            mode=att.mode,
            levels=tuple(
                LevelStats(r.status, r.iterations, r.solve_ms, r.eval_ms if isinstance(r, TimedResult) else 0.0)
                for r in runs
            ),
            posture_check={
                "hand_error": pv.hand_error,
                "com_margin": pv.com_margin,
                "min_box_distance": _fin(pv.min_box_distance),
                "min_self_distance": _fin(pv.min_self_distance),
                **_exact_json(pv),
            },
        )
        feet = next((t for t in self.step_terms if isinstance(t, FeetSeparation)), None)
        obstacles = next((t for t in self.step_terms if isinstance(t, ObstacleSeparation)), None)
        d_obs = obstacles.distances(f, att.steps) if obstacles is not None else np.zeros((0, 0))
        return Plan(
            tuple(att.steps),
            req.scene.foot,
            stats,
            pv.hand_error,
            0.0,
            0,
            (),
            feet.min_distance(f, att.steps) if feet is not None else math.inf,
            float(d_obs.min()) if d_obs.size else math.inf,
            result,
        )


def _clean(lam: NDArray[np.float64], floor: float = MULTIPLIER_FLOOR) -> NDArray[np.float64]:
    """Multipliers with the interior point's residue of inactive bounds and rows (``|λ| < floor``) set to 0: a warm
    SQP seeds its working set from their signs."""
    out = np.array(lam, dtype=float)
    out[np.abs(out) < floor] = 0.0
    return out


def _converged_refused(att: WholeBodyAttempt) -> bool:
    """Whether a solve converged (the SQP's own test) and only the exact check refused its plan."""
    return att.result.status == "converged" and att.posture is not None and not att.verified


def _slot_miss(f: Formulation, steps: Sequence[Footstep], terms: Sequence[Term]) -> bool:
    """Whether an obstacle violation involves an obstacle the step was not given in its slots."""
    obstacles = next((t for t in terms if isinstance(t, ObstacleSeparation)), None)
    if obstacles is None:
        return False
    d = obstacles.distances(f, steps)
    if d.size == 0:
        return False
    bad = d < obstacles.margins(f)[None, :] - 1e-6
    return any(k not in f.slot_obstacle[i] for i, k in zip(*np.nonzero(bad), strict=True))


def _exact_json(pv: PostureVerification) -> dict:
    """The exact (URDF shapes) distances of a verified posture, for the plan JSON [m]:
    all checked self pairs, the pairs of the NLP's selected sphere pairs, the boxes."""
    s = pv.exact
    if s is None:
        return {}
    return {
        "exact_min_self_distance": _fin(s.min_self),
        "exact_min_selected_self_distance": _fin(s.min_selected),
        "exact_closest_self_pair": None if s.closest_self is None else list(s.closest_self),
        "exact_min_box_distance": _fin(s.min_box),
    }


def _fin(v: float) -> float | None:
    return v if math.isfinite(v) else None
