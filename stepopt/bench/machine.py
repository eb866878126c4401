"""A short description of the machine a benchmark ran on."""

from __future__ import annotations

import os
import platform


def cpu_name() -> str:
    """CPU model name from /proc/cpuinfo (or platform.processor())."""
    try:
        with open("/proc/cpuinfo") as f:
            for line in f:
                if line.startswith("model name"):
                    return line.split(":", 1)[1].strip()
    except OSError:
        pass
    return platform.processor() or "unknown CPU"


def machine_note() -> dict:
    """CPU, core count, Python and CasADi versions."""
    import casadi

    return {
        "cpu": cpu_name(),
        "cores": os.cpu_count(),
        "python": platform.python_version(),
        "casadi": casadi.__version__,
        "platform": platform.platform(),
    }
