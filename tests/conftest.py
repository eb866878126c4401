"""Markers that select parts of the suite; the default run (``python -m pytest``) runs them all.

python -m pytest -m "not sim"            # no PyBullet walks
python -m pytest -m "not service"        # no Zenoh service, no child processes
python -m pytest -m "not slow"           # the quick loop
"""

from __future__ import annotations

import pytest

MARKERS = {
    "sim": "walks the robot in the PyBullet plant (stepopt.sim)",
    "service": "runs the Zenoh planner service (services/), in process or as child processes",
    "slow": "takes about 10 s or more on its own (long walks, cold whole-body plans, benchmarks)",
}


def pytest_configure(config: pytest.Config) -> None:
    for name, description in MARKERS.items():
        config.addinivalue_line("markers", f"{name}: {description}")
