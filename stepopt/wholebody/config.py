"""Parameters of the whole-body planner (frozen dataclasses)."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

from stepopt.config import from_dict, from_toml
from stepopt.planner.config import PlannerConfig
from stepopt.wholebody.sqp_options import WholeBodySqpOptions


@dataclass(frozen=True)
class BodySphere:
    """A sphere fixed to a robot frame: centre ``offset`` [m] in ``frame``, radius [m]."""

    name: str
    frame: str
    offset: tuple[float, float, float]
    radius: float


def _s(name: str, frame: str, offset: tuple[float, float, float], radius: float) -> BodySphere:
    return BodySphere(name, frame, offset, radius)


DEFAULT_SPHERES: tuple[BodySphere, ...] = (
    _s("chest", "chest", (-0.02, 0.0, 0.13), 0.17),
    _s("head", "head", (0.0, 0.0, 0.095), 0.12),
    _s("waist", "base_link", (-0.01, 0.0, 0.06), 0.14),
    _s("l_thigh", "l_thigh", (0.0, 0.0, -0.15), 0.07),
    _s("r_thigh", "r_thigh", (0.0, 0.0, -0.15), 0.07),
    _s("l_knee", "l_shank", (0.0, 0.0, 0.0), 0.07),
    _s("r_knee", "r_shank", (0.0, 0.0, 0.0), 0.07),
    _s("l_shin", "l_shank", (0.0, 0.0, -0.15), 0.06),
    _s("r_shin", "r_shank", (0.0, 0.0, -0.15), 0.06),
    _s("l_elbow", "l_forearm", (0.0, 0.0, 0.0), 0.05),
    _s("r_elbow", "r_forearm", (0.0, 0.0, 0.0), 0.05),
    _s("l_forearm", "l_forearm", (0.0, 0.0, -0.14), 0.05),
    _s("r_forearm", "r_forearm", (0.0, 0.0, -0.14), 0.05),
    _s("l_palm", "l_hand", (0.0, 0.0, -0.04), 0.04),
    _s("r_palm", "r_hand", (0.0, 0.0, -0.04), 0.04),
    _s("l_hand", "l_hand", (0.0, 0.0, -0.07), 0.06),
    _s("r_hand", "r_hand", (0.0, 0.0, -0.07), 0.06),
)
"""Simple body shapes of the HRP-2-class model (frame names of models/robot/hrp2like.urdf)."""

DEFAULT_BOX_SPHERES: tuple[str, ...] = (
    "chest",
    "head",
    "waist",
    "l_thigh",
    "r_thigh",
    "l_knee",
    "r_knee",
    "l_shin",
    "r_shin",
    "l_elbow",
    "r_elbow",
    "l_forearm",
    "r_forearm",
    "l_palm",
    "r_palm",
)
"""Spheres kept away from boxes (tables, shelves). The palms too: their sphere covers the upper
two thirds of the hand 5 to 13 cm above the grasp point, so an object lying on a box stays
reachable while the hand and forearm shapes stay out of the box (the exact check on the URDF
shapes found them 17 mm inside a shelf when only the torso, legs and elbows were kept out)."""

DEFAULT_SELF_PAIRS: tuple[tuple[str, str], ...] = tuple(
    (a, b) for a in ("l_hand", "r_hand") for b in ("chest", "waist", "l_thigh", "r_thigh")
) + tuple((a, b) for a in ("l_elbow", "r_elbow") for b in ("chest", "waist"))
"""Body self-collision pairs (hands and elbows against the torso and thighs)."""


@dataclass(frozen=True)
class WholeBodyWeights:
    """Weights of the weighted-sum objective

        J = w_hand ‖h(x) - t‖² + w_posture ‖q_j - q_ref‖² + w_step Σ_i ‖q_i - q̄_i‖²

    with ``h`` the gripper position [m], ``t`` the target [m], ``q_j`` the joint angles [rad],
    ``q_ref`` the half-sitting posture and ``q̄_i`` the step in place.
    """

    hand: float = 100.0
    posture: float = 1e-2
    step: float = 1e-2
    segment: float = 1e-4
    """Weight of ``(λ - 1/2)²``, the CoM segment parameter's: it makes the solvers' model of ``λ`` definite (at
    1e-6 the real-time SQP spent its first iterations moving ``λ`` by the trust radius), and biases nothing
    that matters (moving ``λ`` from 0.9 to 0.5 costs 1.6e-5, less than moving the CoM by a centimetre)."""


@dataclass(frozen=True)
class BodyMargins:
    """Clearances of the body constraints.

    Attributes:
        com: The CoM ground projection stays this far inside the support polygon [m].
        box: Body spheres to box (table) surfaces [m].
        self: Between two body spheres of a self-collision pair [m].
    """

    com: float = 0.02
    box: float = 0.02
    self: float = 0.01


@dataclass(frozen=True)
class BodyCapacity:
    """Structure of the prebuilt whole-body NLP's body part (beside the footstep capacity classes).

    Attributes:
        boxes: Box slots: the boxes nearest to the target are kept away from the body spheres
            (every box of the scene is still checked exactly).
    """

    boxes: int = 2

    def __post_init__(self) -> None:
        if self.boxes < 0:
            raise ValueError(f"body capacity {self}: boxes must be >= 0")


@dataclass(frozen=True)
class ExactCollisionCheck:
    """The verification's exact collision check on the URDF's collision shapes (coal).

    Attributes:
        enabled: Check every plan with the real link shapes (:mod:`stepopt.wholebody.collision`).
        self_clearance: Smallest distance between two non-adjacent link shapes [m]
            (0: touching is allowed, penetration is not).
        box_clearance: Smallest distance between any link shape and a box obstacle [m].
    """

    enabled: bool = True
    self_clearance: float = 0.0
    box_clearance: float = 0.0


@dataclass(frozen=True)
class WholeBodyConfig:
    """Everything that shapes a whole-body plan.

    Attributes:
        footsteps: The footstep planner's parameters (bounds, margins, smoothness, solver tolerances).
        weights: Weighted-sum objective weights.
        margins: Body constraint clearances.
        spheres: Body spheres (frame, offset, radius).
        box_spheres: Names of spheres kept away from box obstacles.
        self_pairs: Sphere pairs kept apart (body self-collision).
        mode: ``"weighted"`` (one NLP) or ``"cascade"`` (strict priorities, one NLP per level).
        reach_tolerance: A plan reaches the target when the gripper is this close [m].
        cascade_tolerance: A later cascade level keeps each hand-residual component of the
            earlier level within this band [m] (and inequality slacks within it).
        reach_min_height: Hand targets lower than this are refused [m].
        stance_reach: Initial guess: target this far ahead of the final stance midpoint [m].
        max_extra_steps: Step-count search: at most this many steps above the estimate.
        robot_config: Robot config TOML (``None``: the bundled HRP-2-class model).
        warm_solver: Solver of warm replans: ``"sqp"`` (the real-time SQP, :mod:`stepopt.nlp.gnsqp`, on
            the compiled step and body blocks) or ``"ipopt"`` (warm-start options, primal and dual start).
        solver: Solver of cold plans: ``"auto"`` (the SQP; the step-count search again with IPOPT
            when the SQP verified nothing), ``"sqp"`` or ``"ipopt"``.
        sqp: Options of the real-time SQP (tolerances, iterations, trust region).
        capacity: Box slots of the body part.
        timeout_ms: Time budget of a warm replan [ms], its cold fallback included (a warm attempt that fails
            early leaves the rest to a cold plan): past it, :class:`~stepopt.errors.PlanningTimeout`. Before,
            the fallback ran on the cold budget, and such replans took 100-350 ms in ``bench wholebody``.
        cold_timeout_ms: Time budget of a cold plan [ms] (:class:`~stepopt.errors.PlanningTimeout`).
        polish: A cold plan whose SQP stopped unconverged (iteration limit, deadline) is solved once more, warm
            from itself, and kept if it verifies at a lower cost: the replans that follow start from an
            optimum (whole-body bench, 180 grasps: replan p99 at d = 0.01 m 71 → 42 ms; cold plans +3 ms mean).
        ipopt_max_iter: IPOPT iteration limit of cold solves.
        warm_mu_strategy: Barrier update of warm IPOPT replans: ``"adaptive"`` (Mehrotra
            probing-free quality function: about 3x fewer iterations than ``"monotone"`` on small
            target moves, where the monotone rule walks ``μ`` down from ``warm_mu_init``).
        warm_mu_init: Initial barrier parameter of warm replans.
        warm_bound_push: IPOPT ``warm_start_bound_push`` and ``warm_start_mult_bound_push``.
        warm_acceptable_tol: Warm replans stop at the first iterate whose scaled KKT error is
            below this (IPOPT ``acceptable_tol``, ``acceptable_iter = 1``) with constraints met to
            ``1e-7``: the last iterations only polish the lowest-priority regularisation, and the
            plan is verified exactly anyway. ``0`` disables it.
        warm_fast_steps: Warm replans skip IPOPT's residual check of each linear solve
            (``fast_step_computation``) and its second-order corrections (``max_soc = 0``):
            about 10 % less CPU a replan, the same iteration counts.
        exact_collision: The verification's exact collision check (URDF shapes, coal).
        warm_shift: Warm start of replans: shift the previous footprints by the target's
            horizontal displacement ``Δ``, ``p_i ← p_i + min(1, i/(n-1)) Δ`` (the final stance and
            posture move rigidly with the target, so the hand starts on it) instead of starting
            exactly at the previous solution.
        warm_soft_ms: A warm replan's SQP, this long [ms] after the call began, stops at its first iterate that
            meets every row within ``sqp.accept_viol``, and that iterate is returned if it passes the exact
            checks (else the solve goes on from it): replans sliding down the flat valley of the posture's
            regularisation, 20-37 iterations for a 1-10 cm move, no longer run to 30-100 ms for a cost a few
            per mille lower (docs/wholebody.md: 25 ms cut the max of the rows up to 0.1 m from 34-64 to 28-35
            ms, 20 ms to 22-29, 15 ms the means by 6-12 % more, ``accept_viol`` the max to 19-25). ``0``: off.
        restep_move: A replan with committed steps (:class:`~stepopt.planning.GoalPlanner`, a walking robot) whose
            target moved this far [m] or more from the warm solution's searches the step count again (cold) from
            the stance the committed steps leave; closer, it starts warm from the remaining steps and keeps their
            count. A warm seed of the old count leans towards a far target instead of stepping after it (a ball
            moved 35 cm: final stance 13 cm to the side instead of 23–30 cm).
    """

    footsteps: PlannerConfig = field(default_factory=PlannerConfig)
    weights: WholeBodyWeights = field(default_factory=WholeBodyWeights)
    margins: BodyMargins = field(default_factory=BodyMargins)
    spheres: tuple[BodySphere, ...] = DEFAULT_SPHERES
    box_spheres: tuple[str, ...] = DEFAULT_BOX_SPHERES
    self_pairs: tuple[tuple[str, str], ...] = DEFAULT_SELF_PAIRS
    mode: Literal["weighted", "cascade"] = "weighted"
    reach_tolerance: float = 0.005
    cascade_tolerance: float = 1e-4
    reach_min_height: float = 0.0
    stance_reach: float = 0.38
    max_extra_steps: int = 4
    robot_config: str | None = None
    warm_solver: Literal["sqp", "ipopt"] = "sqp"
    solver: Literal["auto", "sqp", "ipopt"] = "auto"
    sqp: WholeBodySqpOptions = field(default_factory=WholeBodySqpOptions)
    capacity: BodyCapacity = field(default_factory=BodyCapacity)
    timeout_ms: float = 100.0
    cold_timeout_ms: float = 10000.0
    polish: bool = True
    ipopt_max_iter: int = 400
    warm_mu_strategy: Literal["adaptive", "monotone"] = "adaptive"
    warm_mu_init: float = 1e-5
    warm_bound_push: float = 1e-6
    warm_acceptable_tol: float = 1e-3
    warm_shift: bool = True
    warm_fast_steps: bool = True
    restep_move: float = 0.05
    warm_soft_ms: float = 15.0
    exact_collision: ExactCollisionCheck = field(default_factory=ExactCollisionCheck)

    def __post_init__(self) -> None:
        if not self.restep_move >= 0.0:
            raise ValueError(f"wholebody.restep_move = {self.restep_move}: must be >= 0 [m]")
        if not self.warm_soft_ms >= 0.0:
            raise ValueError(f"wholebody.warm_soft_ms = {self.warm_soft_ms}: must be >= 0 [ms] (0: off)")

    def warm_ipopt_options(self) -> dict[str, str | float]:
        """IPOPT options of warm replans (start from the previous primal and dual solution)."""
        opts: dict[str, str | float] = {
            "warm_start_init_point": "yes",
            "warm_start_bound_push": self.warm_bound_push,
            "warm_start_mult_bound_push": self.warm_bound_push,
            "mu_init": self.warm_mu_init,
            "mu_strategy": self.warm_mu_strategy,
        }
        if self.warm_fast_steps:
            opts.update({"fast_step_computation": "yes", "max_soc": 0})
        if self.warm_acceptable_tol > 0.0:
            opts.update(
                {"acceptable_tol": self.warm_acceptable_tol, "acceptable_iter": 1, "acceptable_constr_viol_tol": 1e-7}
            )
        return opts

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "wholebody") -> WholeBodyConfig:
        """Build from a nested mapping (a TOML ``[wholebody]`` table: ``[footsteps]``, ``[weights]``,
        ``[[spheres]]``, ...).

        Raises:
            ConfigError: an unknown option (named, with a suggestion) or a value of the wrong type.
        """
        return from_dict(cls, d, where)

    @classmethod
    def from_toml(cls, path: str | Path, table: str = "wholebody") -> WholeBodyConfig:
        """Load from ``[table]`` of a TOML file (the whole file if the table is absent)."""
        return from_toml(cls, path, table)

    def sphere(self, name: str) -> BodySphere:
        """The sphere called ``name``."""
        for s in self.spheres:
            if s.name == name:
                return s
        raise KeyError(f"no body sphere {name!r} in WholeBodyConfig.spheres")
