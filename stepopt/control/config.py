"""Parameters of the stack of tasks and of the walking controller (frozen dataclasses).

All load from a mapping (e.g. a TOML table) with :func:`stepopt.config.from_dict`;
unknown keys are rejected with a :class:`~stepopt.config.ConfigError` naming the nearest known one.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from pathlib import Path
from typing import Any

from stepopt.config import from_dict, from_toml
from stepopt.control.errors import ControlError


@dataclass(frozen=True)
class SolverConfig:
    """Numerics of :class:`~stepopt.control.stack.StackOfTasks`.

    Attributes:
        damping: Constant damping ``λ₀`` of every pseudo-inverse [same unit as
            the singular values of ``J``: m/rad or rad/rad].
        singular_damping: Extra damping ``λ_s`` reached at a zero singular value.
        singular_threshold: ``ε``: singular values below it are damped by up to
            ``λ_s`` (0 disables the adaptive part).
        rank_tolerance: Singular values at most this are treated as zero: their
            directions are neither used by the level nor removed from the null space.
        limits: Enforce joint position and velocity limits (highest priority).
        velocity_scale: Fraction of the URDF velocity limits allowed, in (0, 1].
        position_gain: Fraction ``γ`` of the distance to a position limit that
            may be covered in one control period, in (0, 1]:
            ``γ (q_min - q) / dt <= q̇ <= γ (q_max - q) / dt``.
        position_margin: The position limits are shrunk by this [rad or m].
        max_saturations: Joints that may be saturated per level before the
            level's update is scaled down instead.
    """

    damping: float = 1e-4
    singular_damping: float = 0.05
    singular_threshold: float = 0.05
    rank_tolerance: float = 1e-9
    limits: bool = True
    velocity_scale: float = 1.0
    position_gain: float = 0.5
    position_margin: float = 1e-4
    max_saturations: int = 6

    def __post_init__(self) -> None:
        _finite(self)
        for name in ("damping", "singular_damping", "singular_threshold", "rank_tolerance", "position_margin"):
            if getattr(self, name) < 0.0:
                raise ControlError(f"solver.{name}: {getattr(self, name)} must be >= 0")
        for name in ("velocity_scale", "position_gain"):
            if not 0.0 < getattr(self, name) <= 1.0:
                raise ControlError(f"solver.{name}: {getattr(self, name)} must be in (0, 1]")
        if self.max_saturations < 0:
            raise ControlError(f"solver.max_saturations: {self.max_saturations} must be >= 0")


@dataclass(frozen=True)
class WalkingGains:
    """Task gains ``K`` [1/s] of the walking stack: ``ė* = ṡ* - K e``.

    ``K dt`` must not exceed 1 (1 is dead-beat: the error is removed in one
    control period); the defaults keep it at 0.5 for the tasks that follow
    the pattern generator.
    """

    support_foot: float = 100.0
    swing_foot: float = 100.0
    com: float = 100.0
    waist: float = 100.0
    gripper: float = 20.0
    gaze: float = 10.0
    posture: float = 2.0

    def __post_init__(self) -> None:
        _finite(self)
        for f in fields(self):
            if getattr(self, f.name) < 0.0:
                raise ControlError(f"gains.{f.name}: {getattr(self, f.name)} must be >= 0 [1/s]")


@dataclass(frozen=True)
class WalkingControllerConfig:
    """Parameters of :class:`~stepopt.control.walking_controller.WalkingController`.

    Attributes:
        dt: Control period [s] (kinematic integration step).
        gains: Task gains.
        solver: Stack numerics.
        com_axes: ``"xyz"`` tracks the CoM height too, ``"xy"`` only its ground projection.
        gripper_orientation: The gripper task also tracks the target orientation.
        gaze_camera: ``"left"`` or ``"right"`` head camera for the gaze task.
        gaze_joints: The joints the gaze task moves (the neck; empty: all joints).
    """

    dt: float = 0.005
    gains: WalkingGains = field(default_factory=WalkingGains)
    solver: SolverConfig = field(default_factory=SolverConfig)
    com_axes: str = "xyz"
    gripper_orientation: bool = True
    gaze_camera: str = "left"
    gaze_joints: tuple[str, ...] = ("neck_yaw", "neck_pitch")

    def __post_init__(self) -> None:
        if not (math.isfinite(self.dt) and self.dt > 0.0):
            raise ControlError(f"controller.dt: {self.dt} must be > 0 [s]")
        if self.com_axes not in ("xyz", "xy"):
            raise ControlError(f"controller.com_axes: {self.com_axes!r} must be 'xyz' or 'xy'")
        if self.gaze_camera not in ("left", "right"):
            raise ControlError(f"controller.gaze_camera: {self.gaze_camera!r} must be 'left' or 'right'")
        for f in fields(self.gains):
            if getattr(self.gains, f.name) * self.dt > 1.0 + 1e-12:
                raise ControlError(
                    f"gains.{f.name} = {getattr(self.gains, f.name)} /s exceeds 1/dt = {1 / self.dt:g} /s; "
                    "lower it (K dt <= 1) or the error overshoots every cycle"
                )

    @classmethod
    def from_mapping(cls, raw: Mapping[str, Any]) -> WalkingControllerConfig:
        """Build from ``{"dt", "com_axes", ..., "gains": {...}, "solver": {...}}``.

        Raises:
            ConfigError: an unknown key (named, with a suggestion).
            ControlError: a value the controller refuses.
        """
        return from_dict(cls, raw, "controller")

    @classmethod
    def from_toml(cls, path: str | Path, table: str = "controller") -> WalkingControllerConfig:
        """Load from ``[table]`` of a TOML file (the whole file if the table is absent)."""
        return from_toml(cls, path, table)


def _finite(obj: object) -> None:
    for f in fields(obj):  # type: ignore[arg-type]
        v = getattr(obj, f.name)
        if isinstance(v, float) and not math.isfinite(v):
            raise ControlError(f"{type(obj).__name__}.{f.name}: {v!r} is not finite")
