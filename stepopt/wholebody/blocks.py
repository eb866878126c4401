"""Derivatives of the whole-body NLP: the footstep step blocks plus one body block, scattered.

The body block depends on ``w = (s_A, q_{n-1}, z)`` only (6 + nz numbers,
:func:`~stepopt.wholebody.problem.body_function`), so, as for one step
(:mod:`stepopt.nlp.blocks`), one SX function gives everything the real-time solver needs:

    rows_b,  J_b = ∂rows_b/∂w,  r_b,  ∇_w ‖r_b‖² = 2 J_{r,b}ᵀ r_b,  H^GN_b = 2 J_{r,b}ᵀ J_{r,b},
    H_b = ∇²_w (‖r_b‖² + λ_bᵀ rows_b),

one function per foot of ``A`` (``stepopt_body_all_<foot>``, ``stepopt_body_fg_<foot>``). A
:class:`WholeBodyEvaluator` evaluates the step blocks of the first ``m`` steps
(:class:`~stepopt.nlp.blocks.BlockEvaluator`) and the body block, and puts them in the dense
``J``, ``∇f`` and Lagrangian Hessian of ``x_m = (q_1…q_m, p_1…p_m, z)``: rows ``(step rows
(nr·m), body rows)``, the body block's columns those of ``p_{n-2}`` (none when ``n = 1``: it is
the parameter ``p0``), ``q_{n-1}`` and ``z``. :meth:`WholeBodyEvaluator.bound` fixes ``n`` and the
foot for one solve.
"""

from __future__ import annotations

import threading
import time
from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Side
from stepopt.nlp.blocks import BlockEvaluator, Evaluation
from stepopt.wholebody.body import SoleFrameKinematics
from stepopt.wholebody.problem import BodyLayout, body_function

FEET: tuple[Side, Side] = ("left", "right")


def body_function_names() -> list[str]:
    """The functions of a body library: ``stepopt_body_all_<foot>`` and ``stepopt_body_fg_<foot>``."""
    return [f"stepopt_body_{kind}_{side}" for side in FEET for kind in ("all", "fg")]


def body_block_functions(layout: BodyLayout, kinematics: Mapping[Side, SoleFrameKinematics]) -> list[ca.Function]:
    """Per foot of ``A``: ``stepopt_body_all_<foot>(stance, link, z, P_body, λ_b) -> (rows, J, r, ∇_w‖r‖², H^GN,
    H)`` and ``stepopt_body_fg_<foot>(stance, link, z, P_body) -> (rows, r)`` (see the module docstring)."""
    out: list[ca.Function] = []
    for side in FEET:
        body = body_function(layout, kinematics[side])
        stance, link, z, P = (body.sx_in(i) for i in range(4))
        rows, res = body(stance, link, z, P)
        w = ca.vertcat(stance, link, z)
        lam = ca.SX.sym("lam", rows.shape[0])
        J = ca.densify(ca.jacobian(rows, w))
        Jr = ca.densify(ca.jacobian(res, w))
        H, _ = ca.hessian(ca.sumsqr(res) + ca.dot(lam, rows), w)
        out.append(
            ca.Function(
                f"stepopt_body_all_{side}",
                [stance, link, z, P, lam],
                [rows, J, res, 2 * ca.mtimes(Jr.T, res), 2 * ca.mtimes(Jr.T, Jr), ca.densify(H)],
                ["stance", "link", "z", "p", "lam"],
                ["rows", "J", "r", "grad", "Hgn", "H"],
            )
        )
        out.append(
            ca.Function(
                f"stepopt_body_fg_{side}",
                [stance, link, z, P],
                [rows, res],
                ["stance", "link", "z", "p"],
                ["rows", "r"],
            )
        )
    return out


class _Buffered:
    """A CasADi function evaluated on preallocated NumPy arrays (as :mod:`stepopt.nlp.blocks`)."""

    def __init__(self, fn: ca.Function) -> None:
        self.buf, self.trigger = fn.buffer()
        self.ins = [np.zeros(fn.nnz_in(i)) for i in range(fn.n_in())]
        self.outs = [np.zeros(fn.nnz_out(i)) for i in range(fn.n_out())]
        # numpy's stubs give ndarray its __buffer__ only for Python >= 3.12, so mypy (3.11) rejects memoryview(a).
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
class WholeBodyEvaluation(Evaluation):
    """:class:`~stepopt.nlp.blocks.Evaluation` of ``x_m = (q, p, z)``, with the body block's Gauss–Newton
    Hessian ``H^GN_b`` ((6+nz)²) for :meth:`BoundEvaluator.gauss_newton`."""

    body_gn: NDArray[np.float64] | None = None


class WholeBodyEvaluator:
    """The step blocks and the body block of a whole-body NLP (see the module docstring).

    Args:
        steps: The footstep step blocks.
        body: The body layout.
        functions: ``stepopt_body_all_<foot>`` and ``stepopt_body_fg_<foot>`` for both feet.
    """

    def __init__(self, steps: BlockEvaluator, body: BodyLayout, functions: Mapping[str, ca.Function]) -> None:
        self.steps = steps
        self.body = body
        self.sizes = steps.sizes
        self.nr = steps.nr
        self.nz = body.nz
        self.nbr = body.n_rows
        self._fns = {name: functions[name] for name in body_function_names()}
        self._local = threading.local()

    def size_for(self, n: int) -> int:
        """The smallest map size ``≥ n`` of the step blocks."""
        return self.steps.size_for(n)

    def buffered(self, name: str) -> _Buffered:
        cache = self._local.__dict__.setdefault("fns", {})
        b = cache.get(name)
        if b is None:
            b = cache[name] = _Buffered(self._fns[name])
        return b

    def bound(self, n: int, reference: Side) -> BoundEvaluator:
        """The evaluator of solves with ``n`` active steps and the body placed by the ``reference`` sole."""
        return BoundEvaluator(self, n, reference)


