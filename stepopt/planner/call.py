"""The book-keeping of one planning call, shared by the footstep and whole-body planners."""

from __future__ import annotations

import time
from dataclasses import dataclass, field

__all__ = ["Call"]


@dataclass
class Call:
    """Book-keeping of one planning call.

    Attributes:
        t0: When the call started [s, ``time.perf_counter()``].
        deadline: When its budget runs out [s, ``time.perf_counter()``].
        solves: Solver runs so far.
        built: Solvers (or NLPs) built during the call.
        tries: What was tried, in order (for the plan's stats).
    """

    t0: float
    deadline: float
    solves: int = 0
    built: int = 0
    tries: list[str] = field(default_factory=list)

    def left_ms(self) -> float:
        """Time left before the deadline [ms] (negative once past it)."""
        return 1e3 * (self.deadline - time.perf_counter())

    def pause(self, t: float) -> None:
        """Building took from ``t`` [s, ``time.perf_counter()``] until now: it does not eat the budget."""
        self.deadline += time.perf_counter() - t
