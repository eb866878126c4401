"""Solving the whole-body NLP: weighted sum, or a strict cascade of levels.

Every :class:`~stepopt.wholebody.nlp.Problem` gets a CasADi ``nlpsol`` built lazily:
IPOPT (cold solves, cascade levels) or ``sqpmethod`` with ``qrqp`` and the exact Hessian
(warm replans from the previous primal and dual solution).

The cascade (strict priorities) solves levels 2, 3, 4 in turn, each from the previous
level's primal solution; level ``k`` keeps the optimal residuals ``w_2*`` and ``e_3*`` of the
levels above as constraints, so a lower level cannot degrade a higher one by more than
``cascade_tolerance``.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import casadi as ca
import numpy as np

from stepopt.planner.compiled import build_library, generate_source
from stepopt.planner.solve import SolveResult
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.nlp import Problem, WholeBodyNlp

FEAS_TOL = 1e-6


@dataclass
class LevelResult(SolveResult):
    """One solver run on one problem (``x`` without the level's slacks), with its constraint violation
    and the wall time [ms] spent in the NLP function evaluations (FK, derivatives, Hessian)."""

    violation: float = 0.0
    eval_ms: float = 0.0


@dataclass
class WholeBodySolution:
    """Result of a weighted or cascade solve.

    Attributes:
        x: Primal solution ``(q, p, q_j, λ)``.
        levels: Per-level results (one for the weighted sum).
        residuals: ``{"level2": max slack [m], "hand": ‖e_3‖ [m], "posture": ‖q_j - q_ref‖ [rad],
            "steps": ‖q - q̄‖}``.
    """

    x: np.ndarray
    levels: list[LevelResult]
    success: bool
    mode: str
    residuals: dict[str, float] = field(default_factory=dict)

    @property
    def solve_ms(self) -> float:
        return float(sum(r.solve_ms for r in self.levels))

    @property
    def iterations(self) -> int:
        return int(sum(r.iterations for r in self.levels))

    @property
    def status(self) -> str:
        return "/".join(r.status for r in self.levels)


class ProblemSolver:
    """IPOPT and SQP solvers of one :class:`Problem`."""

    def __init__(self, problem: Problem, config: WholeBodyConfig, name: str) -> None:
        self.problem = problem
        self.config = config
        self.name = name
        self._s: dict[str, ca.Function] = {}
        self._library: Path | None = None
        self._warm_opts: dict = {}
        self._lock = threading.RLock()
        """Held by :meth:`solve`: planners of several clients may share these solvers
        (:class:`~stepopt.wholebody.planner.WholeBodySolverCache`), and a CasADi
        function's ``stats()`` belong to its last call."""

    def _get(self, solver: str) -> ca.Function:
        if solver not in self._s:
            c = self.config.footsteps
            if solver == "sqp":
                opts = {"qpsol": "qrqp",
                        "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False},
                        "print_time": False, "print_header": False, "print_iteration": False,
                        "print_status": False, "tol_pr": 1e-7, "tol_du": 1e-7, "max_iter": 30,
                        "error_on_fail": False}
                self._s[solver] = ca.nlpsol(f"{self.name}_sqp", "sqpmethod", self.problem.as_dict(), opts)
            else:
                opts: dict = {"print_time": False, "error_on_fail": False,
                              "ipopt": {"print_level": 0, "sb": "yes", "tol": c.ipopt_tol,
                                        "max_iter": self.config.ipopt_max_iter, "acceptable_iter": 0}}
                if solver == "ipopt_warm":
                    opts["ipopt"].update(self.config.warm_ipopt_options())
                self._s[solver] = ca.nlpsol(f"{self.name}_{solver}", "ipopt", self.problem.as_dict(), opts)
                if solver == "ipopt_warm":
                    self._warm_opts = opts
                    self._compile_warm(opts)
        if solver == "ipopt_warm" and self._library is not None and "ipopt_warm_c" not in self._s:
            self._s[solver] = self._s["ipopt_warm_c"] = ca.nlpsol(
                f"{self.name}_ipopt_warm_c", "ipopt", str(self._library), self._warm_opts)
        if solver == "ipopt_baseline":
            # Cold IPOPT (default options, no multipliers) on the same compiled derivatives as the
            # warm solver when there are some: the benchmark's baseline.
            if self._library is None:
                return self._get("ipopt")
            if "ipopt_baseline" not in self._s:
                opts = {"print_time": False, "error_on_fail": False,
                        "ipopt": {"print_level": 0, "sb": "yes", "tol": self.config.footsteps.ipopt_tol,
                                  "max_iter": self.config.ipopt_max_iter, "acceptable_iter": 0}}
                self._s[solver] = ca.nlpsol(f"{self.name}_ipopt_baseline", "ipopt", str(self._library), opts)
        return self._s[solver]

    @property
    def library(self) -> Path | None:
        """The compiled warm solver's shared library, once built."""
        return self._library

    @property
    def warm_options(self) -> dict:
        """``nlpsol`` options of the warm IPOPT."""
        self._get("ipopt_warm")
        return self._warm_opts

    def _compile_warm(self, opts: dict) -> None:
        """Compile the warm IPOPT's derivatives to C as ``config.footsteps.compile`` says
        (see :mod:`stepopt.planner.compiled`); the uncompiled solver serves meanwhile."""
        mode = self.config.footsteps.compile
        if mode == "off":
            return
        self._warm_opts = opts
        code = generate_source(self._s["ipopt_warm"])

        def build() -> None:
            try:
                self._library = build_library(code)
            except (RuntimeError, OSError):
                self._library = None

        thread = threading.Thread(target=build, daemon=True, name="stepopt-wholebody-compile")
        thread.start()
        if mode == "sync":
            thread.join()

    def solve(self, solver: str, P: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, x0: np.ndarray,
              lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> LevelResult:
        """Run ``solver`` from ``x0`` (base variables; slacks start at their level-2 value 0)."""
        pr = self.problem
        ns = pr.n_slack
        lbx_f = np.concatenate([lbx, np.zeros(ns)])
        ubx_f = np.concatenate([ubx, np.full(ns, np.inf)])
        x0_f = np.concatenate([x0, np.zeros(ns)])
        args = dict(x0=x0_f, p=P, lbx=lbx_f, ubx=ubx_f, lbg=pr.lbg, ubg=pr.ubg)
        warm = lam_x0 is not None and lam_g0 is not None
        if warm:
            args.update(lam_x0=np.concatenate([lam_x0, np.zeros(ns)])[: x0_f.size], lam_g0=lam_g0)
        with self._lock:
            S = self._get(solver)
            t0 = time.perf_counter()
            r = S(**args)
            ms = 1e3 * (time.perf_counter() - t0)
            st = S.stats()
        x = np.array(r["x"]).reshape(-1)
        g = np.array(r["g"]).reshape(-1)
        viol = max(float(np.max(pr.lbg - g, initial=0.0)), float(np.max(g - pr.ubg, initial=0.0)),
                   float(np.max(lbx_f - x, initial=0.0)), float(np.max(x - ubx_f, initial=0.0)))
        status = str(st.get("return_status", "unknown"))
        converged = bool(st.get("success", False)) or status == "Solved_To_Acceptable_Level"
        eval_ms = 1e3 * sum(float(v) for k, v in st.items() if k.startswith("t_wall_nlp_"))
        ok = converged and viol <= FEAS_TOL and bool(np.all(np.isfinite(x)))
        return LevelResult(x[: x.size - ns] if ns else x, np.array(r["lam_x"]).reshape(-1)[: x.size - ns],
                           np.array(r["lam_g"]).reshape(-1), float(r["f"]), ok,
                           status, int(st.get("iter_count", -1)), ms,
                           solver, warm, viol, eval_ms)


class WholeBodySolvers:
    """The weighted-sum and cascade solvers of one :class:`WholeBodyNlp`."""

    def __init__(self, nlp: WholeBodyNlp, config: WholeBodyConfig) -> None:
        self.nlp = nlp
        self.config = config
        self._weighted: ProblemSolver | None = None
        self._levels: dict[int, ProblemSolver] = {}
        self._g1: ca.Function | None = None
        self._e4 = ca.Function("e4", [nlp.x], [nlp.e_post, nlp.e_step])

    def weighted(self) -> ProblemSolver:
        if self._weighted is None:
            self._weighted = ProblemSolver(self.nlp.weighted(self.config), self.config, "wholebody_weighted")
        return self._weighted

    def level(self, k: int) -> ProblemSolver:
        if k not in self._levels:
            self._levels[k] = ProblemSolver(self.nlp.level(k, self.config), self.config, f"wholebody_level{k}")
        return self._levels[k]

    def _level1_violation(self, x: np.ndarray, P: np.ndarray, lbx: np.ndarray, ubx: np.ndarray) -> float:
        if self._g1 is None:
            self._g1 = ca.Function("g1", [self.nlp.x, self.nlp.p], [self.nlp.g1])
        g = np.array(self._g1(x, P)).reshape(-1)
        return max(float(np.max(self.nlp.lbg1 - g, initial=0.0)), float(np.max(g - self.nlp.ubg1, initial=0.0)),
                   float(np.max(lbx - x, initial=0.0)), float(np.max(x - ubx, initial=0.0)))

    def _level2_violation(self, x: np.ndarray, P: np.ndarray) -> float:
        g2 = np.array(self.nlp.outputs(x, P)[2]).reshape(-1)
        return float(max(0.0, -g2.min(initial=0.0)))

    def residuals(self, x: np.ndarray, P: np.ndarray) -> dict[str, float]:
        """Residual of every task at ``x``: level-2 violation, hand, posture, steps."""
        out = self.nlp.outputs(x, P)
        g2 = np.array(out[2]).reshape(-1)
        e3 = np.array(out[3]).reshape(-1)
        sl = self.nlp.slices()
        e_post, e_step = self._e4(x)
        return {"level2": float(max(0.0, -g2.min(initial=0.0))), "hand": float(np.linalg.norm(e3)),
                "posture": float(np.linalg.norm(np.array(e_post))),
                "steps": float(np.linalg.norm(np.array(e_step))),
                "lambda": float(x[sl["lam"]][0])}

    def solve_weighted(self, solver: str, P: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, x0: np.ndarray,
                       lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> WholeBodySolution:
        r = self.weighted().solve(solver, P, lbx, ubx, x0, lam_x0, lam_g0)
        return WholeBodySolution(r.x, [r], r.success, "weighted", self.residuals(r.x, P))

    def solve_cascade(self, P_of: Callable[[np.ndarray, np.ndarray], np.ndarray], lbx: np.ndarray, ubx: np.ndarray, x0: np.ndarray,
                      solver: str = "ipopt") -> WholeBodySolution:
        """Strict priorities: levels 2, 3, 4, each warm-started from the one before.

        Args:
            P_of: ``(w2_star, e3_star) -> P``, the parameters with the kept residuals.
        """
        levels: list[LevelResult] = []
        n2 = self.nlp.n2
        P = P_of(np.zeros(n2), np.zeros(3))
        if self._level1_violation(x0, P, lbx, ubx) <= FEAS_TOL and self._level2_violation(x0, P) <= 0.0:
            # The start satisfies levels 1 and 2: their optimal residuals are 0, nothing to solve.
            r2 = LevelResult(x0.copy(), np.zeros(x0.size), np.zeros(0), 0.0, True, "Feasible_Start", 0, 0.0,
                             solver, False, 0.0)
        else:
            r2 = self.level(2).solve(solver, P, lbx, ubx, x0)
        levels.append(r2)
        if not r2.success:
            return WholeBodySolution(r2.x, levels, False, "cascade", self.residuals(r2.x, P))
        g2 = np.array(self.nlp.outputs(r2.x, P)[2]).reshape(-1)
        w2 = np.maximum(0.0, -g2)
        P = P_of(w2, np.zeros(3))
        r3 = self.level(3).solve(solver, P, lbx, ubx, r2.x)
        levels.append(r3)
        if not r3.success:
            return WholeBodySolution(r3.x, levels, False, "cascade", self.residuals(r3.x, P))
        e3 = np.array(self.nlp.outputs(r3.x, P)[3]).reshape(-1)
        P = P_of(w2, e3)
        r4 = self.level(4).solve(solver, P, lbx, ubx, r3.x)
        levels.append(r4)
        res = self.residuals(r4.x, P)
        res["hand_level3"] = float(np.linalg.norm(e3))
        res["level2_level2"] = float(w2.max(initial=0.0))
        return WholeBodySolution(r4.x, levels, r4.success, "cascade", res)