class BoundEvaluator:
    """:class:`WholeBodyEvaluator` for one ``n`` and foot of ``A``: the interface the SQP calls
    (``size_for``, ``sizes``, ``evaluate``, ``values``, ``gauss_newton``), on ``x_m = (q, p, z)``,
    ``P_m = (shared, local_1…m, P_body)`` and ``λ = (step rows, body rows)``.

    Attributes:
        eval_s: Wall time spent in the block functions and their scattering since the last reset [s].
        calls: Evaluations since the last reset.
    """

    def __init__(self, owner: WholeBodyEvaluator, n: int, reference: Side) -> None:
        self.o = owner
        self.n = n
        self.reference = reference
        self.S, self.L = owner.steps.S, owner.steps.L
        self.sizes = owner.sizes
        self.eval_s = 0.0
        self.calls = 0
        self._cols: dict[int, tuple[NDArray[np.int64], NDArray[np.bool_]]] = {}

    def size_for(self, n: int) -> int:
        return self.o.size_for(n)

    def _columns(self, m: int) -> tuple[NDArray[np.int64], NDArray[np.bool_]]:
        """Columns of ``w = (s_A, q_{n-1}, z)`` in ``x_m`` and which are variables (``s_A = p0`` is not)."""
        got = self._cols.get(m)
        if got is None:
            n, nz = self.n, self.o.nz
            a = 3 * m + 3 * (n - 2) + np.arange(3) if n >= 2 else np.zeros(3, dtype=np.int64)
            cols = np.concatenate([a, 3 * (n - 1) + np.arange(3), 6 * m + np.arange(nz)]).astype(np.int64)
            valid = np.ones(cols.size, dtype=bool)
            valid[:3] = n >= 2
            got = self._cols[m] = (cols, valid)
        return got

    def _split(
        self, m: int, x: NDArray[np.float64], P: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64], NDArray[np.float64]]:
        nP = self.S + m * self.L
        Ps, Pb = P[:nP], P[nP:]
        n = self.n
        stance = x[3 * m + 3 * (n - 2) : 3 * m + 3 * (n - 1)] if n >= 2 else Ps[:3]
        return Ps, Pb, stance, x[3 * (n - 1) : 3 * n], x[6 * m :]

    def evaluate(
        self, m: int, x: NDArray[np.float64], P: NDArray[np.float64], lam: NDArray[np.float64]
    ) -> WholeBodyEvaluation:
        """Everything at ``x`` (see the class docstring) with row multipliers ``lam``."""
        t0 = time.perf_counter()
        o = self.o
        nr_m, nx_s = o.nr * m, 6 * m
        Ps, Pb, stance, link, z = self._split(m, x, P)
        es = o.steps.evaluate(m, x[:nx_s], Ps, lam[:nr_m])
        rows, Jb, res, gz, hgn, hb = o.buffered(f"stepopt_body_all_{self.reference}")(stance, link, z, Pb, lam[nr_m:])
        cols, valid = self._columns(m)
        nw = cols.size
        nx = nx_s + o.nz
        J = np.zeros((nr_m + o.nbr, nx))
        J[:nr_m, :nx_s] = es.J
        Jb = Jb.reshape(nw, -1).T  # column-major out: (rows × w)
        J[nr_m:, cols[valid]] = Jb[:, valid]
        grad = np.zeros(nx)
        grad[:nx_s] = es.grad
        grad[cols[valid]] += gz[valid]
        H = np.zeros((nx, nx))
        H[:nx_s, :nx_s] = es.H
        cv = cols[valid]
        H[np.ix_(cv, cv)] += hb.reshape(nw, nw)[np.ix_(valid, valid)]
        out = WholeBodyEvaluation(
            es.f + float(res @ res), grad, np.concatenate([es.g, rows]), J, H, es.blocks_gn, hgn.reshape(nw, nw).copy()
        )
        self.eval_s += time.perf_counter() - t0
        self.calls += 1
        return out

    def gauss_newton(self, m: int, e: Evaluation) -> NDArray[np.float64]:
        """The Gauss–Newton Hessian of the steps' and the body's residuals (positive semidefinite)."""
        assert isinstance(e, WholeBodyEvaluation) and e.body_gn is not None
        nx_s = 6 * m
        nx = nx_s + self.o.nz
        H = np.zeros((nx, nx))
        H[:nx_s, :nx_s] = self.o.steps.gauss_newton(m, e)
        cols, valid = self._columns(m)
        cv = cols[valid]
        H[np.ix_(cv, cv)] += e.body_gn[np.ix_(valid, valid)]
        return H

    def values(self, m: int, x: NDArray[np.float64], P: NDArray[np.float64]) -> tuple[float, NDArray[np.float64]]:
        """``(f, g)`` at ``x``."""
        t0 = time.perf_counter()
        Ps, Pb, stance, link, z = self._split(m, x, P)
        fs, gs = self.o.steps.values(m, x[: 6 * m], Ps)
        rows, res = self.o.buffered(f"stepopt_body_fg_{self.reference}")(stance, link, z, Pb)
        self.eval_s += time.perf_counter() - t0
        self.calls += 1
        return fs + float(res @ res), np.concatenate([gs, rows])
