"""Running ``stepopt`` as a user does (a subprocess of the installed entry point) and checking what it leaves.

Every process a test starts carries ``STEPOPT_TEST_MARK=<uuid>`` in its environment, which its children inherit;
:func:`marked_processes` finds them in ``/proc`` (so another engineer's planner on the same machine never counts).
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
import uuid
from pathlib import Path
from typing import Any

ROOT = Path(__file__).resolve().parents[1]
SCENES = ROOT / "models" / "scenes"
_SCRIPT = Path(sys.executable).with_name("stepopt")
STEPOPT = [str(_SCRIPT)] if _SCRIPT.exists() else [sys.executable, "-m", "services.cli"]
if os.environ.get("PYTHONPATH", "").split(os.pathsep)[0] == str(ROOT):
    STEPOPT = [sys.executable, "-m", "services.cli"]  # a worktree on PYTHONPATH: its own CLI, not the installed one


def marked_env(mark: str | None = None, **extra: str) -> dict[str, str]:
    """The environment of a test's ``stepopt`` process, marked with ``mark`` (a new uuid by default)."""
    env = {**os.environ, "STEPOPT_TEST_MARK": mark or uuid.uuid4().hex, **extra}
    env.setdefault("PYTHONPATH", str(ROOT))
    return env


def run(
    *args: str | Path, env: dict[str, str] | None = None, timeout: float = 180.0, cwd: Path = ROOT
) -> subprocess.CompletedProcess[str]:
    """``stepopt ARGS`` to completion; stdout and stderr captured as text."""
    return subprocess.run(
        [*STEPOPT, *map(str, args)],
        capture_output=True,
        text=True,
        timeout=timeout,
        cwd=cwd,
        env=env or marked_env(),
        check=False,
    )


def error_of(proc: subprocess.CompletedProcess[str]) -> dict[str, Any]:
    """The JSON error: the last stderr line (progress lines may come before it); never a traceback."""
    assert "Traceback" not in proc.stderr, proc.stderr
    last = [line for line in proc.stderr.splitlines() if line.strip()][-1]
    return json.loads(last)["error"]


def marked_processes(mark: str) -> list[tuple[int, str]]:
    """``(pid, command line)`` of every live process whose environment holds ``STEPOPT_TEST_MARK=mark``."""
    needle = f"STEPOPT_TEST_MARK={mark}".encode()
    found = []
    for d in Path("/proc").iterdir():
        if not d.name.isdigit():
            continue
        try:
            if needle in (d / "environ").read_bytes().split(b"\0"):
                stat = (d / "stat").read_text()
                if stat[stat.rindex(")") + 2] != "Z":  # a zombie is dead, only not reaped yet
                    found.append((int(d.name), (d / "cmdline").read_bytes().replace(b"\0", b" ").decode()))
        except (OSError, ValueError):
            continue  # exited meanwhile, or not ours to read
    return found


def wait_no_marked_processes(mark: str, timeout: float = 15.0) -> list[tuple[int, str]]:
    """Wait until no process carries ``mark`` (checked every 50 ms, at most ``timeout`` s); return those left."""
    deadline = time.monotonic() + timeout
    left = marked_processes(mark)
    while left and time.monotonic() < deadline:
        time.sleep(0.05)  # polling /proc for a condition, with a deadline
        left = marked_processes(mark)
    return left
