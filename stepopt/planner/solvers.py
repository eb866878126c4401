"""The prebuilt solvers of the footstep NLP: one block library per term set, one solver per capacity.

A term set's step blocks (:mod:`stepopt.nlp.blocks`) do not depend on the capacity, so
:class:`StepLibrary` holds them once for every capacity class: compiled (a C library in the disk
cache, :mod:`stepopt.nlp.compiled`, loaded with ``casadi.external`` in milliseconds) or on
CasADi's virtual machine until the library is compiled. :class:`ProblemSolvers` holds, for one
capacity, the real-time solver (:class:`~stepopt.nlp.gnsqp.SqpSolver` on the library) and the
IPOPT reference (on the inlined symbolic NLP, built on first use). :class:`SolverCache` builds
each once, whoever asks first (the planner service shares one between its clients), and says
whether a call built something, so that a plan can report ``built``: the NLPs built during the
call (0 once prepared).
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable, Hashable, Sequence
from typing import Generic, TypeVar

import casadi as ca

from stepopt.nlp.blocks import BlockEvaluator, block_functions, function_names, map_sizes
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.compiled import (
    BackgroundCompiler,
    CompiledFunctions,
    Compiler,
    library_key,
    library_path,
    load_functions,
)
from stepopt.nlp.gnsqp import SqpSolver
from stepopt.nlp.problem import PROBLEM_VERSION, ProblemLayout, SymbolicProblem, build_problem
from stepopt.nlp.solver import IpoptSolver
from stepopt.nlp.term import Term
from stepopt.planner.config import PlannerConfig

K = TypeVar("K", bound=Hashable)
V = TypeVar("V")

SIGNATURE = "blocks-1:stepopt_all_m(x,P,lam)->(rows,J,r,grad,Hgn,H); stepopt_fg_m(x,P)->(rows,r)"
"""What a library's functions are (joins its cache key)."""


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
        return self.get_built(key, build)[0]

    def get_built(self, key: K, build: Callable[[], V]) -> tuple[V, bool]:
        """The value of ``key`` and whether this call built it."""
        value = self._entries.get(key)
        if value is not None:
            return value, False
        with self._lock:
            build_lock = self._building.setdefault(key, threading.Lock())
        with build_lock:
            value = self._entries.get(key)
            if value is not None:
                return value, False
            value = build()
            with self._lock:
                self._entries[key] = value
                self._building.pop(key, None)
        return value, True


def step_key(layout: ProblemLayout, sizes: Sequence[int]) -> str:
    """Digest of what fixes a term set's block library: the per-step structure (obstacle, vertex, bar
    and pin slots, every term's key) and the map sizes, not the step count."""
    c = layout.cap
    text = repr(
        (PROBLEM_VERSION, c.obstacles, c.vertices, c.bars, c.pins, tuple(t.key() for t in layout.terms), tuple(sizes))
    )
    return hashlib.sha256(text.encode()).hexdigest()[:20]


class StepLibrary:
    """The step blocks of one term set for every capacity class (a :class:`~stepopt.nlp.compiled.Compilable`).

    Args:
        layout: The layout of any capacity of the term set.
        sizes: Map sizes (:func:`~stepopt.nlp.blocks.map_sizes`).
        compiled: The loaded library, if it is in the disk cache.
    """

    def __init__(self, layout: ProblemLayout, sizes: Sequence[int], compiled: CompiledFunctions | None = None) -> None:
        self.layout = layout
        self.sizes = tuple(sizes)
        self.key = step_key(layout, self.sizes)
        self._functions: list[ca.Function] | None = None
        self._listeners: list[Callable[[BlockEvaluator], None]] = []
        self._lock = threading.Lock()
        self.compiled = compiled is not None
        if compiled is not None:
            self.evaluator = BlockEvaluator(layout, compiled.functions)
        else:
            self.evaluator = BlockEvaluator(layout, {f.name(): f for f in self.functions()})

    def functions(self) -> list[ca.Function]:
        """The symbolic block functions (built on first use: the compiled path never needs them)."""
        with self._lock:
            if self._functions is None:
                self._functions = block_functions(self.layout, self.sizes)
            return self._functions

    def signature(self) -> str:
        return SIGNATURE

    def use_compiled(self, compiled: CompiledFunctions) -> None:
        """Switch every solver on this library to the compiled functions."""
        ev = BlockEvaluator(self.layout, compiled.functions)
        with self._lock:
            self.evaluator = ev
            self.compiled = True
            listeners = list(self._listeners)
        for f in listeners:
            f(ev)

    def subscribe(self, listener: Callable[[BlockEvaluator], None]) -> None:
        """Call ``listener`` with the new evaluator when the library switches to compiled functions."""
        with self._lock:
            self._listeners.append(listener)


