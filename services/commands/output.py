"""How commands report a run: the summary on stdout (and in a file), errors as JSON on stderr, exit codes."""

from __future__ import annotations

import json
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

from stepopt.errors import InfeasibleError, SceneError, StepoptError


def error(obj: dict[str, Any], code: int) -> int:
    """Print ``obj`` as one line of JSON on stderr and return the exit ``code``."""
    print(json.dumps(obj), file=sys.stderr)
    return code


def run_and_report(run: Callable[[], dict[str, Any]], json_path: str | None) -> int:
    """Run a simulation, print its summary (and write it to ``json_path``); return the exit code.

    Exit codes: 0 the run completed (``fell`` says how it went), 2 invalid scene or events,
    1 infeasible first plan, 3 planner unreachable or another stepopt error.
    """
    try:
        summary = run()
    except SceneError as exc:
        return error(exc.to_json(), 2)
    except InfeasibleError as exc:
        return error(exc.to_json(), 1)
    except StepoptError as exc:
        return error({"error": {"code": "unavailable", "message": str(exc)}}, 3)
    text = json.dumps(summary, indent=2)
    if json_path:
        Path(json_path).write_text(text + "\n", encoding="utf-8")
    print(text)
    return 0
