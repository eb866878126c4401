"""Solvers shared by several planners: one NLP build per layout, whoever asks first.

Building an NLP and its solvers (symbolic derivatives, IPOPT/SQP set-up, optionally
compiled C) costs 0.1–2 s per layout, while a warm replan costs about 1 ms. A
service that keeps one :class:`~stepopt.planner.FootstepPlanner` per client (each
with its own warm start) therefore shares one :class:`SolverCache` between them, so
that a new client's first plan reuses the NLPs the others already built.
"""

from __future__ import annotations

import threading
from collections.abc import Callable, Hashable
from typing import Generic, TypeVar

from stepopt.geometry.footprint import FootSize
from stepopt.planner.config import PlannerConfig
from stepopt.planner.nlp import NlpLayout, build_nlp
from stepopt.planner.solve import NlpSolvers

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")


class BuildOnce(Generic[K, V]):
    """Thread-safe map whose values are built on first use, once per key.

    Two threads asking for the same new key build it once (the second waits for the
    first); different keys build in parallel.
    """

    def __init__(self) -> None:
        self._lock = threading.Lock()
        self._entries: dict[K, V] = {}
        self._building: dict[K, threading.Lock] = {}

    def __len__(self) -> int:
        return len(self._entries)

    def get(self, key: K, build: Callable[[], V]) -> V:
        """The value of ``key``, made by ``build()`` if nobody has made it yet."""
        value = self._entries.get(key)
        if value is not None:
            return value
        with self._lock:
            build_lock = self._building.setdefault(key, threading.Lock())
        with build_lock:
            value = self._entries.get(key)
            if value is None:
                value = build()
                with self._lock:
                    self._entries[key] = value
                    self._building.pop(key, None)
        return value


class SolverCache:
    """Thread-safe map ``(layout, foot) -> NlpSolvers`` for one :class:`PlannerConfig`.

    Each layout is built once (:class:`BuildOnce`). The solvers serialize their calls
    (:meth:`NlpSolvers.solve` holds a lock), so planners in several threads may share them.
    """

    def __init__(self, config: PlannerConfig) -> None:
        self.config = config
        self._built: BuildOnce[tuple[NlpLayout, FootSize], NlpSolvers] = BuildOnce()

    def __len__(self) -> int:
        return len(self._built)

    def get(self, layout: NlpLayout, foot: FootSize) -> NlpSolvers:
        """The solvers of ``layout`` with soles ``foot``, built on first use."""
        return self._built.get((layout, foot),
                               lambda: NlpSolvers(build_nlp(layout, foot, self.config), self.config, foot))
