"""The whole-body NLP's solvers, on the footstep NLP's solver layer.

- :class:`WholeBodySqp`: the real-time SQP (:class:`~stepopt.nlp.gnsqp.SqpSolver`) with the body
  variables ``z`` as more QP variables beside the free links (the chain still eliminates the
  poses) and the body rows after the step rows; it evaluates the step and body blocks of
  :mod:`stepopt.wholebody.blocks`, bound to the solve's final stance.
- IPOPT (:class:`~stepopt.nlp.solver.IpoptSolver`) on the inlined problem
  (:func:`~stepopt.wholebody.problem.build_wholebody_problem`): cold fallback, the strict
  cascade's levels (:mod:`stepopt.wholebody.cascade`) and the benchmark's baseline.
- :class:`BodyLibrary`: the body blocks of one body term set and robot for both feet, compiled
  (:mod:`stepopt.nlp.compiled`: C in the disk cache, loaded in milliseconds) or on CasADi's
  virtual machine; the step blocks are a footstep :class:`~stepopt.planner.solvers.StepLibrary`
  of the whole body's step terms.
- :class:`WholeBodySolverCache`: everything built once per key, whoever asks first, sharing a
  footstep :class:`~stepopt.planner.solvers.SolverCache` (the planner service's: one cache for
  both NLPs); it says whether a call built something (``PlanStats.built``).
"""

from __future__ import annotations

import hashlib
import threading
from collections.abc import Callable, Mapping, Sequence

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Side
from stepopt.nlp.capacity import Capacity
from stepopt.nlp.compiled import (
    BackgroundCompiler,
    CompiledFunctions,
    Compiler,
    library_key,
    library_path,
    load_functions,
)
from stepopt.nlp.problem import ProblemLayout
from stepopt.nlp.solver import IpoptSolver, SolveResult
from stepopt.nlp.term import Term
from stepopt.planner.solvers import BuildOnce, SolverCache, StepLibrary
from stepopt.wholebody.blocks import FEET, WholeBodyEvaluator, body_block_functions, body_function_names
from stepopt.wholebody.body import SoleFrameKinematics
from stepopt.wholebody.cascade import Level, level_problem
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.problem import (
    BodyLayout,
    WholeBodyLayout,
    WholeBodyPacked,
    WholeBodySymbolic,
    build_wholebody_problem,
)
from stepopt.wholebody.sqp import WholeBodySqp

BODY_SIGNATURE = (
    "body-1:stepopt_body_all_<foot>(stance,link,z,P,lam)->(rows,J,r,grad,Hgn,H); "
    "stepopt_body_fg_<foot>(stance,link,z,P)->(rows,r)"
)
"""What a body library's functions are (joins its cache key)."""

Kinematics = Callable[[], Mapping[Side, SoleFrameKinematics]]
"""Makes the robot's kinematics in the frame of either sole (only when a library is built, not loaded)."""


def kinematics_key(digest: str, config: WholeBodyConfig) -> str:
    """What fixes the body's kinematics: the robot model's digest and the body spheres."""
    return hashlib.sha256(repr((digest, config.spheres)).encode()).hexdigest()[:20]


