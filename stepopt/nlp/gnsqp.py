"""The real-time solver: an SQP on the mapped step blocks, its QPs condensed and warm-started.

At an iterate ``x = (q, p)`` of the first ``m`` steps (:mod:`stepopt.nlp.blocks`: ``f``, ``∇f``,
the rows ``g``, their Jacobian ``J`` and the Lagrangian Hessian ``H = ∇²(f + λᵀg)`` in one C
call), the step ``d = (d_q, d_p)`` solves the QP

    min_d  ½ dᵀ H d + ∇fᵀ d
    s.t.   g_E + J_E d = 0                      (the chain rows of the free poses)
           lbg - g ≤ J_R d ≤ ubg - g            (the other live rows)
           lbx - x ≤ d ≤ ubx - x                (free variables; fixed ones stay)

*condensed* onto the free links ``q``: the chain rows are unit lower block-triangular in the
free poses (``L = ∂g_E/∂p_F``), so ``d_p = M d_q + m`` with ``M = -L⁻¹ J_{E,q}``,
``m = -L⁻¹ g_E`` (one triangular solve, LAPACK ``dtrtrs``), and the QP is dense in ``d_q`` only
(~3 variables per step). DAQP (dual active set) solves it, its working set seeded from the
signs of the previous multipliers (the previous iteration's, or the previous call's: warm
start). When the condensed Hessian is not positive definite (a Cholesky fails), that iteration
uses the Gauss–Newton Hessian ``Σ 2 J_rᵀ J_r``; rows with more than ``screen`` slack are left
out of the QP; an infeasible linearisation is solved again with soft rows (elastic mode).

Globalisation: the ℓ1 merit ``φ = f + μ Σ viol`` with Armijo backtracking, ``μ`` by Powell's rule
``μ_k = max(μ̂_k, (μ_{k-1} + μ̂_k)/2)``, ``μ̂_k = 1.1 ‖λ_k‖∞``: never below the multipliers (the step
is then a descent direction of ``φ``), but free to come down after them. A ``μ`` kept at its largest
value (the first iteration's, after a goal jump) punished the second-order violation of every later
step along a curved row, and the line search cut those steps to ~3 %: a crawl to the deadline
(Table I at d = 0.2 m: p99 23 → 14 ms). It stops when a full
step has ``‖d‖∞ ≤ tol_step`` with the rows met (``converged``), at the iteration limit, or at the
deadline (``deadline``), checked between iterations (an iteration is about a millisecond).
The multipliers of the eliminated chain rows come back from stationarity in the free poses,
``Lᵀ λ_E = -(∇f + H d + J_Rᵀ λ_R)_{p_F}``, so a warm start has all of them.
"""

from __future__ import annotations

import threading
import time
from contextlib import AbstractContextManager
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray
from scipy.linalg.lapack import dpotrf, dtrtrs
from threadpoolctl import ThreadpoolController

from stepopt.nlp.blocks import BlockEvaluator, Evaluation
from stepopt.nlp.gnsqp_options import SqpOptions
from stepopt.nlp.problem import Packed, ProblemLayout
from stepopt.nlp.solver import SolveResult

_ACTIVE, _LOWER, _EQ, _SOFT = 1, 2, 5, 8  # DAQP sense flags


@dataclass(frozen=True)
class Iteration:
    """One SQP iteration, as traced (:attr:`SqpSolver.trace`).

    Attributes:
        k: Iteration number (from 1).
        step: ``‖d‖∞`` of the full step [m, rad].
        alpha: Step length taken.
        f: Objective at the new point.
        viol: Largest row violation at the new point.
        rows: Rows in the QP (after screening).
        model: The QP's Hessian: ``exact``, ``augmented`` (exact plus ``ρ A_Wᵀ A_W``), ``shifted`` or
            ``gauss-newton``.
    """

    k: int
    step: float
    alpha: float
    f: float
    viol: float
    rows: int
    model: str


@dataclass(frozen=True)
class _Reduced:
    """One solve restricted to the first ``m`` steps (the rest are parked: fixed and released)."""

    m: int
    sel: NDArray[np.int64]  # indices of x_m in the full x
    P: NDArray[np.float64]
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]


