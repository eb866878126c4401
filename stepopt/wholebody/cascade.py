"""Strict priorities: the whole-body NLP as a list of levels of terms, solved level by level.

A :class:`Level` is a list of terms, footstep (:class:`~stepopt.nlp.term.Term`) or body
(:class:`~stepopt.wholebody.term.BodyTerm`); :func:`default_levels` sorts them into the paper's
hierarchy:

1. hard: step bounds, chain, footprint separations, sole ``B`` on its footprint, joint limits;
2. inequalities: CoM in the support polygon, body–box and self-collision pairs;
3. the hand task;
4. the reference posture and small steps.

The weighted mode (one NLP: every row hard, every residual in one sum) ignores the levels. The
cascade solves, for ``k = 2 … L``, from the previous level's solution (IPOPT, on the inlined NLP),

    min  ‖w‖² + ‖r_k‖² + 10⁻⁶ ‖r_{>k}‖²
    s.t. level 1 rows,          lb - w ≤ g_k ≤ ub + w,  w ≥ 0        (level k's rows, slacked)
         lb - w_j* - δ ≤ g_j ≤ ub + w_j* + δ                         (rows of levels 2 … k-1)
         |r_j - r_j*| ≤ δ                                             (residuals of levels 2 … k-1)

with ``w_j*``, ``r_j*`` the optimal slacks and residuals of the levels above and ``δ`` the
cascade tolerance: a lower level cannot degrade a higher one by more than ``δ`` (the tiny
``10⁻⁶`` term only regularises the null space). A level whose rows the start already meets
is skipped (its slacks are 0).
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.nlp.solver import FEASIBILITY, IpoptSolver, SolveResult
from stepopt.nlp.term import Term
from stepopt.wholebody.problem import WholeBodyPacked, WholeBodySymbolic
from stepopt.wholebody.term import BodyTerm

REGULARIZATION = 1e-4
"""Weight of the lower levels' (weighted) residuals in a level's objective: with the posture weight 1e-2 the
posture enters a level's objective with 1e-6 (it regularises the null space; much less and IPOPT crawls)."""

AnyTerm = Term | BodyTerm


@dataclass(frozen=True)
class Level:
    """One priority level: its name, the terms whose rows are at this level and those whose costs are."""

    name: str
    rows: tuple[AnyTerm, ...]
    costs: tuple[AnyTerm, ...]

    @property
    def terms(self) -> tuple[AnyTerm, ...]:
        """Every term of the level."""
        return tuple(dict.fromkeys(self.rows + self.costs))


def _has_residuals(term: AnyTerm) -> bool:
    base = BodyTerm if isinstance(term, BodyTerm) else Term
    return type(term).residuals is not base.residuals


def level_of(term: AnyTerm, lowest: int) -> int:
    """The level of a term's rows: a body term's ``level``; a footstep term's ``level`` attribute if it has
    one, else 1 (hard)."""
    lv = getattr(term, "level", None)
    return int(lv) if lv is not None else 1


def cost_level_of(term: AnyTerm, lowest: int) -> int:
    """The level of a term's cost: its ``cost_level`` attribute if it has one (a body term whose cost only
    regularises an auxiliary variable gives ``lowest``), else its rows' level for a body term and ``lowest``
    for a footstep term (small steps)."""
    lv = getattr(term, "cost_level", None)
    if lv is not None:
        return lowest if lv == "lowest" else int(lv)
    return int(term.level) if isinstance(term, BodyTerm) else lowest


def default_levels(step_terms: Sequence[Term], body_terms: Sequence[BodyTerm]) -> tuple[Level, ...]:
    """The terms by level (see the module docstring); empty levels are dropped."""
    names = {1: "hard", 2: "inequalities", 3: "hand", 4: "posture"}
    terms: list[AnyTerm] = [*step_terms, *body_terms]
    lowest = max([4, *(t.level for t in body_terms)])
    rows: dict[int, list[AnyTerm]] = {}
    costs: dict[int, list[AnyTerm]] = {}
    for t in terms:
        if isinstance(t, BodyTerm) or type(t).rows is not Term.rows:
            rows.setdefault(level_of(t, lowest), []).append(t)
        if _has_residuals(t):
            costs.setdefault(cost_level_of(t, lowest), []).append(t)
    keys = sorted(set(rows) | set(costs))
    return tuple(Level(names.get(k, f"level {k}"), tuple(rows.get(k, ())), tuple(costs.get(k, ()))) for k in keys)


