"""The footstep NLP composed from terms: one step function, built once per capacity, packed per solve.

Every term speaks for one generic step (:class:`~stepopt.nlp.term.StepSymbols`), so the composer
builds one SX function

    step(p_{i-1}, p_i, q_i, local_i, shared) -> (rows_i, residuals_i)

with the terms' rows stacked in order (``nr`` per step) and their residuals likewise; the NLP
of capacity ``N`` is that function on every step, ``x = (q_1 … q_N, p_1 … p_N)``:

    min_x  Σ_i ‖residuals_i‖²    s.t.   lbg ≤ (rows_1; …; rows_N) ≤ ubg,   lbx ≤ x ≤ ubx

Row ``t`` of step ``i`` is row ``i·nr + t`` of ``g``. The parameter vector is
``P = (shared, local_1, …, local_N)``: the shared blocks (start support ``p0``, sole half
extents, the terms' shared blocks), then each step's local blocks (its side ``σ_i``, the
terms' per-step blocks). :class:`ProblemLayout` knows all of this without CasADi;
:meth:`ProblemLayout.pack` turns a :class:`~stepopt.nlp.formulation.Formulation` into the numbers
of one solve; :func:`build_problem` gives the expressions (inlined per step, for IPOPT), and
:mod:`stepopt.nlp.blocks` the mapped step function and its derivative blocks (for the
real-time solver).
"""

from __future__ import annotations

import hashlib
from collections.abc import Sequence
from dataclasses import dataclass

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.params import ParamLayout
from stepopt.nlp.term import StepSymbols, Term

PROBLEM_VERSION = 2
"""Bumped whenever the composed expressions change for the same terms (invalidates compiled caches)."""

SHARED = {"p0": 3, "foot": 2}
"""Shared parameter blocks of every NLP: the start support pose ``p0`` and the sole half extents ``(a, b)``."""
LOCAL = {"side": 1}
"""Per-step parameter blocks of every NLP: the side ``σ_i`` (+1 left, -1 right)."""


@dataclass(frozen=True)
class Packed:
    """The numbers of one solve: parameters, bounds and the active step count ``n``."""

    P: NDArray[np.float64]
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]
    n: int


class ProblemLayout:
    """The structure of a composed NLP, without its expressions.

    Args:
        terms: The terms, in order (their rows follow each other in a step's rows).
        cap: The capacity.

    Raises:
        ValueError: two terms declare the same parameter block.
    """

    def __init__(self, terms: Sequence[Term], cap: Capacity) -> None:
        self.terms = tuple(terms)
        self.cap = cap
        shared, local = dict(SHARED), dict(LOCAL)
        for t in self.terms:
            for table, blocks in ((shared, t.shared_parameters(cap)), (local, t.step_parameters(cap))):
                for name, size in blocks.items():
                    if name in shared or name in local:
                        raise ValueError(
                            f"term {t!r}: parameter block {name!r} already declared; prefix it with the term's name"
                        )
                    table[name] = size
        self.shared = ParamLayout.of(shared)
        self.local = ParamLayout.of(local)
        self.row_slices: list[slice] = []
        off = 0
        for t in self.terms:
            m = t.n_rows(cap)
            self.row_slices.append(slice(off, off + m))
            off += m
        self.nr = off
        self.n_rows = off * cap.steps
        self.nx = 6 * cap.steps
        self.n_params = self.shared.size + cap.steps * self.local.size

    @property
    def key(self) -> str:
        """Cache key: a digest of the capacity and every term's key."""
        text = repr((PROBLEM_VERSION, self.cap, tuple(t.key() for t in self.terms)))
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def rows_of(self, term: Term) -> NDArray[np.int64]:
        """Global rows ``(N, rows)`` of ``term`` in ``g``."""
        sl = self.row_slices[self.terms.index(term)]
        return np.arange(self.cap.steps)[:, None] * self.nr + np.arange(sl.start, sl.stop)[None, :]

    def chain_rows(self) -> NDArray[np.int64] | None:
        """The global row of the chain equation of every pose component (3N), if a term is the chain."""
        from stepopt.nlp.terms.chain import Chain

        for t in self.terms:
            if isinstance(t, Chain):
                return self.rows_of(t).reshape(-1)
        return None

    def pack(self, f: Formulation) -> Packed:
        """Parameters and bounds of the solve ``f``.

        Raises:
            ValueError: ``f`` is for another capacity, or a term gives a block of the wrong size.
        """
        cap, N = self.cap, self.cap.steps
        if f.cap != cap:
            raise ValueError(f"formulation for {f.cap.name}, problem built for {cap.name}")
        shared: dict[str, NDArray[np.float64]] = {
            "p0": np.asarray(f.support, dtype=float),
            "foot": np.array(f.foot.half_extents),
        }
        local: dict[str, NDArray[np.float64]] = {"side": f.side_signs.reshape(N, 1)}
        lbx, ubx = np.full(self.nx, -np.inf), np.full(self.nx, np.inf)
        lbg, ubg = np.empty((N, self.nr)), np.empty((N, self.nr))
        # fixed poses: committed steps, and the parked ones repeating the final stance
        fixed = np.ones(N, dtype=bool)
        fixed[f.k : f.n] = False
        parked = f.parked_poses()
        pl = lbx[3 * N :].reshape(N, 3)
        pu = ubx[3 * N :].reshape(N, 3)
        pl[fixed] = pu[fixed] = parked[fixed]
        for t, sl in zip(self.terms, self.row_slices, strict=True):
            for name, v in t.values(f).items():
                (local if name in self.local_names else shared)[name] = v
            lo, hi = t.row_bounds(f)
            lbg[:, sl], ubg[:, sl] = lo, hi
            t.variable_bounds(f, lbx, ubx)
        P = np.empty(self.n_params)
        P[: self.shared.size] = self.shared.pack(shared)
        L = np.empty((N, self.local.size))
        for name, off, size in self.local.blocks:
            if name not in local:
                raise ValueError(f"per-step parameter block {name!r} has no value")
            v = np.asarray(local[name], dtype=float).reshape(N, -1)
            if v.shape[1] != size:
                raise ValueError(f"per-step parameter block {name!r}: {v.shape[1]} values per step, expected {size}")
            L[:, off : off + size] = v
        P[self.shared.size :] = L.reshape(-1)
        return Packed(P, lbx, ubx, lbg.reshape(-1), ubg.reshape(-1), f.n)

    @property
    def local_names(self) -> set[str]:
        return {b[0] for b in self.local.blocks}