_BLAS: list[ThreadpoolController] = []


def _single_threaded_blas() -> AbstractContextManager[object]:
    """BLAS on one thread for the duration of a solve: its matrices are ~60×60, where OpenBLAS's
    threads cost more than they give (measured: a 0.7 ms warm solve took 8 ms with 2 threads)."""
    if not _BLAS:
        _BLAS.append(ThreadpoolController())
    return _BLAS[0].limit(limits=1, user_api="blas")


def _violation(g: NDArray[np.float64], lo: NDArray[np.float64], hi: NDArray[np.float64]) -> NDArray[np.float64]:
    return np.maximum(lo - g, 0.0) + np.maximum(g - hi, 0.0)


def _solve_unit_lower(L: NDArray[np.float64], b: NDArray[np.float64], trans: int) -> NDArray[np.float64]:
    """``L y = b`` (``trans=0``) or ``Lᵀ y = b`` (``trans=1``), ``L`` unit lower triangular."""
    y, info = dtrtrs(L, b, lower=1, trans=trans, unitdiag=1)
    if info != 0:
        raise np.linalg.LinAlgError(f"dtrtrs info {info}")
    return y


def _as_slice(idx: NDArray[np.int64]) -> slice | NDArray[np.int64]:
    """``idx`` as a slice when it is a contiguous increasing range (indexing then gives a view)."""
    if idx.size and int(idx[-1]) - int(idx[0]) == idx.size - 1:
        return slice(int(idx[0]), int(idx[-1]) + 1)
    return idx


def _ix(r: NDArray[np.int64], c: NDArray[np.int64]) -> tuple:
    """An index of the block ``rows r × columns c``: slices where contiguous, else ``np.ix_``."""
    sr, sc = _as_slice(r), _as_slice(c)
    if isinstance(sr, slice) and isinstance(sc, slice):
        return (sr, sc)
    return np.ix_(r, c)


def _positive_definite(H: NDArray[np.float64]) -> bool:
    """Whether a Cholesky factorisation of ``H`` succeeds (LAPACK ``dpotrf``)."""
    _c, info = dpotrf(H, lower=1, clean=0, overwrite_a=0)
    return info == 0


