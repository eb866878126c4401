"""Planner parameters (frozen dataclasses), loadable from TOML."""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, field, fields, replace
from pathlib import Path
from typing import Any, Literal

from stepopt.errors import SceneError
from stepopt.footsteps.bounds import StepBounds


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
        compile: Compile the SQP solver's derivatives to C: ``"off"``, ``"sync"`` (on first
            use, about 10 s per problem size, cached on disk) or ``"background"`` (the
            uncompiled solver serves meanwhile).
        deform_warm_start: Spread the goal displacement along the previous steps before a
            warm solve (elastic band), instead of starting exactly at the previous solution.
    """

    bounds: StepBounds = field(default_factory=StepBounds)
    margins: Margins = field(default_factory=Margins)
    weights: Weights = field(default_factory=Weights)
    self_collision: Literal["consecutive", "all"] = "consecutive"
    smooth_k: float = 500.0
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
    compile: Literal["off", "sync", "background"] = "off"
    deform_warm_start: bool = False

    @classmethod
    def from_dict(cls, d: dict[str, Any]) -> "PlannerConfig":
        """Build from a nested dict (``[bounds]``, ``[margins]``, ``[weights]`` tables)."""
        sub = {"bounds": StepBounds, "margins": Margins, "weights": Weights}
        kwargs: dict[str, Any] = {}
        known = {f.name for f in fields(cls)}
        for key, value in d.items():
            if key not in known:
                raise SceneError(f"config.{key}", f"unknown planner option; known: {sorted(known)}")
            if key in sub:
                sub_known = {f.name for f in fields(sub[key])}
                bad = set(value) - sub_known
                if bad:
                    raise SceneError(f"config.{key}.{sorted(bad)[0]}", f"unknown option; known: {sorted(sub_known)}")
                kwargs[key] = sub[key](**value)
            else:
                kwargs[key] = value
        cfg = cls(**kwargs)
        if cfg.self_collision not in ("consecutive", "all"):
            raise SceneError("config.self_collision", "must be 'consecutive' or 'all'")
        if cfg.compile not in ("off", "sync", "background"):
            raise SceneError("config.compile", "must be 'off', 'sync' or 'background'")
        if cfg.solver not in ("auto", "sqp", "ipopt"):
            raise SceneError("config.solver", "must be 'auto', 'sqp' or 'ipopt'")
        return cfg

    @classmethod
    def from_toml(cls, path: str | Path) -> "PlannerConfig":
        """Load from a TOML file."""
        with open(path, "rb") as f:
            return cls.from_dict(tomllib.load(f))

    def with_solver(self, solver: Literal["auto", "sqp", "ipopt"]) -> "PlannerConfig":
        return replace(self, solver=solver)
