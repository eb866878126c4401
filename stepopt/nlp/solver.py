"""Solvers of a composed footstep NLP: the interface and the IPOPT reference.

A :class:`Solver` solves the NLP of one :class:`~stepopt.nlp.problem.ProblemLayout` for the
numbers of one solve (:class:`~stepopt.nlp.problem.Packed`), from an initial point and,
warm, the previous multipliers, within a deadline. :class:`IpoptSolver` is CasADi's IPOPT on
the symbolic problem: the reference of the benchmarks (cold IPOPT on the same problem) and
the solver of last resort; the real-time solver is :mod:`stepopt.nlp.gnsqp`.
"""

from __future__ import annotations

import math
import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass
from typing import Protocol

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.nlp.problem import Packed, ProblemLayout, SymbolicProblem

FEASIBILITY = 1e-6
"""Largest bound or row violation [m, rad] of a solution the planner accepts (then verified exactly)."""


@dataclass
class SolveResult:
    """One solver run.

    Attributes:
        x: Primal solution ``(q, p)`` (6N).
        lam_x, lam_g: Multipliers of the bounds and rows (for the next warm start).
        f: Objective value.
        success: Converged (or stopped at a feasible point the solver accepts) with every bound
            and row met to :data:`FEASIBILITY`.
        status: Solver status.
        iterations: Iterations.
        solve_ms: Wall time of the run [ms].
        solver: Its name.
        warm: Started from previous multipliers.
    """

    x: NDArray[np.float64]
    lam_x: NDArray[np.float64]
    lam_g: NDArray[np.float64]
    f: float
    success: bool
    status: str
    iterations: int
    solve_ms: float
    solver: str
    warm: bool


class Solver(Protocol):
    """Solves the NLP of one layout."""

    layout: ProblemLayout
    name: str

    def solve(
        self,
        packed: Packed,
        x0: NDArray[np.float64],
        lam_x0: NDArray[np.float64] | None = None,
        lam_g0: NDArray[np.float64] | None = None,
        deadline: float | None = None,
    ) -> SolveResult:
        """Solve from ``x0`` (with multipliers: warm); stop by ``deadline`` (``time.perf_counter()``)."""


def violation(packed: Packed, x: NDArray[np.float64], g: NDArray[np.float64]) -> float:
    """Largest violation of the bounds and rows at ``x`` with row values ``g``."""
    return max(
        float(np.max(packed.lbg - g, initial=0.0)),
        float(np.max(g - packed.ubg, initial=0.0)),
        float(np.max(packed.lbx - x, initial=0.0)),
        float(np.max(x - packed.ubx, initial=0.0)),
    )


class DeadlineCallback(ca.Callback):
    """IPOPT's iteration callback: it asks IPOPT to stop (``User_Requested_Stop``) once ``deadline``
    [s, ``time.perf_counter()``] has passed, so an IPOPT fallback keeps its call's budget (IPOPT's own
    ``max_wall_time`` is fixed when the solver is made; a call's budget is not). One Python call per
    IPOPT iteration.

    Args:
        nx, ng, np_: Sizes of the NLP's variables, rows and parameters (the callback's inputs are
            ``nlpsol``'s outputs).
    """

    def __init__(self, nx: int, ng: int, np_: int) -> None:
        ca.Callback.__init__(self)
        self.sizes = {"x": nx, "lam_x": nx, "g": ng, "lam_g": ng, "lam_p": np_, "f": 1}
        self.deadline = math.inf
        self.construct("stepopt_ipopt_deadline", {})

    def get_n_in(self) -> int:
        return int(ca.nlpsol_n_out())

    def get_n_out(self) -> int:
        return 1

    def get_name_in(self, i: int) -> str:
        return str(ca.nlpsol_out(i))

    def get_name_out(self, i: int) -> str:
        return "stop"

    def get_sparsity_in(self, i: int) -> ca.Sparsity:
        n = self.sizes.get(str(ca.nlpsol_out(i)), 0)
        return ca.Sparsity.dense(n) if n else ca.Sparsity(0, 0)

    def eval(self, arg: object) -> list[int]:
        return [1 if time.perf_counter() > self.deadline else 0]


