"""The whole body's real-time SQP: the footstep SQP's condensed, warm-started QPs, on ``x = (q, p, z)``.

It is :class:`~stepopt.nlp.gnsqp.SqpSolver` (the same QP, condensation, convexification and DAQP,
the same :class:`~stepopt.nlp.solver.Solver` interface) with what the body needs:

- **more variables.** The body variables ``z`` (joint angles, the CoM segment parameter) are QP
  variables beside the free links; the chain rows still eliminate the free poses,
  ``d_p = M d_q + m`` (``M`` has no ``z`` columns: the chain does not see the body). The body
  rows follow the step rows.
- **chain-exact iterates.** Every trial point puts the free poses back on the chain,
  ``p_i = p_{i-1} ⊕ q_i`` (:func:`~stepopt.footsteps.chain.chain_poses`), so the chain rows hold
  exactly at every iterate and the ℓ1 merit ``φ = f + μ Σ viol`` sees the other rows only. With the
  chain rows in the merit (the footstep SQP's), the hand's 100-weighted error, whose lever arm is
  the whole chain, gives the chain rows large multipliers, and the merit rejected full Newton
  steps for their second-order violation (Maratos): 20 iterations at step lengths 1/4–1/2 where
  two full steps do.
- **its convexification.** The condensed Hessian is indefinite almost every iteration (the
  forward kinematics' curvature times the sole and CoM multipliers, against a posture
  regularised by 10⁻²): :meth:`WholeBodySqp._convexified` tries the augmented model on the
  predicted working set with the previous eigenvalue estimate first (a Cholesky factorisation
  tells whether it serves), else the *mirrored* Hessian ``V |Λ| Vᵀ``.
- **an acceptable stop.** Converged when a full step is below ``tol_step`` or when the rows hold
  and the QP model predicts a decrease below ``tol_decrease · f`` (what is left is the 10⁻²-weighted
  posture polish; the plan is verified exactly anyway), as IPOPT's acceptable tolerance did.

Options: :class:`~stepopt.wholebody.sqp_options.WholeBodySqpOptions` (``WholeBodyConfig.sqp``).
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np
import scipy.linalg
from numpy.typing import NDArray

from stepopt.footsteps.chain import chain_poses
from stepopt.nlp.blocks import Evaluation
from stepopt.nlp.gnsqp import (
    _ACTIVE,
    _EQ,
    _LOWER,
    _SOFT,
    Iteration,
    SqpSolver,
    _positive_definite,
    _Reduced,
    _single_threaded_blas,
    _solve_unit_lower,
    _violation,
)
from stepopt.nlp.gnsqp_options import SqpOptions
from stepopt.nlp.solver import FEASIBILITY, SolveResult
from stepopt.wholebody.blocks import BoundEvaluator, WholeBodyEvaluator
from stepopt.wholebody.problem import WholeBodyLayout, WholeBodyPacked


@dataclass
class WholeBodyResult(SolveResult):
    """A :class:`~stepopt.nlp.solver.SolveResult` with where the real-time solver's time went [ms]:
    the block evaluations (C calls and their scattering) and the QPs (DAQP)."""

    eval_ms: float = 0.0
    qp_ms: float = 0.0


def _condensed(
    Hp: NDArray[np.float64],
    grad: NDArray[np.float64],
    V: NDArray[np.int64],
    Fp: NDArray[np.int64],
    M: NDArray[np.float64],
    mv: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """The QP's Hessian and linear term in ``d_V`` with ``d_p = M d_V + mv`` substituted
    (:meth:`SqpSolver._condensed`), from ``Hp``, the Hessian with rows and columns ordered ``(V, Fp)``."""
    nV = V.size
    Hvv, Hvp, Hpp = Hp[:nV, :nV], Hp[:nV, nV:], Hp[nV:, nV:]
    HvpM = Hvp @ M
    H = Hvv + HvpM + HvpM.T + M.T @ (Hpp @ M)
    c = grad[V] + M.T @ grad[Fp] + (Hvp + M.T @ Hpp) @ mv
    return 0.5 * (H + H.T), c


@dataclass(frozen=True)
class _Merit:
    """The ℓ1 merit ``φ = f + μ Σ viol`` at an iterate (``phi0``) and its directional derivative along the step."""

    phi0: float
    dphi: float
    mu: float

    def accepts(self, f: float, viol: NDArray[np.float64], alpha: float) -> bool:
        """Armijo's condition at step length ``alpha``."""
        return f + self.mu * float(viol.sum()) <= self.phi0 + 1e-4 * alpha * min(self.dphi, 0.0) + 1e-12


