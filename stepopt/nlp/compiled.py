"""Compiled derivatives of a composed NLP: C code generation, compilation, an on-disk cache, loading.

The real-time solver evaluates a few CasADi functions per iteration (the objective, its
gradient and Hessian, the rows and their Jacobian: :meth:`GnSqpSolver.functions`).
:func:`compile_functions` writes them into one C file (``CodeGenerator``) and compiles it
with CasADi's ``shell`` importer (the system C compiler, ``$CC`` or ``gcc``; no Python
subprocess) into ``$STEPOPT_CACHE/nlp/<key>.so`` (default ``~/.cache/stepopt``), where ``key``
digests the layout (capacity and every term's key), the functions' signature and the
CasADi version. :func:`load_compiled` loads such a library with ``casadi.external`` in a
few milliseconds, so any process (service, simulation, ``stepopt plan``) starts on compiled
derivatives once the library exists (``stepopt prepare`` builds them, with progress).

Compilation is blocking and holds Python's GIL (CasADi's code generation and importer are
C++ calls): the library compiles synchronously (``compile = "sync"``, ``stepopt prepare``);
a process that must not stall hands the job to a :class:`Compiler` that runs elsewhere (the
planner service uses a child process, :mod:`services.compile_worker`).
"""

from __future__ import annotations

import hashlib
import os
import shutil
import threading
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

import casadi as ca

CFLAGS = ("-O1", "-fPIC")


def cache_dir() -> Path:
    """Where compiled NLP libraries are kept: ``$STEPOPT_CACHE/nlp`` (default ``~/.cache/stepopt/nlp``)."""
    return Path(os.environ.get("STEPOPT_CACHE", Path.home() / ".cache" / "stepopt")) / "nlp"


def compiler() -> str | None:
    """The C compiler (``$CC`` or gcc) if there is one on the PATH."""
    return shutil.which(os.environ.get("CC", "gcc"))


def library_key(layout_key: str, signature: str) -> str:
    """The cache key of a layout's library: layout, functions' signature, CasADi version, flags."""
    text = f"{layout_key}|{signature}|{ca.__version__}|{' '.join(CFLAGS)}"
    return hashlib.sha256(text.encode()).hexdigest()[:24]


def library_path(key: str) -> Path:
    """The file of library ``key`` in the cache."""
    return cache_dir() / f"nlp_{key}.so"


@dataclass(frozen=True)
class CompiledFunctions:
    """Functions loaded from a compiled library: name -> ``casadi.external`` function."""

    path: Path
    functions: dict[str, ca.Function]

    def __getitem__(self, name: str) -> ca.Function:
        return self.functions[name]


def source_of(functions: Sequence[ca.Function], name: str) -> str:
    """C source of ``functions`` in one file (nothing written in the working directory)."""
    cg = ca.CodeGenerator(name + ".c", {"with_header": False})
    for f in functions:
        cg.add(f)
    return cg.dump()


def compile_source(code: str, out: Path) -> Path:
    """Compile C ``code`` into the shared library ``out`` (atomic publish: another process may race).

    Raises:
        RuntimeError: no C compiler, or compilation failed.
    """
    if compiler() is None:
        raise RuntimeError(
            "no C compiler (install gcc or set CC) for compiled NLPs; the planner runs the uncompiled solver meanwhile"
        )
    out.parent.mkdir(parents=True, exist_ok=True)
    build = out.parent / f"build_{out.stem}_{os.getpid()}_{threading.get_ident()}"
    build.mkdir(parents=True, exist_ok=True)
    try:
        src = build / f"{out.stem}.c"
        src.write_text(code)
        try:
            imp = ca.Importer(
                str(src),
                "shell",
                {
                    "compiler": os.environ.get("CC", "gcc"),
                    "flags": list(CFLAGS),
                    "directory": str(build) + "/",
                    "cleanup": False,
                    "name": out.stem,
                },
            )
        except RuntimeError as exc:
            raise RuntimeError(f"compiling the NLP {out.stem} failed: {str(exc)[-1500:]}") from None
        staged = out.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
        shutil.copyfile(imp.library(), staged)
        os.replace(staged, out)
    finally:
        shutil.rmtree(build, ignore_errors=True)
    return out


def compile_functions(functions: Sequence[ca.Function], key: str) -> Path:
    """The compiled library of ``functions`` under ``key`` (compiled now unless it is in the cache)."""
    out = library_path(key)
    if out.exists():
        return out
    return compile_source(source_of(functions, f"nlp_{key}"), out)


def load_functions(path: Path, names: Sequence[str]) -> CompiledFunctions:
    """The functions ``names`` of the library ``path``."""
    return CompiledFunctions(path, {n: ca.external(n, str(path)) for n in names})


class Compilable(Protocol):
    """A solver that can run on compiled functions."""

    def functions(self) -> list[ca.Function]:
        """The symbolic functions it evaluates."""

    def signature(self) -> str:
        """What fixes those functions besides the layout (their names and formulas' version)."""

    def use_compiled(self, compiled: CompiledFunctions) -> None:
        """Switch to the compiled functions."""


class BackgroundCompiler(Protocol):
    """What compiles a :class:`Compilable`'s functions: now (:meth:`compile`) or in the background
    (:meth:`submit`, switching the solver when done). :class:`Compiler` compiles in this process; the
    app layer has one that compiles in a child process (``services.compile_worker``)."""

    def compile(self, layout_key: str, solver: Compilable) -> CompiledFunctions:
        """Compile (or find in the cache) and load, blocking."""

    def submit(self, layout_key: str, solver: Compilable) -> None:
        """Compile and switch ``solver`` to the result when it is ready."""


class Compiler:
    """Compiles in this process, blocking (``compile = "sync"``, ``stepopt prepare``)."""

    def compile(self, layout_key: str, solver: Compilable) -> CompiledFunctions:
        """Compile (or find in the cache) the solver's functions and load them."""
        functions = solver.functions()
        path = compile_functions(functions, library_key(layout_key, solver.signature()))
        return load_functions(path, [f.name() for f in functions])

    def submit(self, layout_key: str, solver: Compilable) -> None:
        """Compile now (this compiler has no background): same as :meth:`compile` then switch."""
        solver.use_compiled(self.compile(layout_key, solver))