class ProblemSolvers:
    """The solvers of one capacity of a term set (see the module docstring).

    Args:
        layout: The layout.
        config: Planner parameters (solver options).
        library: The term set's block library.
    """

    def __init__(self, layout: ProblemLayout, config: PlannerConfig, library: StepLibrary) -> None:
        self.layout = layout
        self.config = config
        self.library = library
        self.rt = SqpSolver(layout, config.sqp, library.evaluator)
        library.subscribe(self.rt.use_evaluator)
        self._problem: SymbolicProblem | None = None
        self._ipopt: IpoptSolver | None = None
        self._lock = threading.Lock()

    @property
    def problem(self) -> SymbolicProblem:
        """The inlined symbolic NLP (built on first use, for IPOPT)."""
        with self._lock:
            if self._problem is None:
                self._problem = build_problem(self.layout.terms, self.layout.cap)
            return self._problem

    @property
    def ipopt_built(self) -> bool:
        """Whether the IPOPT reference's NLP is built."""
        return self._ipopt is not None and self._ipopt.built

    @property
    def ipopt(self) -> IpoptSolver:
        """The IPOPT reference (built on first use)."""
        p = self.problem
        with self._lock:
            if self._ipopt is None:
                self._ipopt = IpoptSolver(p, self.config.ipopt_tol, self.config.max_iter)
            return self._ipopt


class SolverCache:
    """Thread-safe solvers per ``(terms, capacity)`` for one :class:`PlannerConfig`.

    A term set whose block library is in the disk cache loads it in milliseconds (unless
    ``config.compile == "off"``); otherwise its blocks are built (about 0.2 s) and run on CasADi's
    virtual machine, compiled at once with ``"sync"``, or in the background by ``compiler`` with
    ``"background"`` (the compiler receives the built functions, never a recipe: a user's term
    survives).

    Args:
        config: Planner parameters.
        compiler: Compiles new libraries in the background (the app layer gives one that runs in a
            child process, :class:`services.compile_worker.ChildProcessCompiler`).
    """

    def __init__(self, config: PlannerConfig, compiler: BackgroundCompiler | None = None) -> None:
        self.config = config
        self.compiler = compiler
        self.sizes = map_sizes(config.capacity.steps)
        self._libraries: BuildOnce[str, StepLibrary] = BuildOnce()
        self._solvers: BuildOnce[str, ProblemSolvers] = BuildOnce()

    def __len__(self) -> int:
        return len(self._solvers)

    def library(self, terms: Sequence[Term]) -> tuple[StepLibrary, bool]:
        """The block library of ``terms`` and whether this call built it (loading it compiled from the
        disk cache is no build)."""
        layout = ProblemLayout(terms, self.config.capacity.of(self.config.capacity.steps[0]))
        key = step_key(layout, self.sizes)

        loaded = []

        def build() -> StepLibrary:
            mode = self.config.compile
            path = library_path(library_key(key, SIGNATURE))
            if mode != "off" and path.exists():
                try:
                    lib = StepLibrary(layout, self.sizes, load_functions(path, function_names(self.sizes)))
                    loaded.append(True)
                    return lib
                except RuntimeError:  # a stale or truncated file: rebuild it
                    path.unlink(missing_ok=True)
            lib = StepLibrary(layout, self.sizes)
            if mode == "sync":
                lib.use_compiled(Compiler().compile(key, lib))
            elif mode == "background" and self.compiler is not None:
                self.compiler.submit(key, lib)
            return lib

        lib, built = self._libraries.get_built(key, build)
        return lib, built and not loaded

    def prepare(self, terms: Sequence[Term], progress: Callable[[str], None] | None = None, ipopt: bool = False) -> int:
        """Build everything ``terms`` needs before a robot walks; returns how many things were built.

        The block library is compiled now, by the cache's compiler if it has one (unless
        ``config.compile == "off"``; once in the disk cache it only loads), the solvers of every
        capacity class are made, and with ``ipopt`` their IPOPT references too (the inlined NLPs:
        a fraction of a second each).
        """
        say = progress or (lambda _m: None)
        layout = ProblemLayout(terms, self.config.capacity.of(self.config.capacity.steps[0]))
        key = step_key(layout, self.sizes)
        cached = library_path(library_key(key, SIGNATURE)).exists()
        if self.config.compile != "off" and not cached:
            say(
                f"compiling the footstep NLP's step blocks (maps of {', '.join(map(str, self.sizes))} steps), "
                "once per term set: a few seconds"
            )
        lib, built = self.library(terms)
        n = int(built)
        if self.config.compile != "off" and not lib.compiled:
            lib.use_compiled((self.compiler or Compiler()).compile(key, lib))
        say(
            f"step blocks {'compiled' if lib.compiled else 'on CasADi virtual machine'}"
            f"{' (from the cache)' if cached else ''}"
        )
        for cap in self.config.capacity.all():
            solvers, b = self.get(terms, cap)
            n += int(b)
            if ipopt and not solvers.ipopt_built:
                solvers.ipopt.build()
                n += 1
                say(f"IPOPT reference of {cap.name} built")
        return n

    def get(self, terms: Sequence[Term], cap: Capacity) -> tuple[ProblemSolvers, bool]:
        """The solvers of ``(terms, cap)`` and whether this call built them (or their library)."""
        layout = ProblemLayout(terms, cap)
        lib, built_lib = self.library(terms)
        solvers = self._solvers.get(layout.key, lambda: ProblemSolvers(layout, self.config, lib))
        return solvers, built_lib
