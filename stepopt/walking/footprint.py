"""Footprints and stances: where the soles go, in the world frame.

A footprint is the pose of a sole centre on flat ground (z = 0): position
``(x, y)`` [m] and heading ``theta`` [rad] about the world z axis. The planner
emits the steps to take as ``{"footsteps": [{"side", "x", "y", "theta"}, ...]}``;
:func:`parse_footprints` accepts that list of dicts (or :class:`Footprint`
objects) and checks that sides alternate.
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass
from typing import Literal

import numpy as np

from stepopt.walking.errors import WalkingError
from stepopt.walking.gait import SwingArc

Side = Literal["left", "right"]
SIDES: tuple[Side, Side] = ("left", "right")


def other_side(side: Side) -> Side:
    """Return the opposite side: ``"left"`` <-> ``"right"``."""
    return "right" if side == "left" else "left"


@dataclass(frozen=True)
class Footprint:
    """Pose of one sole centre on the ground, world frame.

    Attributes:
        side: ``"left"`` or ``"right"`` foot.
        x: Sole centre x [m].
        y: Sole centre y [m].
        theta: Sole heading about z [rad].
        arc: Swing-arc override for the step that lands here (e.g. a high arc
            to cross a bar); ``None`` uses the gait's default step height.
    """

    side: Side
    x: float
    y: float
    theta: float = 0.0
    arc: SwingArc | None = None

    @property
    def xy(self) -> np.ndarray:
        """Sole centre ``(x, y)`` [m] as a (2,) array."""
        return np.array([self.x, self.y])

    def same_pose(self, other: Footprint, tol: float = 1e-9) -> bool:
        """True if ``other`` has the same side, position and heading within ``tol`` [m, rad].

        The swing arc is not compared.
        """
        dtheta = math.remainder(self.theta - other.theta, 2.0 * math.pi)
        return (
            self.side == other.side
            and abs(self.x - other.x) <= tol
            and abs(self.y - other.y) <= tol
            and abs(dtheta) <= tol
        )

    def to_dict(self) -> dict:
        """Return the plan form ``{"side", "x", "y", "theta"}`` (plus arc fields if set)."""
        d: dict = {"side": self.side, "x": self.x, "y": self.y, "theta": self.theta}
        if self.arc is not None:
            d["step_height"] = self.arc.height
            d["clearance"] = self.arc.clearance
        return d

    @classmethod
    def from_dict(cls, d: Mapping, field: str = "footstep") -> Footprint:
        """Build from ``{"side", "x", "y", "theta"[, "step_height"[, "clearance"]]}``.

        ``step_height`` [m] and ``clearance`` [m] (optional) request a high arc
        for the step landing on this footprint, see :class:`SwingArc`.

        Raises:
            WalkingError: a key is missing, a side is not left/right, or a number is not finite.
        """
        if not isinstance(d, Mapping):
            raise WalkingError(f"{field}: expected an object {{side, x, y, theta}}, got {type(d).__name__}")
        missing = [k for k in ("side", "x", "y") if k not in d]
        if missing:
            raise WalkingError(f"{field}: missing key(s) {missing}; a footstep is {{side, x, y, theta}}")
        side = d["side"]
        if side not in SIDES:
            raise WalkingError(f"{field}.side: {side!r} is not 'left' or 'right'")
        vals = {}
        for k in ("x", "y", "theta"):
            v = d.get(k, 0.0)
            try:
                v = float(v)
            except (TypeError, ValueError):
                raise WalkingError(f"{field}.{k}: {v!r} is not a number") from None
            if not math.isfinite(v):
                raise WalkingError(f"{field}.{k}: {v} is not finite")
            vals[k] = v
        arc = None
        if "step_height" in d or "clearance" in d:
            if "step_height" not in d:
                raise WalkingError(f"{field}: 'clearance' needs 'step_height' (the peak sole height [m])")
            arc = SwingArc(height=float(d["step_height"]), clearance=float(d.get("clearance", 0.0)))
        return cls(side=side, x=vals["x"], y=vals["y"], theta=vals["theta"], arc=arc)


@dataclass(frozen=True)
class Stance:
    """Both feet on the ground: the start (or final) stance.

    Attributes:
        left: Left sole pose (its ``side`` must be ``"left"``).
        right: Right sole pose (its ``side`` must be ``"right"``).
    """

    left: Footprint
    right: Footprint

    def __post_init__(self) -> None:
        if self.left.side != "left" or self.right.side != "right":
            raise WalkingError(
                f"stance: left foot has side {self.left.side!r} and right foot {self.right.side!r}; "
                "give the left footprint as `left` and the right one as `right`"
            )

    def foot(self, side: Side) -> Footprint:
        """Footprint of ``side``."""
        return self.left if side == "left" else self.right

    @property
    def midpoint(self) -> np.ndarray:
        """Midpoint of the two sole centres ``(x, y)`` [m]."""
        return 0.5 * (self.left.xy + self.right.xy)

    @classmethod
    def from_pose(cls, x: float = 0.0, y: float = 0.0, theta: float = 0.0, width: float = 0.19) -> Stance:
        """Stance centred at ``(x, y)`` [m] facing ``theta`` [rad], feet ``width`` [m] apart."""
        nx, ny = -math.sin(theta) * width / 2.0, math.cos(theta) * width / 2.0
        return cls(Footprint("left", x + nx, y + ny, theta), Footprint("right", x - nx, y - ny, theta))

    @classmethod
    def from_dict(cls, d: Mapping, field: str = "start") -> Stance:
        """Build from ``{"left": {x, y, theta}, "right": {x, y, theta}}`` (the scene's start stance)."""
        if not isinstance(d, Mapping) or "left" not in d or "right" not in d:
            raise WalkingError(f"{field}: expected {{'left': {{x, y, theta}}, 'right': {{x, y, theta}}}}")
        feet = {s: Footprint.from_dict({"side": s, **{k: v for k, v in d[s].items() if k != "side"}},
                                       f"{field}.{s}") for s in SIDES}
        return cls(feet["left"], feet["right"])


def as_stance(start: Stance | Mapping) -> Stance:
    """Coerce a :class:`Stance` or its dict form to a :class:`Stance`."""
    return start if isinstance(start, Stance) else Stance.from_dict(start)


def parse_footprints(
    steps: Iterable[Footprint | Mapping] | Mapping, first_index: int = 0
) -> list[Footprint]:
    """Coerce a step list (Footprints, plan dicts, or a whole plan ``{"footsteps": [...]}``).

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
    out: list[Footprint] = []
    for j, s in enumerate(steps):
        i = first_index + j
        f = s if isinstance(s, Footprint) else Footprint.from_dict(s, f"footsteps[{i}]")
        if f.side not in SIDES:
            raise WalkingError(f"footsteps[{i}].side: {f.side!r} is not 'left' or 'right'")
        if out and out[-1].side == f.side:
            raise WalkingError(
                f"footsteps[{i}].side: {f.side!r} repeats the side of step {i - 1}; sides must alternate"
            )
        out.append(f)
    return out


@dataclass(frozen=True)
class SoleSize:
    """Rectangular sole, centred on the footprint.

    Attributes:
        length: Along the foot heading [m].
        width: Across the foot [m].
    """

    length: float = 0.24
    width: float = 0.14


def sole_corners(x: float, y: float, theta: float, sole: SoleSize = SoleSize()) -> np.ndarray:
    """Corners (4, 2) [m] of the sole rectangle at ``(x, y, theta)``, counter-clockwise.

    ``corner = (x, y) + R(theta) (±length/2, ±width/2)``.
    """
    hl, hw = sole.length / 2.0, sole.width / 2.0
    local = np.array([[hl, hw], [-hl, hw], [-hl, -hw], [hl, -hw]])
    c, s = math.cos(theta), math.sin(theta)
    R = np.array([[c, -s], [s, c]])
    return local @ R.T + np.array([x, y])
