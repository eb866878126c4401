"""Solvers of one footstep NLP: the real-time SQP and the IPOPT reference, with warm starts.

Both are CasADi ``nlpsol`` instances of the same symbolic problem:

- ``"sqp"``: CasADi's ``sqpmethod`` with the exact Lagrangian Hessian and the
  active-set QP solver ``qrqp``; warm-started from the previous primal and dual
  solution it typically converges in one to three iterations.
- ``"ipopt"``: the interior-point reference, used cold (and as the fallback).
"""

from __future__ import annotations

import json
import logging
import pickle
import subprocess
import sys
import threading
import time
from dataclasses import dataclass
from pathlib import Path

import casadi as ca
import numpy as np

from stepopt.geometry.footprint import FootSize
from stepopt.planner.compiled import build_library, generate_source
from stepopt.planner.config import PlannerConfig
from stepopt.planner.nlp import FootstepNlp

log = logging.getLogger("stepopt.planner")

FEASIBLE_STOPS = frozenset({"Maximum_Iterations_Exceeded", "Solved_To_Acceptable_Level"})
MULTIPLIER_FLOOR = 1e-7  # smaller inequality/bound multipliers are taken as inactive in a warm start


@dataclass
class SolveResult:
    """One solver run.

    Attributes:
        x: Primal solution (q then lifted poses).
        lam_x, lam_g: Multipliers of the bounds and constraints (for the next warm start).
        f: Objective value.
        success: The solver converged (or stopped at its iteration limit) and the constraints
            hold to 1e-6.
        status: Solver return status.
        iterations: Solver iterations.
        solve_ms: Wall time of the solver call [ms].
        solver: ``"sqp"`` or ``"ipopt"``.
        warm: Whether it started from a previous solution.
    """

    x: np.ndarray
    lam_x: np.ndarray
    lam_g: np.ndarray
    f: float
    success: bool
    status: str
    iterations: int
    solve_ms: float
    solver: str
    warm: bool


