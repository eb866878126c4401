"""Zenoh key expressions of stepopt, with an optional robot prefix.

Without a robot name the keys are ``stepopt/plan``, ``stepopt/target``, ...;
with robot ``hrp2a`` they are ``stepopt/hrp2a/plan``, ``stepopt/hrp2a/target``, ...
so that one host (one planner service) can plan for several robots.
"""

from __future__ import annotations

import re
from dataclasses import dataclass

ROOT = "stepopt"
_ROBOT_RE = re.compile(r"^[A-Za-z0-9_\-]{1,64}$")
_RESERVED = frozenset({"plan", "target", "robot", "alive"})


def check_robot_name(robot: str) -> str:
    """Return ``robot`` if it can be one chunk of a key expression, else raise ``ValueError``.

    A robot name is 1 to 64 characters of ``A-Z a-z 0-9 _ -`` and not one of the
    top-level key words (``plan``, ``target``, ``robot``, ``alive``).
    """
    if not _ROBOT_RE.match(robot) or robot in _RESERVED:
        raise ValueError(f"robot name {robot!r}: use 1-64 letters, digits, '_' or '-', and none of {sorted(_RESERVED)}")
    return robot


@dataclass(frozen=True)
class Keys:
    """The key expressions of one robot (or of the unprefixed default robot)."""

    robot: str | None = None

    def __post_init__(self) -> None:
        if self.robot is not None:
            check_robot_name(self.robot)

    @property
    def prefix(self) -> str:
        """``stepopt`` or ``stepopt/<robot>``."""
        return ROOT if self.robot is None else f"{ROOT}/{self.robot}"

    @property
    def plan(self) -> str:
        """Queryable: plan requests (:mod:`services.protocol.messages`)."""
        return f"{self.prefix}/plan"

    @property
    def target(self) -> str:
        """Subscriber on the planner side: target updates."""
        return f"{self.prefix}/target"

    @property
    def plan_current(self) -> str:
        """Publication: the plan answering the newest target."""
        return f"{self.prefix}/plan/current"

    @property
    def robot_state(self) -> str:
        """Publication of the controller: robot state."""
        return f"{self.prefix}/robot/state"

    def alive(self, service: str) -> str:
        """Liveliness token of ``service`` (e.g. ``planner``)."""
        return f"{self.prefix}/alive/{service}"
