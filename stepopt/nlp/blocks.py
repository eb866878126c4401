"""Derivatives of the composed NLP from one step's blocks, mapped over the steps.

Every row and residual of step ``i`` depends on ``z_i = (p_{i-1}, p_i, q_i)`` only (9 numbers,
:func:`stepopt.nlp.problem.step_function`), so one SX function of a generic step gives all the
real-time solver needs:

    rows_i,  J_i = ∂rows_i/∂z_i (nr×9),  r_i,  ∇_z ‖r_i‖² = 2 J_{r,i}ᵀ r_i,
    H^GN_i = 2 J_{r,i}ᵀ J_{r,i},         H_i = ∇²_z (‖r_i‖² + λ_iᵀ rows_i)          (9×9)

and ``Function.map(m, "serial")`` runs it over the first ``m`` steps. The generated C holds one
copy of the step's code whatever ``m`` (a library of a few hundred kB that compiles in seconds,
against minutes for the inlined NLP), and since nothing in it depends on the capacity, **one
library serves every capacity** of a term set: it holds the maps of the sizes
:func:`map_sizes`, and a solve of ``n`` active steps evaluates the smallest map ``m ≥ n`` (the
steps beyond ``n`` are parked: fixed variables, released rows, see
:meth:`~stepopt.nlp.problem.ProblemLayout.pack`).

:class:`BlockEvaluator` calls the mapped functions on preallocated buffers and scatters the
blocks into the dense ``J`` (rows step-major, ``i·nr + t``) and the Lagrangian Hessian ``H``
of the first ``m`` steps (``x_m = (q_1…q_m, p_1…p_m)``), with index arrays computed once per size.
"""

from __future__ import annotations

import threading
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.nlp.problem import ProblemLayout, step_function

MAP_SIZES = (4, 8, 12, 16, 20, 24, 32, 40)
"""Map sizes in every library (plus the capacities' step counts): a solve evaluates the smallest ``≥ n``."""


def map_sizes(steps: Sequence[int]) -> tuple[int, ...]:
    """The map sizes of a library for capacities of ``steps`` step slots: :data:`MAP_SIZES` up to the
    largest, and every capacity."""
    top = max(steps)
    return tuple(sorted({m for m in MAP_SIZES if m < top} | {int(s) for s in steps}))


def function_names(sizes: Sequence[int]) -> list[str]:
    """The functions of a library with maps of ``sizes``: ``stepopt_all_<m>`` and ``stepopt_fg_<m>``."""
    return [f"stepopt_{kind}_{m}" for m in sizes for kind in ("all", "fg")]


def step_derivatives(layout: ProblemLayout) -> tuple[ca.Function, ca.Function]:
    """``(step, step_all)``: the step function and its blocks
    ``step_all(prev, pose, q, local, shared, λ) -> (rows, J, r, ∇_z‖r‖², H^GN, H)`` (see the module docstring)."""
    step = step_function(layout)
    prev, pose, q, loc, sh = (step.sx_in(i) for i in range(5))
    rows, res = step(prev, pose, q, loc, sh)
    z = ca.vertcat(prev, pose, q)
    lam = ca.SX.sym("lam", rows.shape[0])
    J = ca.densify(ca.jacobian(rows, z))
    Jr = ca.densify(ca.jacobian(res, z))
    H, _ = ca.hessian(ca.sumsqr(res) + ca.dot(lam, rows), z)
    all_ = ca.Function(
        "stepopt_step_all",
        [prev, pose, q, loc, sh, lam],
        [rows, J, res, 2 * ca.mtimes(Jr.T, res), 2 * ca.mtimes(Jr.T, Jr), ca.densify(H)],
    )
    return step, all_


