"""How commands report: exit codes, errors as one line of JSON on stderr, summaries, files written.

Every command ends with one of the :class:`Exit` codes. A failure prints exactly one JSON
object on stderr, ``{"error": {"code", "message", "field"?}}``, and no traceback; the codes
are documented in each command's ``--help`` (:func:`epilog`) and in ``docs/cli.md``.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import textwrap
import traceback
from collections.abc import Callable
from enum import IntEnum
from pathlib import Path
from typing import Any, NoReturn

from stepopt.errors import InfeasibleError, SceneError, StepoptError


class Exit(IntEnum):
    """Exit codes of every ``stepopt`` command."""

    OK = 0
    INFEASIBLE = 1
    INVALID = 2
    UNAVAILABLE = 3
    OUTPUT = 4
    NO_DISPLAY = 5
    SIMULATION = 6
    INTERNAL = 70
    INTERRUPTED = 130


MEANING: dict[Exit, str] = {
    Exit.OK: "success",
    Exit.INFEASIBLE: "infeasible: no verified plan reaches the goal (the reason names the obstacle "
    "when the goal lies in one)",
    Exit.INVALID: "invalid input: command line (code usage), scene (invalid_scene, the field named), "
    "events (invalid_events), planner or robot config (invalid_config)",
    Exit.UNAVAILABLE: "the planner service could not be started, reached or answer in time",
    Exit.OUTPUT: "an output file (--plot, --json, --video, --out) cannot be written; what was computed "
    "before is still printed",
    Exit.NO_DISPLAY: "--gui without a display (DISPLAY unset): nothing was started",
    Exit.SIMULATION: "PyBullet could not set up or run the simulation",
    Exit.INTERNAL: "a bug: an unexpected exception (STEPOPT_DEBUG=1 prints its traceback)",
    Exit.INTERRUPTED: "interrupted (Ctrl-C or SIGTERM); child processes were stopped",
}


def epilog(*codes: Exit, extra: str = "") -> str:
    """The ``exit codes:`` block of a command's ``--help`` for ``codes`` (interrupted and internal always)."""
    shown = list(dict.fromkeys([Exit.OK, *codes, Exit.INTERRUPTED, Exit.INTERNAL]))
    lines = ["exit codes:"] + [code_line(c) for c in sorted(shown)]
    lines.append('errors: one JSON line on stderr, {"error": {"code", "message", "field"}}; see docs/cli.md')
    return (extra.rstrip() + "\n\n" if extra else "") + "\n".join(lines)


def code_line(c: Exit) -> str:
    """``  2    invalid input: ...`` wrapped to 96 columns."""
    return textwrap.fill(MEANING[c], width=96, initial_indent=f"  {int(c):<4} ", subsequent_indent=" " * 7)


class CommandError(StepoptError):
    """A failure of a command with its exit code and wire code.

    Attributes:
        exit_code: The process exit code (:class:`Exit`).
        code: The ``error.code`` of the JSON error.
        message: What went wrong and what to change.
        field: The offending option or field (``--plot``, ``scene.obstacles[0]``), or ``""``.
    """

    def __init__(self, exit_code: Exit, code: str, message: str, field: str = "") -> None:
        super().__init__(message)
        self.exit_code = exit_code
        self.code = code
        self.message = message
        self.field = field

    def to_json(self) -> dict[str, Any]:
        out: dict[str, Any] = {"code": self.code, "message": self.message}
        if self.field:
            out["field"] = self.field
        return {"error": out}


def error(obj: dict[str, Any], code: int) -> int:
    """Print ``obj`` as one line of JSON on stderr and return the exit ``code``."""
    print(json.dumps(obj), file=sys.stderr, flush=True)
    return code


def report_exception(exc: BaseException) -> int:
    """Print the JSON error of ``exc`` on stderr; return its exit code (see :class:`Exit`)."""
    from stepopt.config import ConfigError

    if isinstance(exc, KeyboardInterrupt):
        return error(
            {"error": {"code": "interrupted", "message": "interrupted; child processes stopped"}}, Exit.INTERRUPTED
        )
    if isinstance(exc, CommandError):
        return error(exc.to_json(), exc.exit_code)
    if isinstance(exc, SceneError):
        return error(exc.to_json(), Exit.INVALID)
    if isinstance(exc, ConfigError):
        return error(exc.to_json(), Exit.INVALID)
    if isinstance(exc, InfeasibleError):
        return error(exc.to_json(), Exit.INFEASIBLE)
    name = type(exc).__name__
    if name == "RobotModelError":
        return error(
            {"error": {"code": "invalid_config", "field": "--robot-config", "message": str(exc)}}, Exit.INVALID
        )
    if name == "CalibrationError":
        return error({"error": {"code": "calibration_failed", "message": str(exc)}}, Exit.INFEASIBLE)
    if name == "PerceptionError":
        return error({"error": {"code": "invalid_config", "field": "--calibration", "message": str(exc)}}, Exit.INVALID)
    if name == "SimulationError":
        return error({"error": {"code": "simulation", "message": str(exc)}}, Exit.SIMULATION)
    if isinstance(exc, StepoptError):
        return error({"error": {"code": "unavailable", "message": str(exc)}}, Exit.UNAVAILABLE)
    message = f"{name}: {exc}"
    if os.environ.get("STEPOPT_DEBUG"):
        traceback.print_exception(exc, file=sys.stderr)
    else:
        message += " (a bug; run with STEPOPT_DEBUG=1 for the traceback and report it)"
    return error({"error": {"code": "internal", "message": message}}, Exit.INTERNAL)