class WholeBodySqp(SqpSolver):
    """The real-time SQP on ``x = (q, p, z)`` (see the module docstring).

    Args:
        layout: The whole-body layout.
        options: SQP options (``WholeBodyConfig.sqp``).
        evaluator: The step and body blocks.
    """

    def __init__(self, layout: WholeBodyLayout, options: SqpOptions, evaluator: WholeBodyEvaluator) -> None:
        super().__init__(layout.steps, options, evaluator.steps)
        self.wb = layout
        self._blocks = evaluator
        self._bound: BoundEvaluator | None = None
        self._lmin: float | None = None  # the last eigendecomposition's smallest eigenvalue
        self._qp_s = 0.0
        qp = self._daqp

        def timed(*args: object, **kw: object) -> object:
            t = time.perf_counter()
            try:
                return qp(*args, **kw)
            finally:
                self._qp_s += time.perf_counter() - t

        self._daqp = timed

    def use_evaluator(self, evaluator: WholeBodyEvaluator) -> None:  # type: ignore[override]
        """Switch to other blocks (compiled ones once their library is built)."""
        self._blocks = evaluator

    @property
    def blocks(self) -> WholeBodyEvaluator:
        """The step and body blocks in use."""
        return self._blocks

    # ------------------------------------------------------------------ one solve
    def _reduce_wb(self, packed: WholeBodyPacked, ev: WholeBodyEvaluator) -> tuple[_Reduced, NDArray[np.int64]]:
        """The solve on the first ``m`` steps (the smallest map ``≥ n``) and ``z``; the rows it keeps."""
        wb, N = self.wb, self.wb.cap.steps
        nr, nz, nbr = wb.steps.nr, wb.body.nz, wb.body.n_rows
        m = ev.size_for(max(packed.n, 2))
        if m > N:
            m = N
            if N not in ev.sizes:
                raise ValueError(f"the library has no map of {N} steps or less for {packed.n} active steps")
        sel = np.r_[0 : 3 * m, 3 * N : 3 * N + 3 * m, 6 * N : 6 * N + nz]
        nPs = wb.steps.shared.size + m * wb.steps.local.size
        o = wb.n_step_params
        P = np.concatenate([packed.P[:nPs], packed.P[o : o + wb.body.params.size]])
        rows = np.r_[0 : nr * m, nr * N : nr * N + nbr]
        return _Reduced(m, sel, P, packed.lbx[sel], packed.ubx[sel], packed.lbg[rows], packed.ubg[rows]), rows

    def solve(  # type: ignore[override]
        self,
        packed: WholeBodyPacked,
        x0: NDArray[np.float64],
        lam_x0: NDArray[np.float64] | None = None,
        lam_g0: NDArray[np.float64] | None = None,
        deadline: float | None = None,
        soft_deadline: float | None = None,
    ) -> WholeBodyResult:
        """Solve from ``x0`` (warm when multipliers are given); stop by ``deadline`` (``perf_counter``).

        Past ``soft_deadline`` (``perf_counter``), the first accepted iterate within ``accept_viol`` of every row ends
        the solve
        (status ``"soft"``): a warm replan sliding down a flat valley of the posture's regularisation returns it
        while the caller checks it (:meth:`stepopt.wholebody.WholeBodyPlanner.plan`)."""
        t0 = time.perf_counter()
        blocks = self._blocks
        red, rows = self._reduce_wb(packed, blocks)
        warm = lam_g0 is not None and lam_x0 is not None
        x = np.clip(np.asarray(x0, dtype=float)[red.sel], red.lbx, red.ubx)
        lam_g = np.zeros(rows.size) if lam_g0 is None else np.asarray(lam_g0, dtype=float)[rows].copy()
        lam_x = np.zeros(red.sel.size) if lam_x0 is None else np.asarray(lam_x0, dtype=float)[red.sel].copy()
        with self._lock, _single_threaded_blas():
            ev = blocks.bound(packed.n, packed.reference)
            self._bound, self._qp_s = ev, 0.0  # self._lmin carries over: the next solve's Hessian is alike
            x, lam_x, lam_g, f, status, it, viol = self._iterate(
                red, packed.n, x, lam_x, lam_g, warm, deadline, soft_deadline
            )
            eval_ms, qp_ms = 1e3 * ev.eval_s, 1e3 * self._qp_s
        X = np.array(x0, dtype=float)
        X[red.sel] = x
        LX = np.zeros(packed.lbx.size)
        LX[red.sel] = lam_x
        LG = np.zeros(packed.lbg.size)
        LG[rows] = lam_g
        o = self.options
        tol = o.tol_viol if status == "converged" else o.accept_viol if status == "soft" else FEASIBILITY
        ok = viol <= tol and bool(np.all(np.isfinite(x)))
        return WholeBodyResult(
            X, LX, LG, float(f), ok, status, it, 1e3 * (time.perf_counter() - t0), self.name, warm, eval_ms, qp_ms
        )

    def _iterate(
        self,
        red: _Reduced,
        n: int,
        x: NDArray[np.float64],
        lam_x: NDArray[np.float64],
        lam_g: NDArray[np.float64],
        warm: bool,
        deadline: float | None,
        soft_deadline: float | None = None,
    ) -> tuple:
        """The SQP iterations (see the module docstring); ``(x, λ_x, λ_g, f, status, iterations, violation)``."""
        o, m, nr = self.options, red.m, self.layout.nr
        ev = self._bound
        assert ev is not None
        P, lbx, ubx, lbg, ubg = red.P, red.lbx, red.ubx, red.lbg, red.ubg
        tol_decrease = float(getattr(o, "tol_decrease", 0.0))
        free = lbx < ubx
        V = np.concatenate([np.nonzero(free[: 3 * m])[0], 6 * m + np.nonzero(free[6 * m :])[0]])  # QP variables
        Fp = 3 * m + np.nonzero(free[3 * m : 6 * m])[0]  # free poses, eliminated by the chain
        k = Fp - 3 * m
        E = (k // 3) * nr + self._chain_row + k % 3  # the chain row of each free pose component
        chained = np.zeros(m, dtype=bool)
        chained[np.unique(k // 3)] = True
        p0 = P[:3]
        live = np.isfinite(lbg) | np.isfinite(ubg)
        live[E] = False
        R_all = np.nonzero(live)[0]  # the rows of the QP (before screening), and of the merit
        lo_R, hi_R = lbg[R_all], ubg[R_all]
        nV = V.size
        order = np.concatenate([V, Fp])

        def project(xt: NDArray[np.float64]) -> NDArray[np.float64]:
            """The free poses back on the chain of the links: ``p_i = p_{i-1} ⊕ q_i``."""
            poses = chain_poses(p0, xt[: 3 * m])
            pv = xt[3 * m : 6 * m].reshape(m, 3)
            pv[chained] = poses[chained]
            return xt

        def evaluate(xe: NDArray[np.float64], lam: NDArray[np.float64]) -> Evaluation:
            return ev.evaluate(m, xe, P, lam)

        x = project(x.copy())
        e = evaluate(x, lam_g)
        fx = e.f
        viol_R = _violation(e.g[R_all], lo_R, hi_R)
        if nV == 0:
            return x, lam_x, lam_g, e.f, "converged", 0, float(viol_R.max(initial=0.0))
        lam_xV = lam_x[V]
        keep = np.zeros(lbg.size, dtype=bool)  # rows put back into the QP by the screening
        mu, it, status = 1.0, 0, "max_iter"
        radius = o.trust_radius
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
            J = e.J
            JE = J[np.ix_(E, order)]  # one gather each: columns (V, Fp)
            L = JE[:, nV:]
            sol = -_solve_unit_lower(L, np.column_stack([e.g[E], JE[:, :nV]]), trans=0)
            mv, M = sol[:, 0], sol[:, 1:]
            JR = J[np.ix_(R, order)]
            JRp = JR[:, nV:]
            A = JR[:, :nV] + JRp @ M
            shift = JRp @ mv
            xV = x[V]
            bl = np.concatenate([np.maximum(lbx[V] - xV, -radius), lbR - gR[near] - shift])
            bu = np.concatenate([np.minimum(ubx[V] - xV, radius), ubR - gR[near] - shift])
            if o.exact_hessian and float(viol_R.max(initial=0.0)) <= o.exact_viol:
                H, c = _condensed(e.H[np.ix_(order, order)], e.grad, V, Fp, M, mv)
                model = "exact"
                if not _positive_definite(H):
                    H, c, model = self._convexified(H, c, A, bl, bu, sense)
            else:
                H, c = _condensed(ev.gauss_newton(m, e)[np.ix_(order, order)], e.grad, V, Fp, M, mv)
                model = "gauss-newton"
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
            HFp = e.H[Fp]
            r_p = e.grad[Fp] + HFp @ dx + JRp.T @ lam_qp[nV:]
            lam_try[E] = -_solve_unit_lower(L, r_p, trans=1)  # chain multipliers from stationarity
            step = float(np.max(np.abs(dx), initial=0.0))
            small = tol_decrease * max(e.f, 1e-12)
            feasible = float(viol_R.max(initial=0.0)) <= o.tol_viol
            predicted = -(float(c @ d) + 0.5 * float(d @ (H @ d)))  # the QP model's decrease of f
            final = step <= o.tol_step or (feasible and predicted <= small)
            mu = max(mu, 1.1 * float(np.max(np.abs(lam_qp[nV:]), initial=0.0)) + 1e-3)
            merit = _Merit(e.f + mu * float(viol_R.sum()), float(e.grad @ dx) - mu * float(viol_R.sum()), mu)
            accepts = merit.accepts

            # trial points are valued only (objective and rows); the derivatives come at the accepted one
            xt = project(x + dx)
            ft, gt = ev.values(m, xt, P)
            if dropped.size:  # a screened-out row the step violates goes back in: the same QP again
                bad = dropped[(gt[dropped] < lbg[dropped] - o.tol_viol) | (gt[dropped] > ubg[dropped] + o.tol_viol)]
                if bad.size:
                    keep[bad] = True
                    continue
            vt = _violation(gt[R_all], lo_R, hi_R)
            alpha = 1.0
            if o.second_order and o.line_search and not final and not accepts(ft, vt, 1.0):
                # second-order correction: the same QP with the rows' values at the trial point less their
                # linear part (the sole's and the CoM's curvature along d); the chain is exact already
                g_s = gt[R] - J[R] @ dx
                bl_s = np.concatenate([bl[:nV], lbR - g_s])
                bu_s = np.concatenate([bu[:nV], ubR - g_s])
                d_s, lam_s = self._qp(H, c, A, bu_s, bl_s, sense)
                if d_s is not None:
                    dx_s = np.zeros_like(x)
                    dx_s[V] = d_s
                    dx_s[Fp] = M @ d_s + mv
                    xs = project(x + dx_s)
                    fs, gs = ev.values(m, xs, P)
                    vs = _violation(gs[R_all], lo_R, hi_R)
                    if accepts(fs, vs, 1.0):
                        xt, ft, gt, vt, dx, d, lam_qp = xs, fs, gs, vs, dx_s, d_s, lam_s
                        lam_try = np.zeros(lbg.size)
                        lam_try[R] = lam_s[nV:]
                        r_p = e.grad[Fp] + HFp @ dx + JRp.T @ lam_s[nV:]
                        lam_try[E] = -_solve_unit_lower(L, r_p, trans=1)
                        model += "+soc"
            if o.line_search and not accepts(ft, vt, 1.0):
                accepted = False
                while alpha > o.min_alpha:
                    alpha *= 0.5
                    xt = project(x + alpha * dx)
                    ft, gt = ev.values(m, xt, P)
                    vt = _violation(gt[R_all], lo_R, hi_R)
                    if accepts(ft, vt, alpha):
                        accepted = True
                        break
                dq = float(np.max(np.abs(d), initial=0.0))
                if not accepted:  # no descent along d: a smaller trust region, the same point again
                    radius = 0.25 * min(radius, dq)
                    if radius < o.min_radius:
                        status = "line_search_failed"
                        break
                    continue
                radius = max(max(alpha, 0.25) * dq, o.min_radius)  # the model held over a quarter of the step at least
            elif float(np.max(np.abs(d), initial=0.0)) >= 0.9 * radius:
                radius = min(2.0 * radius, o.trust_radius)
            if self.trace is not None:
                self.trace.append(Iteration(it, step, alpha, ft, float(vt.max(initial=0.0)), int(R.size), model))
            x, fx = xt, ft
            lam_g = lam_try if alpha == 1.0 else (1 - alpha) * lam_g + alpha * lam_try
            lam_xV = lam_qp[:nV]
            viol_R = vt
            # stalled: the step changed nothing and the model expected little (a flat valley the model sees as
            # steep is no stall: stopping there left base plans that later replans crawled down)
            stalled = (
                feasible
                and float(vt.max(initial=0.0)) <= o.tol_viol
                and abs(ft - e.f) <= small
                and predicted <= 10.0 * small
            )
            # a final step must also leave the rows met (the success test's): from a point barely feasible, a
            # step the model called final once ended 1.1e-6 outside, "converged" yet refused (60 more iterations)
            if (final and alpha == 1.0 and float(vt.max(initial=0.0)) <= o.tol_viol) or stalled:
                status = "converged"
                break
            if (
                soft_deadline is not None
                and float(vt.max(initial=0.0)) <= o.accept_viol
                and time.perf_counter() > soft_deadline
            ):
                status = "soft"
                break
            if deadline is not None and time.perf_counter() > deadline:
                status = "deadline"
                break
            e = evaluate(x, lam_g)
        lam_x = np.zeros(x.size)
        lam_x[V] = lam_xV
        return x, lam_x, lam_g, fx, status, it, float(viol_R.max(initial=0.0))

    def _convexified(  # type: ignore[override]
        self,
        H: NDArray[np.float64],
        c: NDArray[np.float64],
        A: NDArray[np.float64],
        bl: NDArray[np.float64],
        bu: NDArray[np.float64],
        sense: NDArray[np.int32],
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], str]:
        """A positive definite QP model for an indefinite condensed Hessian ``H = V Λ Vᵀ``.

        First the footstep solver's augmented model ``H + ρ A_Wᵀ A_W``, ``ρ = 4 |λ_min|`` (exact on the
        predicted working set ``W``, :meth:`SqpSolver._convexified`), with ``λ_min`` the previous iteration's
        while it still serves (a Cholesky factorisation tells: no eigendecomposition then); else the
        *mirrored* Hessian ``V max(|Λ|, ε) Vᵀ``: the posture's nonconvex directions get their curvature's
        magnitude and the convex ones keep theirs (a uniform shift ``H + |λ_min| I`` would also damp the
        weakly regularised joints, and crawl).

        The mirror changes only the eigenpairs below the floor ``ε = 10⁻⁸ max(‖H‖_∞, 1)`` (the row-sum norm
        bounds ``|λ|``), so only those are computed (LAPACK ``dsyevr`` on a value range): ``H + V_ε
        (max(|Λ_ε|, ε) - Λ_ε) V_εᵀ``. Whole-body warm replans have 4 such pairs at the median, 8 at p90, of
        46-85 (10 bench grasps, 243 mirrored Hessians: 0.29-0.43 ms against 0.39-0.85 ms for ``eigh``).
        """
        n = H.shape[0]
        act = sense != 0
        rows, bounds = act[n:], act[:n]
        AR = A[rows]
        AtA = AR.T @ AR
        AtA[np.diag_indices(n)] += bounds
        t_rows = np.where((sense[n:][rows] & _LOWER) != 0, bl[n:][rows], bu[n:][rows])
        t_bounds = np.where((sense[:n] & _LOWER) != 0, bl[:n], bu[:n]) * bounds
        Atb = AR.T @ t_rows + t_bounds

        def augmented(lmin: float) -> tuple[NDArray[np.float64], NDArray[np.float64]] | None:
            if not np.any(act):
                return None
            rho = 4.0 * max(-lmin, 1e-9)
            H2 = H + rho * AtA
            return (H2, c - rho * Atb) if _positive_definite(H2) else None

        if self._lmin is not None:
            got = augmented(self._lmin)
            if got is not None:
                return got[0], got[1], "augmented"
        floor = 1e-8 * max(float(np.abs(H).sum(axis=1).max()), 1.0)
        lam, Vec = scipy.linalg.eigh(H, subset_by_value=(-np.inf, floor), driver="evr", check_finite=False)
        self._lmin = float(lam[0]) if lam.size else floor
        for scale in (1.0, 10.0):
            got = augmented(scale * self._lmin)
            if got is not None:
                return got[0], got[1], "augmented"
        return H + (Vec * (np.maximum(np.abs(lam), floor) - lam)) @ Vec.T, c, "mirrored"
