"""Solvers shared by several planners: one NLP build per layout, whoever asks first.

Building an NLP and its solvers (symbolic derivatives, IPOPT/SQP set-up, optionally
compiled C) costs 0.1–2 s per layout, while a warm replan costs about 1 ms. A
service that keeps one :class:`~stepopt.planner.FootstepPlanner` per client (each
with its own warm start) therefore shares one :class:`SolverCache` between them, so
that a new client's first plan reuses the NLPs the others already built.
"""

from __future__ import annotations

import threading

from stepopt.geometry.footprint import FootSize
from stepopt.planner.config import PlannerConfig
from stepopt.planner.nlp import NlpLayout, build_nlp
from stepopt.planner.solve import NlpSolvers


class SolverCache:
    """Thread-safe map ``(layout, foot) -> NlpSolvers`` for one :class:`PlannerConfig`.

    Two threads asking for the same new layout build it once (the second waits);
    different layouts build in parallel. The solvers themselves serialize their
    calls (:meth:`NlpSolvers.solve` holds a lock), so planners in several threads
    may share them.
    """

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config
        self._lock = threading.Lock()
        self._entries: dict[tuple[NlpLayout, FootSize], NlpSolvers] = {}
        self._building: dict[tuple[NlpLayout, FootSize], threading.Lock] = {}

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, layout: NlpLayout, foot: FootSize) -> NlpSolvers:
        """The solvers of ``layout`` with soles ``foot``, built on first use."""
        key = (layout, foot)
        solvers = self._entries.get(key)
        if solvers is not None:
            return solvers
        with self._lock:
            build_lock = self._building.setdefault(key, threading.Lock())
        with build_lock:
            solvers = self._entries.get(key)
            if solvers is None:
                solvers = NlpSolvers(build_nlp(layout, foot, self.config), self.config)
                with self._lock:
                    self._entries[key] = solvers
                    self._building.pop(key, None)
        return solvers
