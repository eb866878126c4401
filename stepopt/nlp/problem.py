"""The footstep NLP composed from terms: built once per capacity, packed per solve.

:func:`build_problem` is the composer: the shared parameter blocks and every term's
blocks make ``P``; the rows of the terms, in order, make ``g``; their costs sum to ``f``::

    min_x  Σ_t f_t(x, P)    s.t.   lbg ≤ (g_1(x, P); …; g_T(x, P)) ≤ ubg,   lbx ≤ x ≤ ubx

:class:`ProblemLayout` is everything about the structure that does not need CasADi (row
offsets, parameter layout, cache key); :meth:`ProblemLayout.pack` turns a
:class:`~stepopt.nlp.formulation.Formulation` into the numbers of one solve.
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
from stepopt.nlp.symbols import ParamLayout, Symbols, shared_parameters
from stepopt.nlp.term import Term

PROBLEM_VERSION = 1
"""Bumped whenever the composed expressions change for the same terms (invalidates compiled caches)."""


@dataclass(frozen=True)
class Packed:
    """The numbers of one solve: parameters and bounds."""

    P: NDArray[np.float64]
    lbx: NDArray[np.float64]
    ubx: NDArray[np.float64]
    lbg: NDArray[np.float64]
    ubg: NDArray[np.float64]


class ProblemLayout:
    """The structure of a composed NLP, without its expressions.

    Args:
        terms: The terms, in order (their rows follow each other in ``g``).
        cap: The capacity.
    """

    def __init__(self, terms: Sequence[Term], cap: Capacity) -> None:
        self.terms = tuple(terms)
        self.cap = cap
        sizes = dict(shared_parameters(cap))
        for t in self.terms:
            for name, size in t.parameters(cap).items():
                if name in sizes:
                    raise ValueError(f"term {t!r}: parameter block {name!r} already declared; prefix it "
                                     "with the term's name")
                sizes[name] = size
        self.params = ParamLayout.of(sizes)
        self.row_slices: list[slice] = []
        off = 0
        for t in self.terms:
            m = t.n_rows(cap)
            self.row_slices.append(slice(off, off + m))
            off += m
        self.n_rows = off
        self.nx = 6 * cap.steps

    @property
    def key(self) -> str:
        """Cache key: a digest of the capacity and every term's key."""
        text = repr((PROBLEM_VERSION, self.cap, tuple(t.key() for t in self.terms)))
        return hashlib.sha256(text.encode()).hexdigest()[:20]

    def slice_of(self, term: Term) -> slice:
        """Rows of ``term`` in ``g``."""
        return self.row_slices[self.terms.index(term)]

    def pack(self, f: Formulation) -> Packed:
        """Parameters and bounds of the solve ``f``.

        Raises:
            ValueError: ``f`` is for another capacity, or a term gives a block of the wrong size.
        """
        if f.cap != self.cap:
            raise ValueError(f"formulation for {f.cap.name}, problem built for {self.cap.name}")
        values: dict[str, NDArray[np.float64]] = {
            "p0": np.asarray(f.support, dtype=float), "sides": f.side_signs,
            "foot": np.array(f.foot.half_extents)}
        lbx, ubx = np.full(self.nx, -np.inf), np.full(self.nx, np.inf)
        lbg, ubg = np.empty(self.n_rows), np.empty(self.n_rows)
        for t, sl in zip(self.terms, self.row_slices):
            values.update(t.values(f))
            lo, hi = t.row_bounds(f)
            lbg[sl], ubg[sl] = lo, hi
            t.variable_bounds(f, lbx, ubx)
        return Packed(self.params.pack(values), lbx, ubx, lbg, ubg)


@dataclass
class SymbolicProblem:
    """The CasADi expressions of a composed NLP: ``x``, ``P``, ``f``, ``g``."""

    layout: ProblemLayout
    x: ca.SX
    P: ca.SX
    f: ca.SX
    g: ca.SX

    def as_dict(self) -> dict[str, ca.SX]:
        """``{"x", "p", "f", "g"}`` for ``nlpsol``."""
        return {"x": self.x, "p": self.P, "f": self.f, "g": self.g}


def build_problem(terms: Sequence[Term], cap: Capacity) -> SymbolicProblem:
    """Compose ``terms`` into the NLP of capacity ``cap`` (pure; the caller caches it).

    Raises:
        ValueError: a term's rows do not have the size it declares.
    """
    layout = ProblemLayout(terms, cap)
    s = Symbols(cap, layout.params)
    rows: list[ca.SX] = []
    f: ca.SX = ca.SX(0)
    for t, sl in zip(layout.terms, layout.row_slices):
        g = t.rows(s)
        m = sl.stop - sl.start
        if g is None:
            if m:
                raise ValueError(f"term {t!r} declares {m} rows but builds none")
        else:
            if g.numel() != m:
                raise ValueError(f"term {t!r} declares {m} rows but builds {g.numel()}")
            rows.append(g)
        c = t.cost(s)
        if c is not None:
            f = f + c
    g_all = ca.vertcat(*rows) if rows else ca.SX(0, 1)
    return SymbolicProblem(layout, s.x, s.P, f, g_all)