class BodyLibrary:
    """The body blocks of one body term set for both feet of ``A`` (a :class:`~stepopt.nlp.compiled.Compilable`).

    Args:
        layout: The body layout.
        kinematics: Makes the robot's kinematics (only called to build the symbolic functions).
        compiled: The loaded library, if it is in the disk cache.
    """

    def __init__(self, layout: BodyLayout, kinematics: Kinematics, compiled: CompiledFunctions | None = None) -> None:
        self.layout = layout
        self.key = layout.key
        self._kinematics = kinematics
        self._functions: list[ca.Function] | None = None
        self._listeners: list[Callable[[Mapping[str, ca.Function]], None]] = []
        self._lock = threading.Lock()
        self.compiled = compiled is not None
        self.current: Mapping[str, ca.Function] = (
            compiled.functions if compiled is not None else {f.name(): f for f in self.functions()}
        )

    def functions(self) -> list[ca.Function]:
        """The symbolic body block functions (built on first use: the compiled path never needs them)."""
        with self._lock:
            if self._functions is None:
                self._functions = body_block_functions(self.layout, self._kinematics())
            return self._functions

    def signature(self) -> str:
        return BODY_SIGNATURE

    def use_compiled(self, compiled: CompiledFunctions) -> None:
        """Switch every solver on this library to the compiled functions."""
        with self._lock:
            self.current = compiled.functions
            self.compiled = True
            listeners = list(self._listeners)
        for f in listeners:
            f(compiled.functions)

    def subscribe(self, listener: Callable[[Mapping[str, ca.Function]], None]) -> None:
        """Call ``listener`` with the new functions when the library switches to compiled ones."""
        with self._lock:
            self._listeners.append(listener)


class AuxiliaryIpopt:
    """IPOPT on the inlined problem (:class:`~stepopt.wholebody.problem.WholeBodySymbolic`), solving for the
    numbers and start of ``x = (q, p, z)`` (its auxiliary variables added and removed)."""

    name = "ipopt"

    def __init__(self, problem: WholeBodySymbolic, ipopt: IpoptSolver) -> None:
        self.problem = problem
        self.ipopt = ipopt

    def solve(
        self,
        packed: WholeBodyPacked,
        x0: NDArray[np.float64],
        lam_x0: NDArray[np.float64] | None = None,
        lam_g0: NDArray[np.float64] | None = None,
        deadline: float | None = None,
    ) -> SolveResult:
        pr = self.problem
        pe, xe = pr.extend(packed, x0)
        a = pr.N_AUX
        lx = None if lam_x0 is None else np.concatenate([lam_x0, np.zeros(a)])
        lg = None if lam_g0 is None else np.concatenate([lam_g0, np.zeros(a)])
        r = self.ipopt.solve(pe, xe, lx, lg, deadline)
        r.x, r.lam_x, r.lam_g = pr.strip(r.x), pr.strip(r.lam_x), pr.strip(r.lam_g, rows=True)
        return r


