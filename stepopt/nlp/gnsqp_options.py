"""Options of the real-time SQP (:mod:`stepopt.nlp.gnsqp`)."""

from __future__ import annotations

from dataclasses import dataclass


@dataclass(frozen=True)
class SqpOptions:
    """Options of :class:`~stepopt.nlp.gnsqp.SqpSolver`.

    Attributes:
        max_iter: SQP iterations of one solve.
        tol_step: Converged when a full step has ``‖d‖∞`` below this [m, rad] with the rows met.
        tol_f: ... or when a full step changes the objective by less than this with the rows met (a
            slow slide along a nearly flat valley: the rest of it is worth less than this).
        tol_viol: Largest row violation [m, rad] of a converged point.
        accept_viol: Largest row violation [m, rad] of a point where the solve stopped unconverged
            (iteration limit, deadline) that is still offered to the exact check: the smooth rows are
            conservative by up to ``(a + b) ε`` (0.6 mm), so such a point usually verifies, and only a
            verified plan leaves the planner.
        mult_floor: Multipliers below this are taken as inactive when seeding the QP's working set.
        line_search: Armijo backtracking on the ℓ1 merit ``f + μ Σ viol`` (off: full steps).
        min_alpha: Smallest step of the backtracking.
        screen: Inequality rows with more slack than this [m] and no multiplier are left out of
            the QP (put back if a step violates them); ``inf`` keeps every row. Halves the QP.
        elastic: When a linearisation is infeasible (a cold start inside an obstacle), solve the QP
            again with its inequality rows soft; the merit then drives their violation to zero.
        exact_hessian: Use the Lagrangian Hessian (the constraints' curvature: quadratic
            convergence near the solution); an iteration whose condensed Hessian is not positive
            definite falls back to Gauss–Newton. Off: Gauss–Newton throughout (linear rate ~0.3).
        exact_viol: The exact Hessian is used once the rows' largest violation is below this [m]
            (far from feasibility, e.g. a cold start through obstacles, the multipliers are poor and
            the convex Gauss–Newton model steers better).
        second_order: When the merit rejects a full step, try a second-order correction first (one
            more QP, with the rows' curvature along the step; against the Maratos effect).
        qp_iter_limit: DAQP's iteration limit per QP.
        trust_radius: Largest change of a link component in one iteration [m, rad] (a box trust
            region in the QP's bounds; cold starts far from a solution take shorter, better-modelled
            steps). Halved to the accepted step after a backtracking, doubled back after full steps.
        min_radius: Smallest trust radius [m, rad].
        mirror_warm: A warm solve whose augmented model fails takes the mirrored Hessian ``V |Λ| Vᵀ`` instead
            of the shift ``H + (10⁻⁶ − λ_min) I`` (:meth:`SqpSolver._convexified`). Table I: p99 / max of the
            0.2 m row 15.6 / 22.1 → 12.3 / 14.6 ms. Cold solves keep the shift: mirrored there, one cold
            plan of ``bench cold`` took 1.6 s instead of 0.19 s.
        stuck_iter: Stop (``infeasible``) when the largest row violation stayed flat (within a factor
            ``1 + stuck_ratio``) and above ``exact_viol`` over this many accepted iterations: the iterates sit at an
            infeasible stationary point of the merit (a sole pressed against an obstacle it cannot pass),
            and the remaining iterations cannot verify (``bench cold``: failed cold solves ran 10 more
            iterations, 30 ms, at a constant 1.7 cm violation). 0: never.
        stuck_ratio: See ``stuck_iter``.
    """

    max_iter: int = 30
    tol_step: float = 1e-5
    tol_f: float = 1e-8
    tol_viol: float = 1e-7
    accept_viol: float = 1e-5
    mult_floor: float = 1e-9
    line_search: bool = True
    min_alpha: float = 1e-3
    screen: float = 0.05
    elastic: bool = True
    exact_hessian: bool = True
    exact_viol: float = 1e-2
    second_order: bool = True
    qp_iter_limit: int = 1000
    trust_radius: float = 0.2
    min_radius: float = 1e-3
    mirror_warm: bool = True
    stuck_iter: int = 4
    stuck_ratio: float = 0.1