class _Indices:
    """Rows and residuals of each level in the inlined problem's ``g`` and ``r``."""

    def __init__(self, problem: WholeBodySymbolic, levels: Sequence[Level]) -> None:
        lay = problem.layout
        cap = lay.cap
        N = cap.steps
        step_terms = lay.steps.terms
        nres = [t.n_residuals(cap) for t in step_terms]
        res_off = np.cumsum([0, *nres])
        n_step_res = N * int(res_off[-1])
        self.rows: list[NDArray[np.int64]] = []
        self.res: list[NDArray[np.int64]] = []
        for level in levels:
            rows: list[NDArray[np.int64]] = []
            res: list[NDArray[np.int64]] = []
            for t in level.rows:
                if isinstance(t, BodyTerm):
                    rs = lay.body.row_slices[lay.body.terms.index(t)]
                    rows.append(lay.steps.n_rows + np.arange(rs.start, rs.stop))
                else:
                    rows.append(lay.steps.rows_of(t).reshape(-1))
            for t in level.costs:
                if isinstance(t, BodyTerm):
                    es = lay.body.residual_slices[lay.body.terms.index(t)]
                    res.append(n_step_res + np.arange(es.start, es.stop))
                else:
                    i = step_terms.index(t)
                    per = np.arange(res_off[i], res_off[i + 1])
                    res.append((np.arange(N)[:, None] * int(res_off[-1]) + per[None, :]).reshape(-1))
            self.rows.append(np.concatenate(rows).astype(np.int64) if rows else np.zeros(0, dtype=np.int64))
            self.res.append(np.concatenate(res).astype(np.int64) if res else np.zeros(0, dtype=np.int64))


@dataclass
class LevelProblem:
    """The NLP of one cascade level (inlined): ``x = (x_wb, w)``, ``P = (P_wb, s, r*)`` (see the module docstring)."""

    k: int
    x: ca.SX
    P: ca.SX
    f: ca.SX
    g: ca.SX
    n_slack: int
    hard: NDArray[np.int64]
    own: NDArray[np.int64]
    above: NDArray[np.int64]
    above_res: NDArray[np.int64]
    layout: object

    def as_dict(self) -> dict[str, ca.SX]:
        return {"x": self.x, "p": self.P, "f": self.f, "g": self.g}


def level_problem(problem: WholeBodySymbolic, levels: Sequence[Level], k: int) -> LevelProblem:
    """Level ``k`` (0-based, ``k ≥ 1``) of the cascade on the inlined problem (pure)."""
    ix = _Indices(problem, levels)
    g, r = problem.g, problem.r
    own = ix.rows[k]
    above = np.concatenate([ix.rows[j] for j in range(1, k)] or [np.zeros(0, dtype=np.int64)]).astype(np.int64)
    above_res = np.concatenate([ix.res[j] for j in range(1, k)] or [np.zeros(0, dtype=np.int64)]).astype(np.int64)
    below_res = np.concatenate([ix.res[j] for j in range(k + 1, len(levels))] or [np.zeros(0, dtype=np.int64)]).astype(
        np.int64
    )
    soft = set(own.tolist()) | set(above.tolist())
    hard = np.array([i for i in range(int(g.numel())) if i not in soft], dtype=np.int64)
    w = ca.SX.sym("w", own.size)
    s = ca.SX.sym("s_above", above.size)
    rs = ca.SX.sym("r_above", above_res.size)
    x = ca.vertcat(problem.x, w)
    P = ca.vertcat(problem.P, s, rs)
    g_own, g_above = g[own.tolist()], g[above.tolist()]
    rows = [g[hard.tolist()], g_own + w, g_own - w, g_above + s, g_above - s, r[above_res.tolist()] - rs]
    f = ca.sumsqr(w) + ca.sumsqr(r[ix.res[k].tolist()]) + REGULARIZATION * ca.sumsqr(r[below_res.tolist()])
    return LevelProblem(k, x, P, f, ca.vertcat(*rows), own.size, hard, own, above, above_res, problem.layout)


