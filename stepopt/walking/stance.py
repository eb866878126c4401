"""Stances and step lists as the pattern generator takes them, in the world frame.

A footstep (:class:`stepopt.footsteps.step.Footstep`) is the pose of a sole centre
on flat ground (z = 0): position ``(x, y)`` [m] and heading ``theta`` [rad] about the
world z axis. :func:`parse_footsteps` accepts footsteps or their plan form
``{"side", "x", "y", "theta"}`` (or a whole plan ``{"footsteps": [...]}``) and checks
that sides alternate.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass

import numpy as np

from stepopt.errors import SceneError
from stepopt.footsteps.step import SIDES, Footstep, Side
from stepopt.geometry.se2 import midpose
from stepopt.walking.errors import WalkingError


@dataclass(frozen=True)
class Stance:
    """Both feet on the ground: the start (or final) stance.

    Attributes:
        left: Left sole pose (its ``side`` must be ``"left"``).
        right: Right sole pose (its ``side`` must be ``"right"``).
    """

    left: Footstep
    right: Footstep

    def __post_init__(self) -> None:
        if self.left.side != "left" or self.right.side != "right":
            raise WalkingError(
                f"stance: left foot has side {self.left.side!r} and right foot {self.right.side!r}; "
                "give the left footprint as `left` and the right one as `right`"
            )

    def foot(self, side: Side) -> Footstep:
        """Footprint of ``side``."""
        return self.left if side == "left" else self.right

    @property
    def midpoint(self) -> np.ndarray:
        """Midpoint of the two sole centres ``(x, y)`` [m]."""
        return 0.5 * (self.left.xy + self.right.xy)

    @property
    def pose(self) -> np.ndarray:
        """Stance pose: midpoint and mean heading ``(x, y, θ)`` [m, rad] (:func:`~stepopt.geometry.se2.midpose`)."""
        return midpose(self.left.pose, self.right.pose)

    @classmethod
    def of(cls, left: np.ndarray, right: np.ndarray) -> Stance:
        """The stance of the sole poses ``left`` and ``right`` ``(x, y, θ)`` [m, rad] (a scene's start)."""
        return cls(Footstep.at("left", left), Footstep.at("right", right))

    @classmethod
    def from_pose(cls, x: float = 0.0, y: float = 0.0, theta: float = 0.0, width: float = 0.19) -> Stance:
        """Stance centred at ``(x, y)`` [m] facing ``theta`` [rad], feet ``width`` [m] apart."""
        nx, ny = -math.sin(theta) * width / 2.0, math.cos(theta) * width / 2.0
        return cls(Footstep("left", x + nx, y + ny, theta), Footstep("right", x - nx, y - ny, theta))

    @classmethod
    def from_dict(cls, d: Mapping, field: str = "start") -> Stance:
        """Build from ``{"left": {x, y, theta}, "right": {x, y, theta}}`` (the scene's start stance)."""
        if not isinstance(d, Mapping) or "left" not in d or "right" not in d:
            raise WalkingError(f"{field}: expected {{'left': {{x, y, theta}}, 'right': {{x, y, theta}}}}")
        feet = {
            s: _footstep({"side": s, **{k: v for k, v in d[s].items() if k != "side"}}, f"{field}.{s}") for s in SIDES
        }
        return cls(feet["left"], feet["right"])


def as_stance(start: Stance | Mapping) -> Stance:
    """Coerce a :class:`Stance` or its dict form to a :class:`Stance`."""
    return start if isinstance(start, Stance) else Stance.from_dict(start)


def _footstep(d: Footstep | Mapping, field: str) -> Footstep:
    if isinstance(d, Footstep):
        return d
    if isinstance(d, Mapping) and "theta" not in d:
        d = {**d, "theta": 0.0}
    try:
        return Footstep.from_json(dict(d) if isinstance(d, Mapping) else d, field)
    except SceneError as exc:
        raise WalkingError(str(exc)) from None


def parse_footsteps(steps: Iterable[Footstep | Mapping] | Mapping, first_index: int = 0) -> list[Footstep]:
    """Coerce a step list (footsteps, plan dicts, or a whole plan ``{"footsteps": [...]}``).

    Args:
        steps: The steps to take, in order.
        first_index: Walk index of ``steps[0]``, used in error messages only.

    Raises:
        WalkingError: a step is malformed or two consecutive steps use the same side.
    """
    if isinstance(steps, Mapping):
        if "footsteps" not in steps:
            raise WalkingError("plan: expected a 'footsteps' list of {side, x, y, theta}")
        steps = steps["footsteps"]
    out: list[Footstep] = []
    for j, s in enumerate(steps):
        i = first_index + j
        f = _footstep(s, f"footsteps[{i}]")
        if out and out[-1].side == f.side:
            raise WalkingError(
                f"footsteps[{i}].side: {f.side!r} repeats the side of step {i - 1}; sides must alternate"
            )
        out.append(f)
    return out
