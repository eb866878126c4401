"""Compile an NLP's functions in another process: ``python -m services.compile_worker``.

CasADi's code generation and its shell importer are C++ calls that keep Python's GIL
for their whole run (seconds for a 40-step capacity), so a planner that must keep
answering hands compilation to this process instead: stdin holds the *serialized CasADi
functions* the solver evaluates (never a recipe to rebuild them, which could drop a
user's term) and the cache key; this process compiles them into the disk cache
(:func:`stepopt.nlp.compiled.compile_functions`) and prints ``{"path": ...}`` as one JSON
line (``{"error": ...}`` on failure).
"""

from __future__ import annotations

import json
import pickle
import subprocess
import sys
import threading
from collections.abc import Callable
from pathlib import Path

from stepopt.nlp.compiled import Compilable, CompiledFunctions, library_key, load_functions


def main() -> int:
    import casadi as ca

    from stepopt.nlp.compiled import compile_functions

    job = pickle.loads(sys.stdin.buffer.read())
    functions = [ca.Function.deserialize(s) for s in job["functions"]]
    try:
        path = compile_functions(functions, job["key"])
    except (RuntimeError, OSError) as exc:
        print(json.dumps({"error": str(exc)}))
        return 1
    print(json.dumps({"path": str(path)}))
    return 0


class ChildProcessCompiler:
    """A :class:`~stepopt.nlp.compiled.Compiler` that compiles in a child process, in the background.

    Args:
        on_error: Called with the reason when a compilation fails (the solver keeps its
            uncompiled functions).
    """

    def __init__(self, on_error: Callable[[str], None] | None = None) -> None:
        self.on_error = on_error
        self._threads: list[threading.Thread] = []

    def compile(self, layout_key: str, solver: Compilable) -> CompiledFunctions:
        """Compile now (in a child process, waiting for it) and load."""
        functions = solver.functions()
        key = library_key(layout_key, solver.signature())
        job = pickle.dumps({"key": key, "functions": [f.serialize() for f in functions]})
        proc = subprocess.run(
            [sys.executable, "-m", "services.compile_worker"], input=job, capture_output=True, timeout=1800, check=False
        )
        lines = proc.stdout.decode().strip().splitlines()
        out = json.loads(lines[-1]) if lines else {"error": proc.stderr.decode()[-500:]}
        if "error" in out:
            raise RuntimeError(out["error"])
        return load_functions(Path(out["path"]), [f.name() for f in functions])

    def submit(self, layout_key: str, solver: Compilable) -> None:
        """Compile in the background; the solver switches to the compiled functions when they are ready."""

        def run() -> None:
            try:
                solver.use_compiled(self.compile(layout_key, solver))
            except (RuntimeError, OSError, subprocess.SubprocessError, ValueError) as exc:
                if self.on_error is not None:
                    self.on_error(str(exc))

        t = threading.Thread(target=run, daemon=True, name="stepopt-compile")
        t.start()
        self._threads.append(t)

    def wait(self, timeout: float | None = None) -> None:
        """Wait for the compilations submitted so far."""
        for t in self._threads:
            t.join(timeout)


if __name__ == "__main__":
    raise SystemExit(main())
