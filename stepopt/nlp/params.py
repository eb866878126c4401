"""Named parameter blocks laid out one after the other in a parameter vector ``P``.

The composed NLP (:mod:`stepopt.nlp.problem`) has two: the blocks shared by every step (the
start support pose, the sole, the terms' shared blocks) and the blocks of one step (its side,
the terms' per-step blocks), repeated step after step.
"""

from __future__ import annotations

from collections.abc import Mapping
from dataclasses import dataclass

import numpy as np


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
            P[off : off + size] = v
        return P