class SqpSolver:
    """The real-time SQP (see the module docstring) on a :class:`BlockEvaluator`.

    Args:
        layout: The problem's layout (it must have a :class:`~stepopt.nlp.terms.chain.Chain`).
        options: Solver options.
        evaluator: The block functions (compiled, or CasADi's virtual machine); see
            :meth:`use_evaluator`.

    Raises:
        ValueError: the layout has no chain term.
    """

    name = "sqp"

    def __init__(self, layout: ProblemLayout, options: SqpOptions, evaluator: BlockEvaluator) -> None:
        from stepopt.nlp.terms.chain import Chain

        chain = [sl for t, sl in zip(layout.terms, layout.row_slices, strict=True) if isinstance(t, Chain)]
        if not chain:
            raise ValueError("the real-time solver eliminates the chain rows: the terms need a Chain")
        self.layout = layout
        self.options = options
        self._chain_row = chain[0].start
        self._ev = evaluator
        self._lock = threading.Lock()
        import daqp

        self._daqp = daqp.solve
        self.trace: list[Iteration] | None = None
        """When a list, every iteration of the next solves is appended to it (for debugging)."""

    @property
    def evaluator(self) -> BlockEvaluator:
        """The block functions in use."""
        return self._ev

    def use_evaluator(self, evaluator: BlockEvaluator) -> None:
        """Switch to other block functions (e.g. compiled ones once their library is built)."""
        self._ev = evaluator

    def _reduce(self, packed: Packed) -> _Reduced:
        N, nr = self.layout.cap.steps, self.layout.nr
        m = self._ev.size_for(max(packed.n, 2))
        if m > N:
            m = N
            if N not in self._ev.sizes:
                raise ValueError(f"the library has no map of {N} steps or less for {packed.n} active steps")
        sel = np.r_[0 : 3 * m, 3 * N : 3 * N + 3 * m]
        nP = self.layout.shared.size + m * self.layout.local.size
        return _Reduced(
            m, sel, packed.P[:nP], packed.lbx[sel], packed.ubx[sel], packed.lbg[: nr * m], packed.ubg[: nr * m]
        )

    def solve(
        self,
        packed: Packed,
        x0: NDArray[np.float64],
        lam_x0: NDArray[np.float64] | None = None,
        lam_g0: NDArray[np.float64] | None = None,
        deadline: float | None = None,
    ) -> SolveResult:
        """Solve from ``x0`` (warm when multipliers are given); stop by ``deadline`` (``perf_counter``)."""
        t0 = time.perf_counter()
        red = self._reduce(packed)
        nr = self.layout.nr
        warm = lam_g0 is not None and lam_x0 is not None
        x = np.clip(np.asarray(x0, dtype=float)[red.sel], red.lbx, red.ubx)
        lam_g = np.zeros(nr * red.m) if lam_g0 is None else np.asarray(lam_g0, dtype=float)[: nr * red.m].copy()
        lam_x = np.zeros(6 * red.m) if lam_x0 is None else np.asarray(lam_x0, dtype=float)[red.sel].copy()
        with self._lock, _single_threaded_blas():
            x, lam_x, lam_g, f, status, it, viol = self._run(red, x, lam_x, lam_g, warm, deadline)
        X = np.array(x0, dtype=float)
        X[red.sel] = x
        LX = np.zeros(packed.lbx.size)
        LX[red.sel] = lam_x
        LG = np.zeros(packed.lbg.size)
        LG[: nr * red.m] = lam_g
        # a feasible point is a candidate even when the solve stopped before converging (iteration limit,
        # deadline): the planner verifies it exactly and checks the goal; the status says which it was
        ok = viol <= (self.options.tol_viol if status == "converged" else self.options.accept_viol) and bool(
            np.all(np.isfinite(x))
        )
        return SolveResult(X, LX, LG, float(f), ok, status, it, 1e3 * (time.perf_counter() - t0), self.name, warm)

    def _run(
        self,
        red: _Reduced,
        x: NDArray[np.float64],
        lam_x: NDArray[np.float64],
        lam_g: NDArray[np.float64],
        warm: bool,
        deadline: float | None,
    ) -> tuple:
        o, ev, m, nr = self.options, self._ev, red.m, self.layout.nr
        P, lbx, ubx, lbg, ubg = red.P, red.lbx, red.ubx, red.lbg, red.ubg
        free = lbx < ubx
        V = np.nonzero(free[: 3 * m])[0]  # free links
        Fp = 3 * m + np.nonzero(free[3 * m :])[0]  # free poses
        k = Fp - 3 * m
        E = (k // 3) * nr + self._chain_row + k % 3  # the chain row of each free pose component
        live = np.isfinite(lbg) | np.isfinite(ubg)
        live[E] = False
        R_all = np.nonzero(live)[0]  # the rows of the QP (before screening)
        rows_all = np.nonzero(np.isfinite(lbg) | np.isfinite(ubg))[0]
        lo_all, hi_all = lbg[rows_all], ubg[rows_all]
        lo_R, hi_R = lbg[R_all], ubg[R_all]
        nV = V.size
        sV, sF = _as_slice(V), _as_slice(Fp)  # contiguous index sets as slices: views, not copies
        ixVV, ixVF, ixFF = (sV, sV), _ix(V, Fp), _ix(Fp, Fp)

        def evaluate(xe: NDArray[np.float64], lam: NDArray[np.float64]) -> Evaluation:
            return ev.evaluate(m, xe, P, lam)

        e = evaluate(x, lam_g)
        fx = e.f  # the objective at x (the trial's value once a step is taken: no evaluation at the end)
        if nV == 0:  # nothing to move: report the point
            viol = float(_violation(e.g[rows_all], lo_all, hi_all).max(initial=0.0))
            return x, lam_x, lam_g, e.f, "converged", 0, viol
        lam_xV = lam_x[V]
        viol_all = _violation(e.g[rows_all], lo_all, hi_all)
        keep = np.zeros(lbg.size, dtype=bool)  # rows put back into the QP by the screening
        mu, it, status = 1.0, 0, "max_iter"
        radius = o.trust_radius  # box trust region on the links' steps [m, rad]
        worst: list[float] = []  # the largest row violation after each accepted iteration
        while it < o.max_iter:
            gR = e.g[R_all]
            slack = np.minimum(gR - lo_R, hi_R - gR)
            near = (slack <= o.screen) | (lam_g[R_all] != 0.0) | keep[R_all]
            R, dropped = R_all[near], R_all[~near]
            lbR, ubR = lbg[R], ubg[R]
            eqR = lbR == ubR
            sense = np.zeros(nV + R.size, dtype=np.int32)
            if warm or it > 0:
                lam = np.concatenate([lam_xV, lam_g[R]])
                sense[lam > o.mult_floor] = _ACTIVE
                sense[lam < -o.mult_floor] = _ACTIVE | _LOWER
            sense[nV:][eqR] = _EQ
            # condensation onto the free links: d_p = M d_q + mv
            J = e.J
            JE, JR = J[E], J[R]
            L = JE[:, sF]
            sol = -_solve_unit_lower(L, np.column_stack([e.g[E], JE[:, sV]]), trans=0)
            mv, M = sol[:, 0], sol[:, 1:]
            JRp = JR[:, sF]
            A = JR[:, sV] + JRp @ M
            shift = JRp @ mv
            xV = x[V]
            bl = np.concatenate([np.maximum(lbx[V] - xV, -radius), lbR - gR[near] - shift])
            bu = np.concatenate([np.minimum(ubx[V] - xV, radius), ubR - gR[near] - shift])
            exact = o.exact_hessian and float(viol_all.max(initial=0.0)) <= o.exact_viol
            model = "exact" if exact else "gauss-newton"
            H, c = self._condensed(e.H if exact else ev.gauss_newton(m, e), e.grad, ixVV, ixVF, ixFF, sV, sF, M, mv)
            if exact and not _positive_definite(H):
                H, c, model = self._convexified(H, c, A, bl, bu, sense, mirror=warm and o.mirror_warm)
            d, lam_qp = self._qp(H, c, A, bu, bl, sense)
            if d is None and o.elastic:
                soft = sense.copy()
                soft[nV:][~eqR] |= _SOFT
                d, lam_qp = self._qp(H, c, A, bu, bl, soft)
            it += 1
            if d is None:
                status = "qp_failed"
                break
            dx = np.zeros_like(x)
            dx[V] = d
            dx[Fp] = M @ d + mv
            lam_try = np.zeros(lbg.size)
            lam_try[R] = lam_qp[nV:]
            # chain multipliers from stationarity in the free poses
            r_p = e.grad[Fp] + (e.H @ dx)[Fp] + JRp.T @ lam_qp[nV:]
            lam_try[E] = -_solve_unit_lower(L, r_p, trans=1)
            step = float(np.max(np.abs(dx), initial=0.0))
            lam_max = 1.1 * float(np.max(np.abs(lam_try), initial=0.0)) + 1e-3
            mu = max(lam_max, 0.5 * (mu + lam_max))  # Powell: mu may come down once the multipliers do
            phi0 = e.f + mu * float(viol_all.sum())
            dphi = float(e.grad @ dx) - mu * float(viol_all.sum())
            final = step <= o.tol_step
            xt = x + dx
            trial: Evaluation | None = None
            if final:
                ft, gt = ev.values(m, xt, P)
            else:
                trial = evaluate(xt, lam_try)
                ft, gt = trial.f, trial.g
            if dropped.size:  # a screened-out row the step violates goes back in: the same QP again
                bad = dropped[(gt[dropped] < lbg[dropped] - o.tol_viol) | (gt[dropped] > ubg[dropped] + o.tol_viol)]
                if bad.size:
                    keep[bad] = True
                    continue
            vt = _violation(gt[rows_all], lo_all, hi_all)
            alpha = 1.0
            if (
                o.second_order
                and o.line_search
                and not final
                and ft + mu * float(vt.sum()) > phi0 + 1e-4 * min(dphi, 0.0) + 1e-12
            ):
                # second-order correction (against the Maratos effect): the same QP with the rows'
                # values at x + d less their linear part, so that their curvature along d is accounted for
                gE_s = gt[E] - JE @ dx
                gR_s = gt[R] - JR @ dx
                m_s = -_solve_unit_lower(L, gE_s, trans=0)
                shift_s = JRp @ m_s
                c_s = c + (e.H[ixVF] + M.T @ e.H[ixFF]) @ (m_s - mv)
                bl_s = np.concatenate([bl[:nV], lbR - gR_s - shift_s])
                bu_s = np.concatenate([bu[:nV], ubR - gR_s - shift_s])
                d_s, lam_s = self._qp(H, c_s, A, bu_s, bl_s, sense)
                if d_s is not None:
                    dx_s = np.zeros_like(x)
                    dx_s[V] = d_s
                    dx_s[Fp] = M @ d_s + m_s
                    trial_s = evaluate(x + dx_s, lam_try)
                    vs = _violation(trial_s.g[rows_all], lo_all, hi_all)
                    if trial_s.f + mu * float(vs.sum()) <= phi0 + 1e-4 * min(dphi, 0.0) + 1e-12:
                        xt, trial, ft, gt, vt, dx, d = x + dx_s, trial_s, trial_s.f, trial_s.g, vs, dx_s, d_s
                        lam_qp = lam_s
                        lam_try = np.zeros(lbg.size)
                        lam_try[R] = lam_s[nV:]
                        r_p = e.grad[Fp] + (e.H @ dx)[Fp] + JRp.T @ lam_s[nV:]
                        lam_try[E] = -_solve_unit_lower(L, r_p, trans=1)
                        model += "+soc"
            if o.line_search and ft + mu * float(vt.sum()) > phi0 + 1e-4 * min(dphi, 0.0) + 1e-12:
                accepted = False
                while alpha > o.min_alpha:
                    alpha *= 0.5
                    xt = x + alpha * dx
                    ft, gt = ev.values(m, xt, P)
                    vt = _violation(gt[rows_all], lo_all, hi_all)
                    if ft + mu * float(vt.sum()) <= phi0 + 1e-4 * alpha * min(dphi, 0.0) + 1e-12:
                        accepted = True
                        break
                trial = None
                dq = float(np.max(np.abs(d), initial=0.0))
                if not accepted:  # no descent along d: a smaller trust region, the same point again
                    radius = 0.25 * min(radius, dq)
                    if radius < o.min_radius:
                        status = "line_search_failed"
                        break
                    continue
                radius = max(alpha * dq, o.min_radius)
            elif float(np.max(np.abs(d), initial=0.0)) >= 0.9 * radius:
                radius = min(2.0 * radius, o.trust_radius)
            if self.trace is not None:
                self.trace.append(Iteration(it, step, alpha, ft, float(vt.max(initial=0.0)), int(R.size), model))
            x, fx = xt, ft
            lam_g = lam_try if alpha == 1.0 else (1 - alpha) * lam_g + alpha * lam_try
            lam_xV = lam_qp[:nV]
            viol_all = vt
            worst.append(float(vt.max(initial=0.0)))
            flat = worst[-1 - o.stuck_iter :]
            if (
                o.stuck_iter
                and len(flat) > o.stuck_iter
                and min(flat) > o.exact_viol
                and max(flat) <= (1.0 + o.stuck_ratio) * min(flat)
            ):
                status = "infeasible"  # an infeasible stationary point of the merit: see SqpOptions.stuck_iter
                break
            stalled = alpha == 1.0 and abs(e.f - ft) <= o.tol_f and float(vt.max(initial=0.0)) <= o.tol_viol
            if (final and alpha == 1.0 and float(vt.max(initial=0.0)) <= o.tol_viol) or stalled:  # rows met
                status = "converged"
                break
            if deadline is not None and time.perf_counter() > deadline:
                status = "deadline"
                break
            e = trial if trial is not None else evaluate(x, lam_g)
        lam_x = np.zeros(x.size)
        lam_x[V] = lam_xV
        viol = float(viol_all.max(initial=0.0))
        return x, lam_x, lam_g, fx, status, it, viol

    @staticmethod
    def _convexified(
        H: NDArray[np.float64],
        c: NDArray[np.float64],
        A: NDArray[np.float64],
        bl: NDArray[np.float64],
        bu: NDArray[np.float64],
        sense: NDArray[np.int32],
        mirror: bool = False,
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
        """A positive definite QP model for an indefinite condensed Hessian ``H``.

        First ``H + ρ A_Wᵀ A_W``, ``c - ρ A_Wᵀ t_W``, with ``W`` the rows and bounds predicted active (the
        working set seeded from the multipliers) and ``t_W`` their active bounds: on ``A_W d = t_W`` the
        added term ``½ρ‖A_W d - t_W‖²`` vanishes with its gradient, so the QP's solution and multipliers
        are those of the exact model when the prediction holds (near a solution: quadratic convergence);
        ``ρ = 4, 40, 400 × |λ_min(H)|``. Else the shift ``H + (10⁻⁶ - λ_min) I`` or, with ``mirror``, the
        mirrored ``V max(|Λ|, 10⁻⁶) Vᵀ`` (the curvature kept in every direction but the negative ones,
        which are flipped): after a shift by ``|λ_min|`` every other direction is damped as much, and a
        warm replan took 16 full but tiny steps, each ×1.2–1.5 longer, before an exact step converged.

        Only the mirror needs eigenvectors: ``λ_min`` comes from the eigenvalues alone (``eigvalsh``, a
        third of ``eigh``'s time on the condensed Hessians of 40 cold plans: 0.14-0.23 ms against 0.50-0.60).
        """
        lmin = float(np.linalg.eigvalsh(H)[0])
        n = H.shape[0]
        act = sense != 0
        if np.any(act):
            AW = np.vstack([np.eye(n), A])[act]
            t = np.where((sense[act] & _LOWER) != 0, bl[act], bu[act])
            AtA, Atb = AW.T @ AW, AW.T @ t
            for k in (4.0, 40.0, 400.0):
                rho = k * max(-lmin, 1e-9)
                H2 = H + rho * AtA
                if _positive_definite(H2):
                    return H2, c - rho * Atb, "augmented"
        if mirror:
            lam, vec = np.linalg.eigh(H)
            return (vec * np.maximum(np.abs(lam), 1e-6)) @ vec.T, c, "mirrored"
        return H + (1e-6 - lmin) * np.eye(n), c, "shifted"

    @staticmethod
    def _condensed(
        Hx: NDArray[np.float64],
        grad: NDArray[np.float64],
        ixVV: tuple,
        ixVF: tuple,
        ixFF: tuple,
        sV: slice | NDArray[np.int64],
        sF: slice | NDArray[np.int64],
        M: NDArray[np.float64],
        mv: NDArray[np.float64],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The QP's Hessian and linear term in ``d_q`` with ``d_p = M d_q + mv`` substituted."""
        Hvv, Hvp, Hpp = Hx[ixVV], Hx[ixVF], Hx[ixFF]
        HvpM = Hvp @ M
        MtHpp = M.T @ Hpp
        H = Hvv + HvpM + HvpM.T + MtHpp @ M
        c = grad[sV] + M.T @ grad[sF] + (Hvp + MtHpp) @ mv
        return 0.5 * (H + H.T), c

    def _qp(
        self,
        H: NDArray[np.float64],
        c: NDArray[np.float64],
        A: NDArray[np.float64],
        bu: NDArray[np.float64],
        bl: NDArray[np.float64],
        sense: NDArray[np.int32],
    ) -> tuple[NDArray[np.float64] | None, NDArray[np.float64]]:
        """DAQP on ``min ½dᵀHd + cᵀd, bl ≤ (d; A d) ≤ bu``: ``(d, multipliers)``, ``d = None`` if it failed."""
        d, _fval, flag, info = self._daqp(H, c, A, bu, bl, sense, iter_limit=self.options.qp_iter_limit)
        return (np.asarray(d) if flag >= 1 else None), np.asarray(info["lam"])