class IpoptSolver:
    """IPOPT on the symbolic problem (built lazily; CasADi's virtual machine or compiled functions).

    Args:
        problem: The composed NLP.
        tol: IPOPT's convergence tolerance.
        max_iter: Its iteration limit.
        options: More IPOPT options (e.g. the whole-body planner's warm-start options); with
            ``warm_start_init_point = "yes"`` the multipliers given to :meth:`solve` start the solve.
    """

    name = "ipopt"

    def __init__(
        self,
        problem: SymbolicProblem,
        tol: float = 1e-8,
        max_iter: int = 200,
        options: Mapping[str, object] | None = None,
    ) -> None:
        self.problem = problem
        self.layout = problem.layout
        self.tol = tol
        self.max_iter = max_iter
        self.options = dict(options or {})
        self._S: ca.Function | None = None
        self._deadline: DeadlineCallback | None = None
        self._lock = threading.Lock()

    @property
    def built(self) -> bool:
        """Whether the IPOPT instance is made (:meth:`build`)."""
        return self._S is not None

    def build(self) -> None:
        """Make the IPOPT instance now (a fraction of a second; otherwise on the first solve)."""
        with self._lock:
            self._solver()

    def _solver(self) -> ca.Function:
        if self._S is None:
            nlp = self.problem.as_dict()
            self._deadline = DeadlineCallback(nlp["x"].numel(), nlp["g"].numel(), nlp["p"].numel())
            self._S = ca.nlpsol(
                "footsteps_ipopt",
                "ipopt",
                nlp,
                {
                    "print_time": False,
                    "error_on_fail": False,
                    "iteration_callback": self._deadline,
                    "ipopt": {
                        "print_level": 0,
                        "sb": "yes",
                        "tol": self.tol,
                        "max_iter": self.max_iter,
                        **self.options,
                    },
                },
            )
        return self._S

    def solve(
        self,
        packed: Packed,
        x0: NDArray[np.float64],
        lam_x0: NDArray[np.float64] | None = None,
        lam_g0: NDArray[np.float64] | None = None,
        deadline: float | None = None,
    ) -> SolveResult:
        args = dict(
            x0=np.clip(x0, packed.lbx, packed.ubx),
            p=packed.P,
            lbx=packed.lbx,
            ubx=packed.ubx,
            lbg=packed.lbg,
            ubg=packed.ubg,
        )
        warm = lam_x0 is not None and lam_g0 is not None and self.options.get("warm_start_init_point") == "yes"
        if warm and lam_x0 is not None and lam_g0 is not None:  # (warm implies both; restated for mypy)
            args.update(lam_x0=lam_x0, lam_g0=lam_g0)
        with self._lock:
            S = self._solver()
            assert self._deadline is not None
            self._deadline.deadline = math.inf if deadline is None else deadline
            t0 = time.perf_counter()
            r = S(**args)
            ms = 1e3 * (time.perf_counter() - t0)
            st = S.stats()
        x = np.array(r["x"]).reshape(-1)
        g = np.array(r["g"]).reshape(-1)
        status = str(st.get("return_status", "unknown"))
        ok = (
            (bool(st.get("success", False)) or status == "Solved_To_Acceptable_Level")
            and violation(packed, x, g) <= FEASIBILITY
            and bool(np.all(np.isfinite(x)))
        )
        return SolveResult(
            x,
            np.array(r["lam_x"]).reshape(-1),
            np.array(r["lam_g"]).reshape(-1),
            float(r["f"]),
            ok,
            status,
            int(st.get("iter_count", -1)),
            ms,
            self.name,
            warm,
        )
