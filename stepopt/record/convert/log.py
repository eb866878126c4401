"""Python logging records as ``foxglove.Log`` messages."""

from __future__ import annotations

import logging
from typing import Any

from stepopt.record.foxglove import stamp

LEVELS = ((logging.CRITICAL, 5), (logging.ERROR, 4), (logging.WARNING, 3), (logging.INFO, 2), (logging.DEBUG, 1))
"""Python level (at least) -> ``foxglove.LogLevel`` (FATAL 5 ... DEBUG 1; 0 UNKNOWN)."""


def foxglove_level(levelno: int) -> int:
    """The ``foxglove.LogLevel`` of a Python logging level."""
    for py, fox in LEVELS:
        if levelno >= py:
            return fox
    return 0


def log_message(t_ns: int, record: logging.LogRecord) -> dict[str, Any]:
    """``record`` as a ``foxglove.Log`` stamped ``t_ns`` (the message formatted, exceptions included)."""
    message = record.getMessage()
    if record.exc_info:
        message = f"{message}\n{logging.Formatter().formatException(record.exc_info)}"
    return {
        "timestamp": stamp(t_ns),
        "level": foxglove_level(record.levelno),
        "message": message,
        "name": record.name,
        "file": record.pathname or "",
        "line": max(0, int(record.lineno or 0)),
    }


def log_line(t_ns: int, message: str, level: int = logging.INFO, name: str = "stepopt.record") -> dict[str, Any]:
    """A ``foxglove.Log`` of ``message`` at Python ``level``, stamped ``t_ns`` (what a recorder narrates itself)."""
    return {
        "timestamp": stamp(t_ns),
        "level": foxglove_level(level),
        "message": message,
        "name": name,
        "file": "",
        "line": 0,
    }