def block_functions(layout: ProblemLayout, sizes: Sequence[int]) -> list[ca.Function]:
    """Per map size ``m``: ``stepopt_all_m(x_m, P_m, λ_m) -> (rows nr×m, J nr×9m, r, ∇_z nr×m, H^GN 9×9m,
    H 9×9m)`` and ``stepopt_fg_m(x_m, P_m) -> (rows, r)``, with ``x_m`` (6m), ``P_m = (shared, local_1…m)``
    and ``λ_m`` (nr·m) the first ``m`` steps' parts."""
    step, all_ = step_derivatives(layout)
    S, L, nr = layout.shared.size, layout.local.size, layout.nr
    p0 = layout.shared.slice("p0")
    out: list[ca.Function] = []
    for m in sizes:
        x = ca.MX.sym("x", 6 * m)
        P = ca.MX.sym("P", S + m * L)
        lam = ca.MX.sym("lam", nr * m)
        q = ca.reshape(x[: 3 * m], 3, m)
        p = ca.reshape(x[3 * m :], 3, m)
        prev = ca.horzcat(P[p0], p[:, : m - 1])
        loc = ca.reshape(P[S:], L, m)
        sh = ca.repmat(P[:S], 1, m)
        blocks = all_.map(m, "serial")(prev, p, q, loc, sh, ca.reshape(lam, nr, m))
        out.append(
            ca.Function(
                f"stepopt_all_{m}", [x, P, lam], list(blocks), ["x", "p", "lam"], ["rows", "J", "r", "grad", "Hgn", "H"]
            )
        )
        rows, res = step.map(m, "serial")(prev, p, q, loc, sh)
        out.append(ca.Function(f"stepopt_fg_{m}", [x, P], [rows, res], ["x", "p"], ["rows", "r"]))
    return out


class _Buffered:
    """A CasADi function evaluated on preallocated NumPy arrays (``Function.buffer``: no conversions)."""

    def __init__(self, fn: ca.Function) -> None:
        self.fn = fn
        self.buf, self.trigger = fn.buffer()
        self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        for i, a in enumerate(self.ins):
            self.buf.set_arg(i, memoryview(a))  # type: ignore[arg-type]
        for i, a in enumerate(self.outs):
            self.buf.set_res(i, memoryview(a))  # type: ignore[arg-type]

    def __call__(self, *args: NDArray[np.float64]) -> list[NDArray[np.float64]]:
        for dst, src in zip(self.ins, args, strict=True):
            dst[:] = src
        self.trigger()
        return self.outs


@dataclass
class Evaluation:
    """The NLP of the first ``m`` steps at a point (arrays owned by the caller).

    Attributes:
        f: Objective ``Σ_i ‖r_i‖²``.
        grad: ``∇f`` (6m).
        g: Rows (nr·m), step-major.
        J: ``∂g/∂x`` (nr·m × 6m), dense.
        H: Lagrangian Hessian ``∇²(f + λᵀg)`` (6m × 6m) at the multipliers given.
        blocks_gn: ``H^GN_i`` (m×9×9), for :meth:`BlockEvaluator.gauss_newton`.
    """

    f: float
    grad: NDArray[np.float64]
    g: NDArray[np.float64]
    J: NDArray[np.float64]
    H: NDArray[np.float64]
    blocks_gn: NDArray[np.float64]


class _Scatter:
    """Index arrays of one map size: where each block entry lands in the dense ``J``, ``∇f``, ``H``."""

    def __init__(self, m: int, nr: int) -> None:
        i = np.arange(m)
        # columns of z_i = (p_{i-1}, p_i, q_i) in x_m = (q (3m), p (3m)); p_{-1} is the parameter p0
        cols = np.stack(
            [3 * m + 3 * (i - 1) + c for c in range(3)]
            + [3 * m + 3 * i + c for c in range(3)]
            + [3 * i + c for c in range(3)],
            axis=1,
        )  # m×9
        valid = np.ones((m, 9), dtype=bool)
        valid[0, :3] = False
        nx = 6 * m
        # J out (column-major nr×9m): entry (t, 9i + c) at index t + nr (9i + c), i.e. order [i, c, t]
        rows = i[:, None, None] * nr + np.arange(nr)[None, None, :]
        V = np.broadcast_to(valid[:, :, None], (m, 9, nr))
        self.j_src = np.nonzero(V.reshape(-1))[0]
        self.j_dst = (rows * nx + cols[:, :, None])[V]
        self.g_cols = cols[valid]
        self.g_valid = valid.reshape(-1)
        # H out (column-major 9×9m): entry (r, 9i + c) at r + 9 (9i + c): order [i, c, r]
        HV = valid[:, :, None] & valid[:, None, :]
        self.h_src = np.nonzero(HV.reshape(-1))[0]
        self.h_dst = (cols[:, :, None] * nx + cols[:, None, :])[HV]
        self.nx = nx