class NlpSolvers:
    """The SQP and IPOPT solvers of one :class:`FootstepNlp`, built lazily.

    With ``config.compile`` set to ``"sync"`` or ``"background"`` the SQP solver's
    derivatives are compiled to C (:mod:`stepopt.planner.compiled`); in the
    background mode the virtual-machine solver serves until the library is ready,
    and when the soles' size ``foot`` is given the whole compilation, code generation
    included, runs in another process (:mod:`stepopt.planner.compile_worker`), so that
    it never holds this process's GIL.
    """

    def __init__(self, nlp: FootstepNlp, config: PlannerConfig, foot: FootSize | None = None) -> None:
        self.nlp = nlp
        self.config = config
        self.foot = foot
        self._solvers: dict[str, ca.Function] = {}
        self._library: Path | None = None
        self._ipopt_library: Path | None = None
        self._compiling: threading.Thread | None = None
        self.compiled = False
        self._lock = threading.RLock()
        """Held by :meth:`solve`: a CasADi function's ``stats()`` belong to its last call."""

    def _sqp_options(self) -> dict:
        c = self.config
        return {
            "qpsol": "qrqp",
            "qpsol_options": {"print_iter": False, "print_header": False, "error_on_fail": False,
                              "max_iter": c.qp_max_iter},
            "print_time": False, "print_header": False, "print_iteration": False,
            "print_status": False, "tol_pr": c.sqp_tol, "tol_du": c.sqp_tol,
            "max_iter": c.sqp_max_iter, "error_on_fail": False,
        }

    def _ipopt_options(self) -> dict:
        c = self.config
        return {"print_time": False, "error_on_fail": False,
                "ipopt": {"print_level": 0, "sb": "yes", "tol": c.ipopt_tol,
                          "max_iter": c.max_iter, "acceptable_iter": 0}}

    def _compile(self, sqp_code: bytes, ipopt_code: bytes) -> None:
        try:
            self._library = build_library(sqp_code)
            self._ipopt_library = build_library(ipopt_code)
        except (RuntimeError, OSError) as exc:
            log.warning("keeping the uncompiled solvers: %s", exc)

    def _maybe_swap(self) -> None:
        if self._library is not None and not self.compiled:
            self._solvers["sqp"] = ca.nlpsol("footsteps_sqp_c", "sqpmethod", str(self._library),
                                             self._sqp_options())
            self.compiled = True
        if self._ipopt_library is not None and "ipopt_c" not in self._solvers:
            self._solvers["ipopt"] = self._solvers["ipopt_c"] = ca.nlpsol(
                "footsteps_ipopt_c", "ipopt", str(self._ipopt_library), self._ipopt_options())

    def _compile_elsewhere(self) -> None:
        """Background compilation in a child process (see :mod:`stepopt.planner.compile_worker`)."""
        job = pickle.dumps((self.nlp.layout, self.foot, self.config))
        try:
            proc = subprocess.run([sys.executable, "-m", "stepopt.planner.compile_worker"], input=job,
                                  capture_output=True, timeout=600)
            out = json.loads(proc.stdout.decode().strip().splitlines()[-1])
        except (OSError, subprocess.TimeoutExpired, ValueError, IndexError) as exc:
            log.warning("keeping the uncompiled solvers: the compile worker failed (%s)", exc)
            return
        if "error" in out:
            log.warning("keeping the uncompiled solvers: %s", out["error"])
            return
        self._library, self._ipopt_library = Path(out["sqp"]), Path(out["ipopt"])

    def request_compiled(self) -> None:
        """Compile the SQP solver as ``config.compile`` says (no-op when off or already asked)."""
        mode = self.config.compile
        with self._lock:
            if mode == "off" or self._compiling is not None or self.compiled:
                return
            if mode == "background" and self.foot is not None:
                target, args = self._compile_elsewhere, ()
            else:
                target = self._compile
                args = (generate_source(self._get("sqp")), generate_source(self._get("ipopt")))
            self._compiling = threading.Thread(target=target, args=args, daemon=True, name="stepopt-nlp-compile")
            self._compiling.start()
        if mode == "sync":
            self.wait_compiled()

    def wait_compiled(self) -> bool:
        """Block until a background compilation ends; True when the compiled solver is in use."""
        if self._compiling is not None:
            self._compiling.join()
        with self._lock:
            self._maybe_swap()
        return self.compiled

    def solver(self, name: str) -> ca.Function:
        """The (uncompiled or compiled) solver ``name``: ``"sqp"`` or ``"ipopt"``."""
        with self._lock:
            return self._get(name)

    def _get(self, name: str) -> ca.Function:
        if name not in self._solvers:
            if name == "sqp":
                S = ca.nlpsol("footsteps_sqp", "sqpmethod", self.nlp.as_dict(), self._sqp_options())
                self._solvers[name] = S
            else:
                self._solvers[name] = ca.nlpsol("footsteps_ipopt", "ipopt", self.nlp.as_dict(),
                                                self._ipopt_options())
        return self._solvers[name]

    def solve(self, solver: str, p: np.ndarray, lbx: np.ndarray, ubx: np.ndarray, x0: np.ndarray,
              lam_x0: np.ndarray | None = None, lam_g0: np.ndarray | None = None) -> SolveResult:
        """Run ``solver`` (``"sqp"`` or ``"ipopt"``) from ``x0`` (and multipliers when given)."""
        args = dict(x0=x0, p=p, lbx=lbx, ubx=ubx, lbg=self.nlp.lbg, ubg=self.nlp.ubg)
        warm = lam_x0 is not None and lam_g0 is not None
        if warm:
            # qrqp takes every nonzero multiplier as an active constraint: drop the small ones of
            # inequalities and bounds (an interior point leaves 1e-9 on inactive ones, qrqp ±1e-308),
            # or the first QP is singular. Equality multipliers are kept as they are.
            eq = self.nlp.lbg == self.nlp.ubg
            lam_g0 = np.where(eq | (np.abs(lam_g0) >= MULTIPLIER_FLOOR), lam_g0, 0.0)
            args.update(lam_x0=np.where(np.abs(lam_x0) < MULTIPLIER_FLOOR, 0.0, lam_x0), lam_g0=lam_g0)
        with self._lock:
            if self._compiling is not None and not self._compiling.is_alive():
                self._maybe_swap()
            S = self._get(solver)
            t0 = time.perf_counter()
            r = S(**args)
            ms = 1e3 * (time.perf_counter() - t0)
            stats = S.stats()
        x = np.array(r["x"]).reshape(-1)
        g = np.array(r["g"]).reshape(-1)
        viol = max(float(np.max(self.nlp.lbg - g, initial=0.0)), float(np.max(g - self.nlp.ubg, initial=0.0)),
                   float(np.max(lbx - x, initial=0.0)), float(np.max(x - ubx, initial=0.0)))
        status = str(stats.get("return_status", "unknown"))
        iters = int(stats.get("iter_count", -1))
        # An iteration limit reached at a feasible point is usable: the plan is verified exactly
        # afterwards and must reach the goal; only optimality is approximate (the status says so).
        usable = bool(stats.get("success", False)) or (status in FEASIBLE_STOPS and iters >= 1)
        ok = usable and viol <= 1e-6 and bool(np.all(np.isfinite(x)))
        return SolveResult(
            x=x, lam_x=np.array(r["lam_x"]).reshape(-1), lam_g=np.array(r["lam_g"]).reshape(-1),
            f=float(r["f"]), success=ok, status=status, iterations=iters, solve_ms=ms, solver=solver, warm=warm,
        )