def level_packed(
    lp: LevelProblem, packed: WholeBodyPacked, s: NDArray[np.float64], r_star: NDArray[np.float64], tolerance: float
) -> WholeBodyPacked:
    """The numbers of level ``lp`` from the whole-body solve's and the kept slacks ``s = w* + δ`` and residuals."""
    lb, ub = packed.lbg, packed.ubg
    inf_o, inf_a = np.full(lp.own.size, np.inf), np.full(lp.above.size, np.inf)
    band = np.full(lp.above_res.size, tolerance)
    lbg = np.concatenate([lb[lp.hard], lb[lp.own], -inf_o, lb[lp.above], -inf_a, -band])
    ubg = np.concatenate([ub[lp.hard], inf_o, ub[lp.own], inf_a, ub[lp.above], band])
    return WholeBodyPacked(
        np.concatenate([packed.P, s, r_star]),
        np.concatenate([packed.lbx, np.zeros(lp.n_slack)]),
        np.concatenate([packed.ubx, np.full(lp.n_slack, np.inf)]),
        lbg,
        ubg,
        packed.n,
        packed.reference,
    )


def row_violation(g: NDArray[np.float64], lb: NDArray[np.float64], ub: NDArray[np.float64]) -> NDArray[np.float64]:
    """``max(0, lb - g, g - ub)`` per row."""
    return np.maximum(0.0, np.maximum(lb - g, g - ub))


@dataclass
class CascadeResult:
    """The cascade's runs (one per level solved) and the kept slacks and residuals."""

    x: NDArray[np.float64]
    levels: list[SolveResult]
    success: bool
    slack: dict[int, float]
    residuals: dict[int, NDArray[np.float64]]


def solve_cascade(
    problem: WholeBodySymbolic,
    levels: Sequence[Level],
    solvers: Sequence[IpoptSolver],
    packed: WholeBodyPacked,
    x0: NDArray[np.float64],
    tolerance: float,
) -> CascadeResult:
    """Solve levels ``2 … L`` in turn from ``x0`` (see the module docstring).

    Args:
        problem: The inlined whole-body NLP.
        levels: The levels.
        solvers: IPOPT on :func:`level_problem` of every level ``1 … L-1`` (0-based), in order.
        packed: The whole-body solve's numbers.
        x0: Start (the weighted solution).
        tolerance: ``δ``.
    """
    ix = _Indices(problem, levels)
    gr = ca.Function("wholebody_g_r", [problem.x, problem.P], [problem.g, problem.r])
    x = np.asarray(x0, dtype=float).copy()
    s_kept: list[NDArray[np.float64]] = []
    r_kept: list[NDArray[np.float64]] = []
    runs: list[SolveResult] = []
    slack: dict[int, float] = {}
    res: dict[int, NDArray[np.float64]] = {}
    for k, solver in zip(range(1, len(levels)), solvers, strict=True):
        lp = solver.problem
        assert isinstance(lp, LevelProblem) and lp.k == k
        g, r = (np.array(v).reshape(-1) for v in gr(x, packed.P))
        own = ix.rows[k]
        start_ok = (
            float(np.max(row_violation(g, packed.lbg, packed.ubg), initial=0.0)) <= FEASIBILITY
            and float(np.max(np.maximum(packed.lbx - x, x - packed.ubx), initial=0.0)) <= FEASIBILITY
        )
        if own.size and not ix.res[k].size and start_ok:
            runs.append(
                SolveResult(
                    x.copy(), np.zeros(x.size), np.zeros(0), 0.0, True, "Feasible_Start", 0, 0.0, solver.name, False
                )
            )
        else:
            lpk = level_packed(
                lp, packed, np.concatenate(s_kept or [np.zeros(0)]), np.concatenate(r_kept or [np.zeros(0)]), tolerance
            )
            w0 = row_violation(g[own], packed.lbg[own], packed.ubg[own])
            out = solver.solve(lpk, np.concatenate([x, w0]))
            out.x = out.x[: x.size]
            out.lam_x = out.lam_x[: x.size]
            runs.append(out)
            if not out.success:
                return CascadeResult(out.x, runs, False, slack, res)
            x = out.x
            g, r = (np.array(v).reshape(-1) for v in gr(x, packed.P))
        w = row_violation(g[own], packed.lbg[own], packed.ubg[own])
        slack[k] = float(w.max(initial=0.0))
        res[k] = r[ix.res[k]]
        s_kept.append(w + tolerance)
        r_kept.append(r[ix.res[k]])
    return CascadeResult(x, runs, True, slack, res)
