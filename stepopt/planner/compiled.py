"""Compiled NLP derivatives: CasADi C code generation, gcc, and an on-disk cache.

``nlpsol(...).generate_dependencies(file.c)`` writes the C code of every
function the solver calls (objective, constraint Jacobian, Lagrangian
Hessian); compiled into a shared library and loaded back with
``nlpsol(name, plugin, "lib.so")``, the same solver runs several times faster
than on CasADi's virtual machine. Libraries are cached by the SHA-256 of their
source under ``$STEPOPT_CACHE`` (default ``~/.cache/stepopt/nlp``), so a layout
is compiled once per machine.
"""

from __future__ import annotations

import hashlib
import logging
import os
import shutil
import subprocess
import tempfile
import threading
from pathlib import Path

import casadi as ca

log = logging.getLogger("stepopt.planner.compiled")

CFLAGS = ("-O1", "-fPIC", "-shared")


def cache_dir() -> Path:
    """Where compiled NLP libraries are kept."""
    return Path(os.environ.get("STEPOPT_CACHE", Path.home() / ".cache" / "stepopt")) / "nlp"


def compiler() -> str | None:
    """The C compiler to use (``$CC`` or gcc), or None when there is none."""
    cc = os.environ.get("CC", "gcc")
    return shutil.which(cc)


def generate_source(solver: ca.Function) -> bytes:
    """C source of every NLP function ``solver`` calls (``generate_dependencies``).

    CasADi writes into the current directory, so this briefly changes it: call it from
    the main thread only (it takes about 0.2 s); :func:`build_library` may run anywhere.
    """
    with tempfile.TemporaryDirectory(prefix="stepopt-nlp-") as tmp:
        cwd = os.getcwd()
        try:
            os.chdir(tmp)
            solver.generate_dependencies("nlp.c")
        finally:
            os.chdir(cwd)
        return (Path(tmp) / "nlp.c").read_bytes()


def build_library(code: bytes) -> Path:
    """Compile C source into a shared library, or return the cached one with the same hash.

    Raises:
        RuntimeError: no C compiler, or the compiler failed (its stderr is in the message).
    """
    cc = compiler()
    if cc is None:
        raise RuntimeError("no C compiler (set CC or install gcc) for compiled NLPs")
    digest = hashlib.sha256(code + " ".join(CFLAGS).encode()).hexdigest()[:20]
    out = cache_dir() / f"nlp_{digest}.so"
    if out.exists():
        return out
    out.parent.mkdir(parents=True, exist_ok=True)
    with tempfile.TemporaryDirectory(prefix="stepopt-cc-") as tmp:
        src = Path(tmp) / "nlp.c"
        src.write_bytes(code)
        tmp_out = Path(tmp) / "nlp.so"
        proc = subprocess.run([cc, *CFLAGS, str(src), "-o", str(tmp_out)], capture_output=True, text=True)
        if proc.returncode != 0:
            raise RuntimeError(f"compiling the NLP failed: {proc.stderr[-2000:]}")
        # Atomic publish: other processes may compile the same layout concurrently.
        staged = out.with_suffix(f".{os.getpid()}.{threading.get_ident()}.tmp")
        shutil.copyfile(tmp_out, staged)
        os.replace(staged, out)
    log.info("compiled NLP library %s", out)
    return out