def step_function(layout: ProblemLayout) -> ca.Function:
    """``step(prev (3), pose (3), q (3), local, shared) -> (rows (nr), residuals)`` of one generic step."""
    cap = layout.cap
    prev, pose, q = ca.SX.sym("prev", 3), ca.SX.sym("pose", 3), ca.SX.sym("q", 3)
    loc, sh = ca.SX.sym("local", layout.local.size), ca.SX.sym("shared", layout.shared.size)
    params = {name: loc[off : off + size] for name, off, size in layout.local.blocks}
    params.update({name: sh[off : off + size] for name, off, size in layout.shared.blocks})
    s = StepSymbols(cap, prev, pose, q, params["side"], params["foot"], params)
    rows: list[ca.SX] = []
    res: list[ca.SX] = []
    for t, sl in zip(layout.terms, layout.row_slices, strict=True):
        g = t.rows(s)
        m = sl.stop - sl.start
        if (0 if g is None else g.numel()) != m:
            raise ValueError(f"term {t!r} declares {m} rows per step but builds {0 if g is None else g.numel()}")
        if g is not None:
            rows.append(g)
        r = t.residuals(s)
        if r is not None:
            res.append(r)
    g_all = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    r_all = ca.vertcat(*res) if res else ca.SX(0, 1)
    return ca.Function(
        "stepopt_step",
        [prev, pose, q, loc, sh],
        [g_all, r_all],
        ["prev", "pose", "q", "local", "shared"],
        ["rows", "residuals"],
    )


@dataclass
class SymbolicProblem:
    """The CasADi expressions of a composed NLP (inlined per step): ``x``, ``P``, ``f = ‖r‖²``, ``g``, ``r``."""

    layout: ProblemLayout
    x: ca.SX
    P: ca.SX
    f: ca.SX
    g: ca.SX
    r: ca.SX
    step: ca.Function

    def as_dict(self) -> dict[str, ca.SX]:
        """``{"x", "p", "f", "g"}`` for ``nlpsol``."""
        return {"x": self.x, "p": self.P, "f": self.f, "g": self.g}


def build_problem(terms: Sequence[Term], cap: Capacity) -> SymbolicProblem:
    """Compose ``terms`` into the NLP of capacity ``cap`` (pure; the caller caches it)."""
    layout = ProblemLayout(terms, cap)
    step = step_function(layout)
    N = cap.steps
    x = ca.SX.sym("x", 6 * N)
    P = ca.SX.sym("P", layout.n_params)
    S, L = layout.shared.size, layout.local.size
    sh = P[:S]
    p0 = P[layout.shared.slice("p0")]
    rows, res = [], []
    for i in range(N):
        prev = p0 if i == 0 else x[3 * N + 3 * (i - 1) : 3 * N + 3 * i]
        g_i, r_i = step(
            prev, x[3 * N + 3 * i : 3 * N + 3 * i + 3], x[3 * i : 3 * i + 3], P[S + i * L : S + (i + 1) * L], sh
        )
        rows.append(g_i)
        res.append(r_i)
    g, r = ca.vertcat(*rows), ca.vertcat(*res)
    return SymbolicProblem(layout, x, P, ca.sumsqr(r), g, r, step)