def guarded(run: Callable[[], int]) -> int:
    """Run a command; map any exception (and Ctrl-C) to its JSON error and exit code, never a traceback."""
    try:
        return int(run() or 0)
    except SystemExit as exc:  # argparse's --help (0) and usage errors (2, already reported)
        return int(exc.code or 0) if isinstance(exc.code, int) else Exit.INVALID
    except BrokenPipeError:  # stdout closed by the reader (| head): end quietly, as tools killed by SIGPIPE do
        devnull = os.open(os.devnull, os.O_WRONLY)
        os.dup2(devnull, sys.stdout.fileno())
        os.close(devnull)
        return Exit.OK
    except BaseException as exc:
        return report_exception(exc)


class HelpFormatter(argparse.HelpFormatter):
    """Plain-text help: prose paragraphs wrapped, indented blocks (examples, exit codes) kept as written,
    reST literals (````x````) shown as ``x``."""

    def _fill_text(self, text: str, width: int, indent: str) -> str:
        out = []
        for para in text.replace("``", "").split("\n\n"):
            lines = para.splitlines()
            if any(line.startswith((" ", "-")) for line in lines[1:]) or para.startswith(" "):
                out.append("\n".join(indent + line for line in lines))
            else:
                out.append(
                    textwrap.fill(
                        " ".join(line.strip() for line in lines), width, initial_indent=indent, subsequent_indent=indent
                    )
                )
        return "\n\n".join(out)


class Parser(argparse.ArgumentParser):
    """An argument parser whose usage errors are one JSON line on stderr (exit 2), help kept as text."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        kwargs.setdefault("formatter_class", HelpFormatter)
        super().__init__(*args, **kwargs)

    def error(self, message: str) -> NoReturn:
        print(
            json.dumps(
                {
                    "error": {
                        "code": "usage",
                        "message": f"{self.prog}: {message}",
                        "usage": " ".join(self.format_usage().split()),
                    }
                }
            ),
            file=sys.stderr,
            flush=True,
        )
        raise SystemExit(Exit.INVALID)


def writable(path: str | Path, option: str) -> Path:
    """``path`` if its folder exists and can be written, else :class:`CommandError` (exit 4) naming ``option``."""
    p = Path(path)
    parent = p.parent if str(p.parent) else Path(".")
    if not parent.is_dir():
        raise CommandError(Exit.OUTPUT, "output", f"cannot write {p}: the folder {parent} does not exist", option)
    if not os.access(parent, os.W_OK):
        raise CommandError(Exit.OUTPUT, "output", f"cannot write {p}: the folder {parent} is not writable", option)
    if p.is_dir():
        raise CommandError(Exit.OUTPUT, "output", f"cannot write {p}: it is a folder; give a file name", option)
    return p


def write_text(path: str | Path, text: str, option: str) -> None:
    """Write ``text`` to ``path``; an OSError becomes a :class:`CommandError` (exit 4) naming ``option``."""
    try:
        Path(path).write_text(text, encoding="utf-8")
    except OSError as exc:
        raise CommandError(Exit.OUTPUT, "output", f"cannot write {path}: {exc.strerror}", option) from None


def clean_json(obj: Any) -> Any:
    """``obj`` with every non-finite float (NaN, infinity) made ``null``: strict JSON."""
    if isinstance(obj, dict):
        return {k: clean_json(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [clean_json(v) for v in obj]
    if isinstance(obj, float) and not math.isfinite(obj):
        return None
    return obj


def to_json_text(obj: Any) -> str:
    """Indented strict JSON of ``obj`` (NaN as ``null``; numpy scalars as numbers)."""
    return json.dumps(clean_json(obj), indent=2, default=float, allow_nan=False)


def write_json(path: str | Path, obj: Any, option: str = "--json") -> None:
    """``obj`` as indented strict JSON in ``path`` (exit 4 when it cannot be written)."""
    write_text(path, to_json_text(obj) + "\n", option)


def add_output_options(p: argparse.ArgumentParser, what: str) -> None:
    """``--json FILE`` and ``--format text|json``: the one-line summary, or ``what`` as JSON."""
    p.add_argument("--json", metavar="FILE", help=f"also write the {what} as JSON to FILE")
    p.add_argument(
        "--format",
        choices=("text", "json"),
        default="text",
        help=f"stdout: a one-line human summary (text, default) or the {what} as JSON (json)",
    )


def emit(summary_line: str, obj: Any, args: argparse.Namespace) -> None:
    """Write ``obj`` to ``--json`` (if given), then print the summary line or, with ``--format json``, ``obj``."""
    if getattr(args, "json", None):
        write_json(args.json, obj)
    if getattr(args, "format", "text") == "json":
        print(to_json_text(obj), flush=True)
    else:
        print(summary_line, flush=True)
