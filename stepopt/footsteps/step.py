"""A footstep: which foot, and where its sole centre lands."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stepopt.errors import SceneError

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")


def other_side(side: Side) -> Side:
    """The other foot."""
    return "right" if side == "left" else "left"


def side_sign(side: Side) -> float:
    """``+1`` for the left foot, ``-1`` for the right foot (the lateral direction it lies to)."""
    return 1.0 if side == "left" else -1.0


def number_field(obj: dict, key: str, field: str) -> float:
    """The finite number ``obj[key]``; :class:`SceneError` naming ``field.key`` otherwise."""
    if not isinstance(obj, dict):
        raise SceneError(field, f"expected an object with x, y, theta, got {type(obj).__name__}")
    if key not in obj:
        raise SceneError(f"{field}.{key}", "missing number")
    v = obj[key]
    if isinstance(v, bool) or not isinstance(v, (int, float)):
        raise SceneError(f"{field}.{key}", f"expected a number, got {type(v).__name__}")
    if not math.isfinite(v):
        raise SceneError(f"{field}.{key}", f"must be finite, got {v}")
    return float(v)


def poses_of(steps: Sequence[Footstep]) -> np.ndarray:
    """The poses (n×3) ``(x, y, θ)`` [m, m, rad] of ``steps`` in one array."""
    return np.array([(s.x, s.y, s.theta) for s in steps], dtype=float).reshape(-1, 3)


@dataclass(frozen=True)
class Footstep:
    """A footprint: ``side`` and the sole-centre pose ``(x, y, theta)`` [m, m, rad], world frame."""

    side: Side
    x: float
    y: float
    theta: float = 0.0

    @property
    def pose(self) -> np.ndarray:
        """``(x, y, theta)`` as an array."""
        return np.array([self.x, self.y, self.theta])

    @property
    def xy(self) -> np.ndarray:
        """Sole centre ``(x, y)`` [m] as a (2,) array."""
        return np.array([self.x, self.y])

    @classmethod
    def at(cls, side: Side, pose: np.ndarray) -> Footstep:
        """The footstep of ``side`` at ``pose = (x, y, θ)`` [m, m, rad]."""
        return cls(side, float(pose[0]), float(pose[1]), float(pose[2]))

    def same_pose(self, other: Footstep, tol: float = 1e-9) -> bool:
        """Same side, and position and heading equal within ``tol`` [m, rad] (heading modulo 2π)."""
        dtheta = math.remainder(self.theta - other.theta, 2.0 * math.pi)
        return (
            self.side == other.side
            and abs(self.x - other.x) <= tol
            and abs(self.y - other.y) <= tol
            and abs(dtheta) <= tol
        )

    def to_json(self) -> dict:
        return {"side": self.side, "x": self.x, "y": self.y, "theta": self.theta}

    @classmethod
    def from_json(cls, obj: object, field: str = "footstep") -> Footstep:
        """Parse ``{"side", "x", "y", "theta"}``; raise :class:`SceneError` naming the field."""
        if not isinstance(obj, dict):
            raise SceneError(field, f"expected an object, got {type(obj).__name__}")
        side = obj.get("side")
        if side not in ("left", "right"):
            raise SceneError(f"{field}.side", f"must be 'left' or 'right', got {side!r}")
        return cls(side, *(number_field(obj, k, field) for k in ("x", "y", "theta")))


def pose_from_json(obj: object, field: str) -> np.ndarray:
    """Parse ``{"x", "y", "theta"}`` [m, m, rad] into an array; raise :class:`SceneError`."""
    if not isinstance(obj, dict):
        raise SceneError(field, f"expected an object with x, y, theta, got {type(obj).__name__}")
    return np.array([number_field(obj, k, field) for k in ("x", "y", "theta")])
