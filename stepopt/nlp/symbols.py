"""The symbols of a footstep NLP: decision variables and named parameter blocks.

Decision variables ``x = (q, p)``: ``q = (q_1, …, q_N)`` the relative parameters of the
virtual links (3 per step, ``(dx, dy, dθ)`` of step ``i`` in the frame of step ``i-1``) and,
lifted, the world poses ``p_i`` of the footprints, tied to them by the chain
``p_i = p_{i-1} ⊕ q_i`` (:class:`~stepopt.nlp.terms.chain.Chain`). Every other term touches one
or two footprints, so derivatives stay sparse.

Parameters: the blocks every term shares (:data:`SHARED`: the start support pose ``p0``,
the side sign ``σ_i`` of every step, the sole half extents) and the blocks each term
declares (:meth:`~stepopt.nlp.term.Term.parameters`), laid out one after the other in
:class:`ParamLayout`.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import casadi as ca
import numpy as np

from stepopt.nlp.capacity import Capacity


def shared_parameters(cap: Capacity) -> dict[str, int]:
    """The parameter blocks of every footstep NLP and their sizes.

    - ``p0`` (3): pose of the start support foot (the foot that does not move first) [m, rad];
    - ``sides`` (N): ``σ_i = +1`` for a left step, ``-1`` for a right one;
    - ``foot`` (2): half length and half width of the sole ``(a, b)`` [m].
    """
    return {"p0": 3, "sides": cap.steps, "foot": 2}


@dataclass(frozen=True)
class ParamLayout:
    """Where each named parameter block lies in the parameter vector ``P``."""

    blocks: tuple[tuple[str, int, int], ...]  # (name, offset, size)

    @classmethod
    def of(cls, sizes: Mapping[str, int]) -> ParamLayout:
        """Blocks in the order given."""
        out, off = [], 0
        for name, size in sizes.items():
            out.append((name, off, int(size)))
            off += int(size)
        return cls(tuple(out))

    @property
    def size(self) -> int:
        """Length of ``P``."""
        return self.blocks[-1][1] + self.blocks[-1][2] if self.blocks else 0

    def slice(self, name: str) -> slice:
        """The slice of block ``name``."""
        for n, off, size in self.blocks:
            if n == name:
                return slice(off, off + size)
        raise KeyError(f"no parameter block {name!r}; blocks: {[b[0] for b in self.blocks]}")

    def pack(self, values: Mapping[str, np.ndarray]) -> np.ndarray:
        """``P`` from the value of every block.

        Raises:
            ValueError: a block is missing or has the wrong size.
        """
        P = np.empty(self.size)
        for name, off, size in self.blocks:
            if name not in values:
                raise ValueError(f"parameter block {name!r} has no value")
            v = np.asarray(values[name], dtype=float).reshape(-1)
            if v.size != size:
                raise ValueError(f"parameter block {name!r}: {v.size} values, expected {size}")
            P[off: off + size] = v
        return P


class Symbols:
    """CasADi symbols of one capacity: ``x = (q, p)`` and ``P`` split into named blocks."""

    def __init__(self, cap: Capacity, layout: ParamLayout) -> None:
        n = cap.steps
        self.cap = cap
        self.layout = layout
        self.q = ca.SX.sym("q", 3 * n)
        self.p = ca.SX.sym("p", 3 * n)
        self.x = ca.vertcat(self.q, self.p)
        self.P = ca.SX.sym("P", layout.size)

    def param(self, name: str) -> ca.SX:
        """The symbols of parameter block ``name``."""
        return self.P[self.layout.slice(name)]

    def step(self, i: int) -> ca.SX:
        """``q_i = (dx, dy, dθ)`` of step ``i`` (0-based)."""
        return self.q[3 * i: 3 * i + 3]

    def pose(self, i: int) -> ca.SX:
        """World pose ``p_i`` of footprint ``i`` (0-based, the footprint of step ``i``)."""
        return self.p[3 * i: 3 * i + 3]

    def ground(self, i: int) -> ca.SX:
        """Footprint ``i`` of the sequence ``(p0, p_1, …, p_N)``: ``ground(0)`` is the start support."""
        return self.param("p0") if i == 0 else self.pose(i - 1)

    @property
    def half_extents(self) -> tuple[ca.SX, ca.SX]:
        """Sole half length and half width ``(a, b)`` [m] (parameters)."""
        foot = self.param("foot")
        return foot[0], foot[1]

    def side(self, i: int) -> ca.SX:
        """``σ_i``: +1 for a left step, -1 for a right one."""
        return self.param("sides")[i]
