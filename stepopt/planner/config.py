"""Planner parameters (frozen dataclasses), loadable from TOML."""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any, Literal

from stepopt.config import from_dict, from_toml
from stepopt.footsteps.bounds import StepBounds
from stepopt.nlp.capacity import CapacityClasses
from stepopt.nlp.gnsqp_options import SqpOptions


@dataclass(frozen=True)
class Margins:
    """Clearances the plan keeps, on the exact geometry.

    Attributes:
        feet: Between two footprints on the ground at the same time [m].
        obstacle: Between a footprint and a hole or box footprint [m].
        bar: Between a footprint and a bar's ground footprint [m].
    """

    feet: float = 0.01
    obstacle: float = 0.02
    bar: float = 0.02


@dataclass(frozen=True)
class Weights:
    """Objective weights ``J = w_xy‖m - g‖² + w_θ(θ_m - θ_g)² + w_reg Σ‖q_i - q̄_i‖² + w_final‖q_n - q̄_n‖²``.

    ``m, θ_m``: midpoint and mean heading of the last two footprints; ``q̄``: step in place.
    """

    goal_xy: float = 1.0
    goal_theta: float = 0.25
    step: float = 5e-3
    final_stance: float = 1e-2


@dataclass(frozen=True)
class PlannerConfig:
    """Everything that shapes a footstep plan.

    Attributes:
        bounds: Step reachability limits.
        margins: Exact-geometry clearances.
        weights: Objective weights.
        self_collision: ``"consecutive"`` (feet on the ground together) or ``"all"``
            (every pair of footprints, as in the paper's eq. 8).
        smooth_k: Sharpness of the conservative log-sum-exp separations [1/m].
        smooth_eps: Smoothing ``ε`` of ``|x| ≈ sqrt(x² + ε²)`` in the sole's support function: it
            adds at most ``(a + b) ε`` of conservatism (0.57 mm at 3e-3) and bounds the curvature
            (``~1/ε``) the solvers see at axis-aligned edges (1e-4 made IPOPT stall).
        goal_tolerance_xy: A plan reaches the goal within this distance [m].
        goal_tolerance_theta: ... and this heading error [rad].
        max_steps: Never plan more steps than this.
        max_goal_distance: Goals further than this from the start stance are refused [m].
        solver: ``"auto"`` (fastest verified: SQP, IPOPT fallback), ``"sqp"`` or ``"ipopt"``.
        ipopt_tol: IPOPT convergence tolerance.
        sqp_tol: SQP primal/dual tolerance.
        max_iter: Iteration limit of IPOPT.
        sqp_max_iter: Iteration limit of the SQP (a warm solve needing more falls back to IPOPT).
        qp_max_iter: Iteration limit of each QP (qrqp) inside the SQP.
        compile: Compiled derivatives (C, cached on disk per layout): ``"off"`` (CasADi's virtual
            machine only), ``"sync"`` (a layout not in the cache is compiled on first use) or
            ``"background"`` (loaded when in the cache, else compiled in the background by the
            solver cache's compiler if it has one; the uncompiled solver serves meanwhile).
        deform_warm_start: Spread the goal displacement along the previous steps before a
            warm solve (elastic band), instead of starting exactly at the previous solution.
        capacity: The prebuilt NLP capacities (step slots, obstacle slots per step, ...).
        slot_radius: An obstacle goes into a step's slots when it comes within this of the
            step's seed [m].
        timeout_ms: Time budget of a replan [ms] (a warm start exists): within it the best verified
            plan that reaches the goal is returned, else :class:`~stepopt.errors.PlanningTimeout`.
        cold_timeout_ms: Time budget of a cold plan [ms].
        fresh_plan_slack: A cold plan must reach the goal within this fraction of the tolerances
            (room for the next replan, with the goal moved a little, not to start at the edge). The goal is a
            cost, so a plan ends where it balances the step regularisation, typically 1-4 mm and 5-9 mrad from
            the goal; at 0.25 (2.5 mm, 5 mrad) the step-count search added steps only to shave that heading
            error: ``bench cold``'s 247 plans had 3840 steps, 3546 at 0.5 (p99 202 → 169 ms, max 304 → 207 ms).
        sqp: Options of the real-time SQP.
        global_search: When no stance-path seed gives a verified plan, seed the NLP with the global
            lattice search (and answer ``infeasible`` when the search proves there is no path).
        global_epsilon: That search's ARA* inflation ``ε`` (``SearchParams.epsilon``; the ``stepopt search``
            default is 1.25). Greedier here: the NLP improves the path it gets, and on the cold bench's
            200 random scenes ε = 2 halved the search (max cold plan 1.31 → 0.52 s) for 10 more steps in 8.
    """

    bounds: StepBounds = field(default_factory=StepBounds)
    margins: Margins = field(default_factory=Margins)
    weights: Weights = field(default_factory=Weights)
    self_collision: Literal["consecutive", "all"] = "consecutive"
    smooth_k: float = 500.0
    smooth_eps: float = 3e-3
    goal_tolerance_xy: float = 0.01
    goal_tolerance_theta: float = 0.02
    max_steps: int = 60
    max_goal_distance: float = 12.0
    solver: Literal["auto", "sqp", "ipopt"] = "auto"
    ipopt_tol: float = 1e-8
    sqp_tol: float = 1e-8
    max_iter: int = 200
    sqp_max_iter: int = 10
    qp_max_iter: int = 30
    compile: Literal["off", "sync", "background"] = "background"
    deform_warm_start: bool = False
    capacity: CapacityClasses = field(default_factory=CapacityClasses)
    slot_radius: float = 1.0
    timeout_ms: float = 50.0
    cold_timeout_ms: float = 2000.0
    fresh_plan_slack: float = 0.5
    sqp: SqpOptions = field(default_factory=SqpOptions)
    global_search: bool = True
    global_epsilon: float = 2.0

    def __post_init__(self) -> None:
        if not self.global_epsilon >= 1.0:
            raise ValueError(f"global_epsilon must be >= 1 (an ARA* inflation), got {self.global_epsilon}")

    @classmethod
    def from_dict(cls, d: Mapping[str, Any], where: str = "config") -> PlannerConfig:
        """Build from a nested mapping (``[bounds]``, ``[margins]``, ``[weights]`` tables).

        Raises:
            ConfigError: an unknown option (named, with a suggestion) or a value of the wrong type.
        """
        return from_dict(cls, d, where)

    @classmethod
    def from_toml(cls, path: str | Path) -> PlannerConfig:
        """Load from a TOML file."""
        return from_toml(cls, path)

    @property
    def plan_steps_max(self) -> int:
        """The most steps a plan has, committed ones included: ``max_steps`` or the largest capacity class."""
        return min(self.max_steps, self.capacity.steps[-1])

    def with_solver(self, solver: Literal["auto", "sqp", "ipopt"]) -> PlannerConfig:
        return replace(self, solver=solver)