class WholeBodySolvers:
    """The solvers of one capacity of a whole-body term set: the real-time SQP, and IPOPT per foot of ``A``
    (built on first use).

    Args:
        layout: The whole-body layout.
        config: Whole-body parameters (solver options).
        steps: The step terms' block library.
        body: The body block library.
        step_terms: The step terms (for the inlined problem).
        kinematics: Makes the robot's kinematics (for the inlined problem).
    """

    def __init__(
        self,
        layout: WholeBodyLayout,
        config: WholeBodyConfig,
        steps: StepLibrary,
        body: BodyLibrary,
        step_terms: Sequence[Term],
        kinematics: Kinematics,
    ) -> None:
        self.layout = layout
        self.config = config
        self.step_terms = tuple(step_terms)
        self._kinematics = kinematics
        self._steps, self._body = steps, body
        self.rt = WholeBodySqp(layout, config.sqp, self._evaluator())
        steps.subscribe(lambda _ev: self.rt.use_evaluator(self._evaluator()))
        body.subscribe(lambda _fns: self.rt.use_evaluator(self._evaluator()))
        self._ipopt: BuildOnce[tuple[Side, bool], AuxiliaryIpopt] = BuildOnce()
        self._problems: BuildOnce[Side, WholeBodySymbolic] = BuildOnce()
        self._levels: BuildOnce[tuple, IpoptSolver] = BuildOnce()

    def _evaluator(self) -> WholeBodyEvaluator:
        return WholeBodyEvaluator(self._steps.evaluator, self.layout.body, self._body.current)

    @property
    def compiled(self) -> bool:
        """Whether both block libraries run compiled."""
        return self._steps.compiled and self._body.compiled

    def problem(self, reference: Side) -> WholeBodySymbolic:
        """The inlined symbolic NLP with the body placed by the ``reference`` sole (built on first use)."""
        return self._problems.get(
            reference, lambda: build_wholebody_problem(self.layout, self.step_terms, self._kinematics()[reference])
        )

    def ipopt(self, reference: Side, warm: bool = False) -> tuple[AuxiliaryIpopt, bool]:
        """IPOPT with the body placed by ``reference`` (``warm``: the warm-start options), and whether this
        call built it."""
        c = self.config
        opts: dict[str, object] = {"acceptable_iter": 0}
        if warm:
            opts.update(c.warm_ipopt_options())

        def build() -> AuxiliaryIpopt:
            problem = self.problem(reference)
            s = IpoptSolver(problem, c.footsteps.ipopt_tol, c.ipopt_max_iter, opts)  # type: ignore[arg-type]
            s.build()
            return AuxiliaryIpopt(problem, s)

        return self._ipopt.get_built((reference, warm), build)

    def cascade(self, reference: Side, levels: Sequence[Level]) -> tuple[list[IpoptSolver], int]:
        """IPOPT on every level of the cascade ``levels`` after the first
        (:func:`~stepopt.wholebody.cascade.level_problem`) with the body placed by ``reference``, and how many
        this call built."""
        c = self.config
        key = repr(tuple((tuple(t.key() for t in lv.rows), tuple(t.key() for t in lv.costs)) for lv in levels))
        built = 0
        out = []
        for k in range(1, len(levels)):

            def build(k: int = k) -> IpoptSolver:
                lp = level_problem(self.problem(reference), levels, k)
                s = IpoptSolver(lp, c.footsteps.ipopt_tol, c.ipopt_max_iter, {"acceptable_iter": 0})  # type: ignore[arg-type]
                s.build()
                return s

            s, b = self._levels.get_built((reference, key, k), build)
            out.append(s)
            built += int(b)
        return out, built

    def body_values(
        self, packed: WholeBodyPacked, x: NDArray[np.float64]
    ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """The body rows and residuals at the solution ``x`` (full, ``(q, p, z)``)."""
        N, n = self.layout.cap.steps, packed.n
        stance = x[3 * N + 3 * (n - 2) : 3 * N + 3 * (n - 1)] if n >= 2 else packed.P[:3]
        o = self.layout.n_step_params
        rows, res = self.rt.blocks.buffered(f"stepopt_body_fg_{packed.reference}")(
            stance, x[3 * (n - 1) : 3 * n], x[self.layout.z_slice()], packed.P[o : o + self.layout.body.params.size]
        )
        return rows.copy(), res.copy()


def _library_of(
    mode: str, key: str, signature: str, names: Sequence[str], make: Callable[[CompiledFunctions | None], object]
) -> tuple[object, bool]:
    """Load a library from the disk cache (unless ``mode == "off"``), else make it uncompiled; ``(it, loaded)``."""
    path = library_path(library_key(key, signature))
    if mode != "off" and path.exists():
        try:
            return make(load_functions(path, names)), True
        except RuntimeError:  # a stale or truncated file: rebuild it
            path.unlink(missing_ok=True)
    return make(None), False


class WholeBodySolverCache:
    """Thread-safe whole-body solvers for one :class:`WholeBodyConfig` (see the module docstring).

    Args:
        config: Whole-body parameters.
        steps: The footstep solver cache to share (its config must be ``config.footsteps``); by default a
            private one.
        compiler: Compiles new libraries in the background (``footsteps.compile = "background"``; the
            app layer gives one that runs in a child process); default: ``steps``'s.

    Raises:
        ValueError: ``steps`` was made for another footstep configuration.
    """

    def __init__(
        self, config: WholeBodyConfig, steps: SolverCache | None = None, compiler: BackgroundCompiler | None = None
    ) -> None:
        if steps is not None and steps.config != config.footsteps:
            raise ValueError("steps: this SolverCache was built for another PlannerConfig than config.footsteps")
        self.config = config
        self.steps = steps if steps is not None else SolverCache(config.footsteps, compiler)
        self.compiler = compiler if compiler is not None else self.steps.compiler
        self._bodies: BuildOnce[str, BodyLibrary] = BuildOnce()
        self._solvers: BuildOnce[str, WholeBodySolvers] = BuildOnce()

    @classmethod
    def beside(cls, config: WholeBodyConfig, steps: SolverCache) -> WholeBodySolverCache:
        """The whole-body cache of ``config`` sharing the footstep cache ``steps`` (one cache for both NLPs) when
        ``steps`` is for ``config.footsteps``, else a private one with the same compiler."""
        if steps.config == config.footsteps:
            return cls(config, steps)
        return cls(config, compiler=steps.compiler)

    def __len__(self) -> int:
        return len(self._solvers) + len(self._bodies)

    def body_library(self, layout: BodyLayout, kinematics: Kinematics) -> tuple[BodyLibrary, bool]:
        """The body library of ``layout`` and whether this call built it (loading it compiled is no build)."""
        loaded: list[bool] = []

        def build() -> BodyLibrary:
            mode = self.config.footsteps.compile
            lib, was_loaded = _library_of(
                mode, layout.key, BODY_SIGNATURE, body_function_names(), lambda c: BodyLibrary(layout, kinematics, c)
            )
            assert isinstance(lib, BodyLibrary)
            loaded.append(was_loaded)
            if not was_loaded:
                if mode == "sync":
                    lib.use_compiled(Compiler().compile(layout.key, lib))
                elif mode == "background" and self.compiler is not None:
                    self.compiler.submit(layout.key, lib)
            return lib

        lib, built = self._bodies.get_built(layout.key, build)
        return lib, built and not (loaded and loaded[0])

    def get(
        self, step_terms: Sequence[Term], body: BodyLayout, cap: Capacity, kinematics: Kinematics
    ) -> tuple[WholeBodySolvers, int]:
        """The solvers of ``(step terms, body, cap)`` and how many libraries this call built."""
        steps, built_steps = self.steps.library(step_terms)
        lib, built_body = self.body_library(body, kinematics)
        layout = WholeBodyLayout(ProblemLayout(step_terms, cap), body)
        solvers = self._solvers.get(
            layout.key, lambda: WholeBodySolvers(layout, self.config, steps, lib, step_terms, kinematics)
        )
        return solvers, int(built_steps) + int(built_body)

    def prepare(
        self,
        step_terms: Sequence[Term],
        body: BodyLayout,
        kinematics: Kinematics,
        progress: Callable[[str], None] | None = None,
        ipopt: bool = False,
    ) -> int:
        """Build (and compile, unless ``footsteps.compile == "off"``) what whole-body planning needs before a
        robot walks; returns how many things were built (0 once everything is in the disk cache)."""
        say = progress or (lambda _m: None)
        n = self.steps.prepare(step_terms, progress)
        cached = library_path(library_key(body.key, BODY_SIGNATURE)).exists()
        if self.config.footsteps.compile != "off" and not cached:
            say(
                "compiling the whole-body NLP's body blocks (kinematics, derivatives, Hessians of both soles' "
                "frames), once per robot and body term set: a minute or so"
            )
        lib, built = self.body_library(body, kinematics)
        n += int(built)
        if self.config.footsteps.compile != "off" and not lib.compiled:
            lib.use_compiled((self.compiler or Compiler()).compile(body.key, lib))
        say(
            f"body blocks {'compiled' if lib.compiled else 'on CasADi virtual machine'}"
            f"{' (from the cache)' if cached else ''}"
        )
        for cap in self.config.footsteps.capacity.all():
            solvers, b = self.get(step_terms, body, cap, kinematics)
            n += b
            if ipopt:
                for side in FEET:
                    _s, built_ipopt = solvers.ipopt(side)
                    n += int(built_ipopt)
        return n