class BlockEvaluator:
    """The mapped block functions of a library, evaluated and scattered (see the module docstring).

    Args:
        layout: The layout (of any capacity of the term set: only its per-step structure is used).
        functions: ``stepopt_all_<m>`` and ``stepopt_fg_<m>`` for every map size ``m``.
    """

    def __init__(self, layout: ProblemLayout, functions: Mapping[str, ca.Function]) -> None:
        self.nr = layout.nr
        self.S, self.L = layout.shared.size, layout.local.size
        sizes = sorted(int(name.rsplit("_", 1)[1]) for name in functions if name.startswith("stepopt_all_"))
        if not sizes:
            raise ValueError("no stepopt_all_<m> function in the library")
        self.sizes = tuple(sizes)
        self._fns = dict(functions)
        self._scatters: dict[int, _Scatter] = {}
        self._local = threading.local()

    def size_for(self, n: int) -> int:
        """The smallest map size ``≥ n``.

        Raises:
            ValueError: ``n`` exceeds the largest map.
        """
        for m in self.sizes:
            if m >= n:
                return m
        raise ValueError(f"{n} steps: the library maps at most {self.sizes[-1]}")

    def _scatter_of(self, m: int) -> _Scatter:
        sc = self._scatters.get(m)
        if sc is None:  # built on first use of the size (a process uses a few)
            sc = self._scatters[m] = _Scatter(m, self.nr)
        return sc

    def _buffered(self, name: str) -> _Buffered:
        cache = self._local.__dict__.setdefault("fns", {})
        b = cache.get(name)
        if b is None:
            b = cache[name] = _Buffered(self._fns[name])
        return b

    def evaluate(self, m: int, x: NDArray[np.float64], P: NDArray[np.float64], lam: NDArray[np.float64]) -> Evaluation:
        """Everything at ``x`` (6m) with parameters ``P`` (``S + m L``) and row multipliers ``lam`` (nr·m)."""
        rows, Jb, res, gz, hgn, hb = self._buffered(f"stepopt_all_{m}")(x, P, lam)
        sc = self._scatter_of(m)
        nx = sc.nx
        J = np.zeros((self.nr * m, nx))
        J.reshape(-1)[sc.j_dst] = Jb[sc.j_src]
        grad: NDArray[np.float64] = np.bincount(sc.g_cols, weights=gz[sc.g_valid], minlength=nx).astype(float)
        H = np.bincount(sc.h_dst, weights=hb[sc.h_src], minlength=nx * nx).astype(float).reshape(nx, nx)
        return Evaluation(float(res @ res), grad, rows.copy(), J, H, hgn.reshape(m, 9, 9).copy())

    def gauss_newton(self, m: int, e: Evaluation) -> NDArray[np.float64]:
        """The Gauss–Newton Hessian ``Σ_i 2 J_{r,i}ᵀ J_{r,i}`` (6m × 6m) of an evaluation (no constraint
        curvature: positive semidefinite)."""
        sc = self._scatter_of(m)
        H = np.bincount(sc.h_dst, weights=e.blocks_gn.reshape(-1)[sc.h_src], minlength=sc.nx * sc.nx)
        return H.astype(float).reshape(sc.nx, sc.nx)

    def values(self, m: int, x: NDArray[np.float64], P: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """``(f, g)`` at ``x`` (6m)."""
        rows, res = self._buffered(f"stepopt_fg_{m}")(x, P)
        return float(res @ res), rows.copy()
