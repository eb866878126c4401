"""The seam of the footstep NLP: a :class:`Term` is one constraint or cost, in one file.

Like pink's ``Task``/``Limit``, a term knows four things about itself:

- its structure: :meth:`Term.parameters` (named parameter blocks with their sizes for a
  capacity), :meth:`Term.n_rows`, and :meth:`Term.key` (what it adds to the solver-cache key:
  two terms with the same key build the same rows);
- its CasADi expressions: :meth:`Term.rows` (constraint rows ``lb ≤ g(x, P) ≤ ub``) and/or
  :meth:`Term.cost` (a term of the objective);
- its numbers for one solve: :meth:`Term.values` (its parameter blocks),
  :meth:`Term.row_bounds` (``lb``, ``ub`` of its rows; ``∓inf`` parks a row) and
  :meth:`Term.variable_bounds` (bounds it puts on ``x``);
- its exact check: :meth:`Term.verify` on the plan's footsteps, against the exact
  geometry (rectangles, not the smooth bounds), returning violations.

A user adds a constraint by writing a term and passing it to the planner
(``FootstepPlanner(config, terms=default_terms(config) + [FacePoint(p)])``): it is built,
compiled, warm-started and verified like the built-in ones.
"""

from __future__ import annotations

from abc import ABC
from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.symbols import Symbols


class Term(ABC):  # noqa: B024 - every method has a default: a term overrides what it uses
    """One constraint or cost of the footstep NLP (see the module docstring)."""

    name: str = "term"

    def key(self) -> Hashable:
        """What fixes this term's expressions (joins the solver-cache key): its class and constants."""
        return (type(self).__module__, type(self).__qualname__)

    def parameters(self, cap: Capacity) -> Mapping[str, int]:
        """Parameter blocks of this term, ``name -> size``; names are prefixed by the term's name."""
        return {}

    def n_rows(self, cap: Capacity) -> int:
        """Number of constraint rows (0 for a pure cost)."""
        return 0

    def rows(self, s: Symbols) -> ca.SX | None:
        """The constraint rows ``g`` (``n_rows`` × 1), or ``None``."""
        return None

    def cost(self, s: Symbols) -> ca.SX | None:
        """This term's part of the objective (a scalar), or ``None``."""
        return None

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        """The value of each of this term's parameter blocks for the solve ``f``."""
        return {}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lb, ub)`` of this term's rows for the solve ``f`` (``-inf, inf`` parks a row)."""
        m = self.n_rows(f.cap)
        return np.full(m, -np.inf), np.full(m, np.inf)

    def variable_bounds(self, f: Formulation, lbx: NDArray[np.float64], ubx: NDArray[np.float64]) -> None:
        """Tighten the bounds of ``x = (q, p)`` for the solve ``f`` in place."""

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        """Violations of this term by the plan ``steps`` on the exact geometry (empty: it holds)."""
        return []

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
