"""The seam of the footstep NLP: a :class:`Term` is one constraint or cost, in one file.

Like pink's ``Task``/``Limit``, a term knows four things about itself:

- its structure: its parameters, per step (:meth:`Term.step_parameters`: one value block per
  step, e.g. that step's obstacle slots) and shared (:meth:`Term.shared_parameters`), its rows
  per step (:meth:`Term.n_rows`), and :meth:`Term.key` (what it adds to the solver-cache key:
  two terms with the same key build the same expressions);
- its CasADi expressions *for one generic step* ``i`` (:class:`StepSymbols`: the footprints
  ``p_{i-1}``, ``p_i``, the link ``q_i`` and the step's parameters): :meth:`Term.rows`
  (constraint rows ``lb ≤ g ≤ ub``) and/or :meth:`Term.residuals` (a least-squares cost
  ``‖r‖²``). Every step runs the same code, so the NLP is one step function mapped over the
  steps: compiled code stays small whatever the capacity;
- its numbers for one solve: :meth:`Term.values` (its parameter blocks: ``(N, size)`` per step,
  ``(size,)`` shared), :meth:`Term.row_bounds` (``(N, rows)`` arrays; ``∓inf`` parks a row) and
  :meth:`Term.variable_bounds` (bounds it puts on ``x = (q, p)``);
- its exact check: :meth:`Term.verify` on the plan's footsteps, against the exact geometry
  (rectangles, not the smooth bounds), returning violations.

A user adds a constraint by writing a term and passing it to the planner
(``FootstepPlanner(config, terms=default_terms(config) + [FacePoint(p)])``): it is built,
compiled, warm-started and verified like the built-in ones.
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Footstep
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.formulation import Formulation


class StepSymbols:
    """The symbols of one generic step ``i`` of the mapped NLP.

    Attributes:
        cap: The capacity being built.
        prev: Pose of footprint ``i-1`` (the start support's for ``i = 0``) ``(x, y, θ)``.
        pose: Pose of footprint ``i``.
        q: The link ``q_i = (dx, dy, dθ)``: ``pose = prev ⊕ q`` (the chain term's rows).
        side: ``σ_i``: +1 for a left step, -1 for a right one.
        foot: Sole half length and half width ``(a, b)`` [m].
    """

    def __init__(
        self, cap: Capacity, prev: ca.SX, pose: ca.SX, q: ca.SX, side: ca.SX, foot: ca.SX, params: Mapping[str, ca.SX]
    ) -> None:
        self.cap = cap
        self.prev = prev
        self.pose = pose
        self.q = q
        self.side = side
        self.foot = foot
        self._params = dict(params)

    @property
    def half_extents(self) -> tuple[ca.SX, ca.SX]:
        """``(a, b)`` [m]."""
        return self.foot[0], self.foot[1]

    def param(self, name: str) -> ca.SX:
        """A parameter block of this step (per-step or shared)."""
        try:
            return self._params[name]
        except KeyError:
            raise KeyError(f"no parameter block {name!r}; declare it in step_parameters or shared_parameters") from None


class Term:
    """One constraint or cost of the footstep NLP (see the module docstring); override what you use."""

    name: str = "term"

    def key(self) -> tuple[Hashable, ...]:
        """What fixes this term's expressions (joins the solver-cache key): its class and constants."""
        return (type(self).__module__, type(self).__qualname__)

    def step_parameters(self, cap: Capacity) -> Mapping[str, int]:
        """Per-step parameter blocks, ``name -> size`` (names prefixed by the term's name)."""
        return {}

    def shared_parameters(self, cap: Capacity) -> Mapping[str, int]:
        """Parameter blocks shared by all steps, ``name -> size``."""
        return {}

    def n_rows(self, cap: Capacity) -> int:
        """Constraint rows of one step (0 for a pure cost)."""
        return 0

    def rows(self, s: StepSymbols) -> ca.SX | None:
        """The constraint rows of one step (``n_rows`` × 1), or ``None``."""
        return None

    def residuals(self, s: StepSymbols) -> ca.SX | None:
        """Weighted residuals ``r`` of this step's least-squares cost ``‖r‖²``, or ``None``.

        The cost must be a sum of squares (the real-time solver's model is Gauss–Newton on it);
        write a weight ``w`` as ``√w`` in the residual, and a 0/1 selector ``e`` as ``e √w``.
        """
        return None

    def n_residuals(self, cap: Capacity) -> int:
        """Residuals of one step (0 when there is no cost)."""
        return 0

    def values(self, f: Formulation) -> Mapping[str, NDArray[np.float64]]:
        """The value of each parameter block for the solve ``f``: ``(N, size)`` per step, ``(size,)`` shared."""
        return {}

    def row_bounds(self, f: Formulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lb, ub)`` of this term's rows for the solve ``f``, each ``(N, n_rows)`` (``∓inf`` parks)."""
        shape = (f.cap.steps, self.n_rows(f.cap))
        return np.full(shape, -np.inf), np.full(shape, np.inf)

    def variable_bounds(self, f: Formulation, lbx: NDArray[np.float64], ubx: NDArray[np.float64]) -> None:
        """Tighten the bounds of ``x = (q (3N), p (3N))`` for the solve ``f`` in place."""

    def verify(self, f: Formulation, steps: Sequence[Footstep]) -> list[str]:
        """Violations of this term by the plan ``steps`` on the exact geometry (empty: it holds)."""
        return []

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
