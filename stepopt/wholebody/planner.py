"""The whole-body planner: footsteps and final posture for a hand goal.

``WholeBodyPlanner(config).plan(scene)``: the first call (or one whose scene structure
changed) plans cold: footsteps are laid towards a stance from which the target is in
reach, and the number of steps is increased from the estimate minus one until the
gripper reaches the target within ``reach_tolerance``. Later calls with the same structure
re-solve the same NLP warm (previous primal and dual solution). Every returned plan passed
the core planner's exact footprint check and the independent Pinocchio posture check.
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, replace

import numpy as np

from stepopt.errors import InfeasibleError, SceneError
from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.initial import choose_first, lay_footsteps, trajectory
from stepopt.footsteps.path import stance_path
from stepopt.footsteps.step import Footstep, Side, other_side
from stepopt.geometry.obstacles import Bar, Box
from stepopt.geometry.se2 import wrap_angle
from stepopt.kinematics import CasadiKinematics
from stepopt.planner.cache import BuildOnce
from stepopt.planner.plan import LevelStats, Plan, PlanStats, WholeBodyResult
from stepopt.planner.verify import verify_plan
from stepopt.robot import Robot, load_robot
from stepopt.scene import HandGoal, Scene
from stepopt.wholebody.body import SoleFrameKinematics, reference_side, sole_frame_kinematics
from stepopt.wholebody.collision import BodyCollisionModel
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.nlp import WholeBodyLayout, WholeBodyNlp, build_wholebody_nlp, footstep_parameters
from stepopt.wholebody.solve import WholeBodySolution, WholeBodySolvers
from stepopt.wholebody.verify import PostureVerification, verify_posture


@dataclass
class WholeBodyWarm:
    """The warm start kept between calls."""

    signature: tuple
    layout: WholeBodyLayout
    x: np.ndarray
    lam_x: np.ndarray | None
    lam_g: np.ndarray | None
    target: np.ndarray


@dataclass
class _Attempt:
    layout: WholeBodyLayout
    sol: WholeBodySolution
    steps: list[Footstep]
    posture: PostureVerification
    footprints_ok: bool
    footprint_violations: list[str]
    P: np.ndarray
    min_feet_distance: float = float("inf")
    min_obstacle_distance: float = float("inf")

    @property
    def ok(self) -> bool:
        return self.sol.success and self.footprints_ok and self.posture.ok

    @property
    def why(self) -> str:
        """Why the attempt was refused: the solver status, else the first violation."""
        if not self.sol.success:
            return f"solver: {self.sol.status}"
        return (self.footprint_violations + self.posture.violations + ["?"])[0]


class WholeBodySolverCache:
    """Whole-body solvers shared by several planners: one NLP build per layout (0.8 s), whoever asks first.

    Thread-safe map ``(layout, foot) -> WholeBodySolvers`` for one :class:`WholeBodyConfig`
    (and the robot it names), built once per key (:class:`~stepopt.planner.cache.BuildOnce`);
    the solvers serialize their own calls. The planner service gives one to every
    client's :class:`WholeBodyPlanner`, so that a new client's first hand goal does not
    rebuild the NLPs another client built.
    """

    def __init__(self, config: WholeBodyConfig) -> None:
        self.config = config
        self._built: BuildOnce[tuple, WholeBodySolvers] = BuildOnce()

    def __len__(self) -> int:
        return len(self._built)

    def get(self, key: tuple, build: Callable[[], WholeBodySolvers]) -> WholeBodySolvers:
        """The solvers of ``key``, made by ``build()`` on first use (once, even if asked from two threads)."""
        return self._built.get(key, build)


class WholeBodyPlanner:
    """Plans footsteps and the final posture for hand goals; holds the warm start.

    Args:
        config: Planner parameters.
        robot: A loaded robot (default: ``config.robot_config`` or the bundled model).
        solvers: A solver cache shared with other planners of the same config (default: a private one).

    Raises:
        ValueError: ``solvers`` was made for another configuration.
    """

    def __init__(self, config: WholeBodyConfig | None = None, robot: Robot | None = None,
                 solvers: WholeBodySolverCache | None = None) -> None:
        if solvers is not None and config is not None and solvers.config != config:
            raise ValueError("solvers: this WholeBodySolverCache was built for another WholeBodyConfig")
        config = config or (solvers.config if solvers is not None else None)
        self.config = config or WholeBodyConfig()
        self.robot = robot or load_robot(self.config.robot_config)
        self.kin = CasadiKinematics(self.robot.model)
        self.q_ref = self.robot.q0_joints
        self._body: dict[Side, SoleFrameKinematics] = {}
        self._solvers = solvers if solvers is not None else WholeBodySolverCache(self.config)
        self._warm: WholeBodyWarm | None = None
        self.last_problem: tuple | None = None
        self.last_warm_failure: str | None = None  # why the last warm attempt fell back to a cold plan
        self.collision = BodyCollisionModel(self.robot) if self.config.exact_collision.enabled else None
        self._data = self.robot.model.createData()  # scratch data of the verification
        # Link-shape pairs of the NLP's self-collision sphere pairs (reported apart in the plan).
        self._selected_pairs: frozenset[tuple[str, str]] = frozenset() if self.collision is None else frozenset(
            pair for a, b in self.config.self_pairs
            for pair in self.collision.pairs_between({self.config.sphere(a).frame}, {self.config.sphere(b).frame}))

    # ------------------------------------------------------------------ public
    def reset(self) -> None:
        """Forget the warm start."""
        self._warm = None
        self.last_problem = None

    def posture_vector(self, posture: dict[str, float]) -> np.ndarray:
        """Joint vector [rad] from ``{joint name: angle}`` (missing joints: reference posture)."""
        q = self.q_ref.copy()
        names = list(self.robot.joint_names)
        for k, val in posture.items():
            if k not in names:
                raise SceneError(f"posture.{k}", f"unknown joint; known: {names}")
            q[names.index(k)] = float(val)
        return q

    def plan(self, scene: Scene, frozen_posture: dict[str, float] | None = None) -> Plan:
        """Plan (or replan warm) footsteps and the final posture for ``scene``'s hand goal.

        Args:
            scene: A scene with a :class:`~stepopt.scene.HandGoal`.
            frozen_posture: Fix the posture to these joint angles [rad]; only footsteps move.

        Raises:
            SceneError: the goal is not a hand goal, or a bar is in the scene.
            InfeasibleError: no verified plan reaches the target.
        """
        t0 = time.perf_counter()
        goal = scene.goal
        if not isinstance(goal, HandGoal):
            raise SceneError("goal", "the whole-body planner needs a hand goal {\"hand\": [x, y, z], \"side\"}")
        if any(isinstance(o, Bar) for o in scene.obstacles):
            raise SceneError("obstacles", "bars are not supported by the whole-body planner yet; "
                                          "plan the crossing with the footstep planner first")
        target = np.asarray(goal.point, float)
        if target[2] < self.config.reach_min_height:
            raise InfeasibleError(f"hand target at z = {target[2]:.2f} m is below the reachable height "
                                  f"{self.config.reach_min_height} m")
        qf = None if frozen_posture is None else self.posture_vector(frozen_posture)
        w = self._warm
        first = scene.first or (w.layout.first if w is not None else self._first(scene, target, goal.side))
        sig = self._signature(scene, goal.side, first, qf)
        counter = [0]
        self.last_warm_failure = None
        if w is not None and w.signature == sig:
            solver = "ipopt_warm" if self.config.warm_solver == "ipopt" else "sqp"
            x0 = self._shifted(scene, w, target) if self.config.warm_shift else w.x
            att = self._solve(scene, w.layout, target, qf, x0, w.lam_x, w.lam_g, solver, counter)
            if att.ok:
                return self._finish(scene, att, counter, t0, warm=True)
            self.last_warm_failure = att.why
        return self._plan_cold(scene, target, goal.side, first, qf, sig, counter, t0)

    @property
    def warm_start(self) -> WholeBodyWarm | None:
        """The warm start the next :meth:`plan` call starts from (``None``: plan cold).

        Assign a value read earlier to replan again from the same solution (benchmarks).
        """
        return self._warm

    @warm_start.setter
    def warm_start(self, value: WholeBodyWarm | None) -> None:
        self._warm = value

    def resolve_last_cold(self) -> WholeBodySolution:
        """Re-solve the last problem cold: the benchmark baseline.

        Same NLP, parameters and initial point as the last solve, no multipliers, IPOPT's default
        (cold) options, on the same compiled derivatives as the warm solver when it has some.
        """
        if self.last_problem is None:
            raise RuntimeError("no plan yet")
        solvers, P, lbx, ubx, x0 = self.last_problem
        return solvers.solve_weighted("ipopt_baseline", P, lbx, ubx, x0)

    # ---------------------------------------------------------------- helpers
    @staticmethod
    def _shifted(scene: Scene, w: WholeBodyWarm, target: np.ndarray) -> np.ndarray:
        """Warm start moved with the target: ``p_i ← p_i + min(1, i/(n-1)) Δ`` (``i = 1..n``).

        ``Δ`` is the horizontal displacement [m] of the target since the warm solution. The last
        two footprints (the final stance) move by the whole ``Δ``, so the posture, expressed in
        the frame of the last-but-one sole, puts the gripper on the new target; earlier steps
        take a linearly growing share (elastic band). ``q`` is recomputed from the chain; the
        joint angles and multipliers are kept.
        """
        n = w.layout.n
        if n < 2:
            return w.x
        x = w.x.copy()
        poses = x[3 * n: 6 * n].reshape(n, 3).copy()
        share = np.minimum(1.0, np.arange(1, n + 1) / (n - 1))
        delta = np.asarray(target, float)[:2] - w.target[:2]
        poses[:, :2] += share[:, None] * delta[None, :]
        x[: 3 * n] = relative_parameters(scene.start_pose(other_side(w.layout.first)), poses)
        x[3 * n: 6 * n] = poses.reshape(-1)
        return x

    def _first(self, scene: Scene, target: np.ndarray, side: Side) -> Side:
        return choose_first(scene.left, scene.right, self._stance_goal(scene, target, side))

    def _stance_goal(self, scene: Scene, target: np.ndarray, side: Side) -> np.ndarray:
        """A stance ``(x, y, θ)`` from which the target is roughly in reach (initial guess only)."""
        mid = 0.5 * (scene.left[:2] + scene.right[:2])
        th0 = scene.right[2] + 0.5 * wrap_angle(scene.left[2] - scene.right[2])
        d = target[:2] - mid
        th = math.atan2(d[1], d[0]) if np.linalg.norm(d) > 0.6 else th0
        lat = -0.2 if side == "right" else 0.2
        r = self.config.stance_reach
        c, s = math.cos(th), math.sin(th)
        g = target[:2] - np.array([c * r - s * lat, s * r + c * lat])
        return np.array([g[0], g[1], th0 + wrap_angle(th - th0)])

    def _signature(self, scene: Scene, side: Side, first: Side, qf: np.ndarray | None) -> tuple:
        return (tuple(np.round(scene.left, 9)), tuple(np.round(scene.right, 9)), scene.foot, side, first,
                tuple(type(o).__name__ + str(len(o.rounded_polygon()[0])) for o in scene.obstacles),
                self.config.mode, None if qf is None else tuple(np.round(qf, 9)))

    def body(self, side: Side) -> SoleFrameKinematics:
        if side not in self._body:
            self._body[side] = sole_frame_kinematics(self.robot, self.kin, self.config, side)
        return self._body[side]

    def solvers(self, layout: WholeBodyLayout, scene: Scene) -> WholeBodySolvers:
        def build() -> WholeBodySolvers:
            ref = reference_side(layout.first, layout.n)
            nlp = build_wholebody_nlp(layout, scene.foot, self.config, self.body(ref), self.q_ref)
            return WholeBodySolvers(nlp, self.config)

        return self._solvers.get((layout, scene.foot), build)

    def _layout(self, scene: Scene, n: int, first: Side, side: Side) -> WholeBodyLayout:
        polygons = tuple(len(o.rounded_polygon()[0]) for o in scene.obstacles)
        n_boxes = sum(isinstance(o, Box) for o in scene.obstacles)
        return WholeBodyLayout(n, first, polygons, n_boxes, side)

    def _bounds(self, nlp: WholeBodyNlp, qf: np.ndarray | None) -> tuple[np.ndarray, np.ndarray]:
        lay = nlp.layout
        lo, hi = [], []
        for s in lay.footsteps.sides():
            a, b = self.config.footsteps.bounds.box(s)
            lo.append(a)
            hi.append(b)
        model = self.robot.model
        qlo, qhi = model.lowerPositionLimit[7:].copy(), model.upperPositionLimit[7:].copy()
        if qf is not None:
            qlo, qhi = qf.copy(), qf.copy()
        inf = np.full(3 * lay.n, np.inf)
        lbx = np.concatenate([np.concatenate(lo), -inf, qlo, [0.0]])
        ubx = np.concatenate([np.concatenate(hi), inf, qhi, [1.0]])
        return lbx, ubx

    def _parameters(self, nlp: WholeBodyNlp, scene: Scene, target: np.ndarray) -> tuple[np.ndarray, list[Box]]:
        support = scene.start_pose(other_side(nlp.layout.first))
        polys = [o.rounded_polygon() for o in scene.obstacles]
        fsp = footstep_parameters(nlp.layout, support, polys)
        boxes = [o for o in scene.obstacles if isinstance(o, Box)]
        return fsp, boxes

    def _solve(self, scene: Scene, layout: WholeBodyLayout, target: np.ndarray, qf: np.ndarray | None,
               x0: np.ndarray, lam_x: np.ndarray | None, lam_g: np.ndarray | None, solver: str,
               counter: list[int]) -> _Attempt:
        solvers = self.solvers(layout, scene)
        nlp = solvers.nlp
        fsp, boxes = self._parameters(nlp, scene, target)
        lbx, ubx = self._bounds(nlp, qf)
        x0 = np.clip(x0, lbx, ubx)
        P = nlp.pack(fsp, target, boxes)
        counter[0] += 1
        sol = solvers.solve_weighted(solver, P, lbx, ubx, x0, lam_x, lam_g)
        if self.config.mode == "cascade":
            # The weighted solution seeds the cascade (levels 2, 3, 4 then warm-start each other).
            seed = sol.x if sol.success else x0
            casc = solvers.solve_cascade(lambda w2, e3: nlp.pack(fsp, target, boxes, w2, e3), lbx, ubx, seed)
            casc.levels.insert(0, sol.levels[0])
            sol = casc
        self.last_problem = (solvers, P, lbx, ubx, x0)
        return self._check(scene, nlp, sol, target, boxes, P)

    def _check(self, scene: Scene, nlp: WholeBodyNlp, sol: WholeBodySolution, target: np.ndarray,
               boxes: list[Box], P: np.ndarray) -> _Attempt:
        lay = nlp.layout
        sl = nlp.slices()
        poses = sol.x[sl["p"]].reshape(-1, 3)
        steps = [Footstep(s, float(p[0]), float(p[1]), float(p[2])) for s, p in zip(lay.footsteps.sides(), poses)]
        fp = verify_plan(steps, scene, self.config.footsteps)
        ground = [scene.start_pose(other_side(lay.first))] + [p for p in poses]
        side_a = reference_side(lay.first, lay.n)
        pv = verify_posture(self.robot, self.config, scene.foot, sol.x[sl["qj"]], side_a, ground[-2],
                            ground[-1], lay.hand, target, boxes, self.collision, self._data)
        return _Attempt(lay, sol, steps, pv, fp.ok, fp.violations, P, fp.min_feet_distance, fp.min_obstacle_distance)

    def _plan_cold(self, scene: Scene, target: np.ndarray, side: Side, first: Side, qf: np.ndarray | None,
                   sig: tuple, counter: list[int], t0: float) -> Plan:
        cfg = self.config
        b = cfg.footsteps.bounds
        stance = self._stance_goal(scene, target, side)
        mid = 0.5 * (scene.left[:2] + scene.right[:2])
        th0 = scene.right[2] + 0.5 * wrap_angle(scene.left[2] - scene.right[2])
        path = stance_path(mid, stance, list(scene.obstacles))
        traj, n_est = trajectory(path, th0, stance[2], b)
        support = scene.start_pose(other_side(first))
        best: _Attempt | None = None
        failures: list[str] = []
        for n in range(max(1, n_est - 1), n_est + cfg.max_extra_steps + 1):
            layout = self._layout(scene, n, first, side)
            laid = lay_footsteps(traj, n, first, b.width_nominal)
            q0 = relative_parameters(support, laid)
            qj0 = self.q_ref if qf is None else qf
            x0 = np.concatenate([q0, laid.reshape(-1), qj0, [0.5]])
            att = self._solve(scene, layout, target, qf, x0, None, None, "ipopt", counter)
            if att.ok:
                self._warm = WholeBodyWarm(sig, layout, att.sol.x, att.sol.levels[-1].lam_x,
                                           att.sol.levels[-1].lam_g, target.copy())
                return self._finish(scene, att, counter, t0, warm=False)
            failures.append(f"{n} steps: {att.why}")
            if best is None or att.posture.hand_error < best.posture.hand_error:
                best = att
        raise InfeasibleError("no verified whole-body plan reaches the target: " + "; ".join(failures[-3:]))

    def _finish(self, scene: Scene, att: _Attempt, counter: list[int], t0: float, warm: bool) -> Plan:
        sol = att.sol
        last = sol.levels[-1]
        if warm:
            self._warm = replace(self._warm, x=sol.x, lam_x=last.lam_x, lam_g=last.lam_g,  # type: ignore[arg-type]
                                 target=np.asarray(scene.goal.point, float))  # type: ignore[union-attr]
        stats = PlanStats(solve_ms=sol.solve_ms, total_ms=1e3 * (time.perf_counter() - t0),
                          iterations=sol.iterations, solver=last.solver, status=sol.status, warm=warm,
                          verified=True, cost=last.f, solves=counter[0])
        nlp = self.solvers(att.layout, scene).nlp
        qj = sol.x[nlp.slices()["qj"]]
        pv = att.posture
        result = WholeBodyResult(
            posture={name: float(v) for name, v in zip(self.robot.joint_names, qj, strict=True)},
            base=tuple(float(v) for v in pv.q[:7]),
            hand=tuple(float(v) for v in pv.hand),  # type: ignore[arg-type]
            hand_side=att.layout.hand,
            target=tuple(float(v) for v in scene.goal.point),  # type: ignore[arg-type,union-attr]
            com=tuple(float(v) for v in pv.com),  # type: ignore[arg-type]
            residuals=dict(sol.residuals),
            mode=sol.mode,
            levels=tuple(LevelStats(r.status, r.iterations, r.solve_ms, r.eval_ms) for r in sol.levels),
            posture_check={"hand_error": pv.hand_error, "com_margin": pv.com_margin,
                           "min_box_distance": _fin(pv.min_box_distance),
                           "min_self_distance": _fin(pv.min_self_distance),
                           **_exact_json(pv, self._selected_pairs)},
        )
        return Plan(tuple(att.steps), scene.foot, stats, pv.hand_error, 0.0, 0, (), att.min_feet_distance,
                    att.min_obstacle_distance, result)


def _exact_json(pv: PostureVerification, selected: frozenset[tuple[str, str]]) -> dict:
    """The exact (URDF shapes) distances of a verified posture, for the plan JSON [m]:
    all checked self pairs, the pairs of the NLP's selected sphere pairs, the boxes."""
    if pv.exact is None:
        return {}
    closest = min(pv.exact.self_pairs, key=lambda p: p.distance, default=None)
    sel = [p.distance for p in pv.exact.self_pairs if (p.a, p.b) in selected]
    return {"exact_min_self_distance": _fin(pv.exact.min_self),
            "exact_min_selected_self_distance": _fin(min(sel, default=float("inf"))),
            "exact_closest_self_pair": None if closest is None else [closest.a, closest.b],
            "exact_min_box_distance": _fin(pv.exact.min_box)}


def _fin(v: float) -> float | None:
    return v if math.isfinite(v) else None
