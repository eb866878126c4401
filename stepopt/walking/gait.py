"""Gait parameters: timing, swing arcs, cart-table constants and preview weights.

A walk is timed as follows (``T = step_period``, ``T_ds = double_support_fraction * T``,
``T_ss = T - T_ds``)::

    t = 0              initial double support (``initial_double_support``): ZMP goes
                       from the start-stance midpoint to the first support sole
    t_i = T_init + i T lift-off of step i; single support for T_ss (swing foot in the air)
    t_i + T_ss         touch-down of step i; double support for T_ds, ZMP moves to the
                       next support sole (step i's footprint)
    t_n-1 + T_ss       touch-down of the last step; ZMP moves to the final stance
                       midpoint over ``final_double_support``, then stays there.

Steps that cross an obstacle (their :class:`SwingArc` has a clearance hold) are
slower: their single support lasts ``crossing_single_support`` and the double
supports just before and just after them last ``crossing_double_support``. The
swing foot's horizontal acceleration, and with it the moment the swing leg's
inertia puts on the stance foot (the ZMP offset the cart-table model ignores),
scales with ``1 / T_ss²``: a 0.47 m stride over a bar in the ordinary 0.64 s
moves the multibody ZMP ~15 cm, past the toe of the stance sole.
During their single support the ZMP reference rolls from the support-sole centre
to ``crossing_zmp_front`` ahead of it (along the swing direction): the CoM is
further forward at touch-down (the leading leg less stretched) than with the ZMP
held at the centre; and the CoM is lowered by
``crossing_com_lowering`` around them (:mod:`stepopt.walking.com_height`), so
neither knee straightens on a long stride.
"""

from __future__ import annotations

import math
from collections.abc import Mapping
from dataclasses import dataclass, fields
from pathlib import Path
from typing import Any

from stepopt.config import from_dict, from_toml
from stepopt.walking.errors import WalkingError


@dataclass(frozen=True)
class SwingArc:
    """Shape of one swing-foot arc.

    The sole rises smoothly to ``height`` during the first ``rise_fraction`` of the
    single support, may hold it, and comes down during the last ``rise_fraction``.
    It moves horizontally (and turns) only while it is at least ``clearance`` above
    the ground, so an obstacle lower than ``clearance`` lying strictly between the
    two footprints is never touched by the sole. ``clearance = 0`` gives an ordinary
    step (horizontal motion over the whole swing).

    Attributes:
        height: Peak sole height [m], > 0.
        clearance: Sole height [m] held during the horizontal motion, 0 <= clearance < height.
        rise_fraction: Fraction of the single support spent rising (and descending), in (0, 0.5].
    """

    height: float
    clearance: float = 0.0
    rise_fraction: float = 0.3

    def __post_init__(self) -> None:
        if not (math.isfinite(self.height) and self.height > 0.0):
            raise WalkingError(f"swing arc: height {self.height} m must be > 0")
        if not (0.0 <= self.clearance < self.height):
            raise WalkingError(
                f"swing arc: clearance {self.clearance} m must be in [0, height={self.height} m); "
                "raise the step height or lower the clearance"
            )
        if not (0.0 < self.rise_fraction <= 0.5):
            raise WalkingError(f"swing arc: rise_fraction {self.rise_fraction} must be in (0, 0.5]")


@dataclass(frozen=True)
class GaitParams:
    """Parameters of the pattern generator (HRP-2 class defaults).

    Attributes:
        step_period: Duration of one step, single + double support [s].
        double_support_fraction: Fraction of ``step_period`` in double support, in (0, 1).
        initial_double_support: Double support before the first lift-off [s].
        final_double_support: Double support after the last touch-down, during which
            the ZMP moves to the final stance midpoint [s].
        step_height: Peak swing-sole height of an ordinary step [m].
        com_height: Constant CoM height ``z_c`` of the cart-table model [m].
        gravity: ``g`` [m/s^2].
        preview_horizon: Preview time ``N dt`` of the ZMP preview controller [s].
        dt: Control period [s].
        q_zmp: Weight ``Q_e`` on the ZMP tracking error [1/m^2].
        r_jerk: Weight ``R`` on the CoM jerk input [s^6/m^2].
        crossing_single_support: Single-support duration of a step whose arc has a
            clearance hold (it crosses an obstacle) [s].
        crossing_double_support: Double support just before and just after such a step [s].
        crossing_zmp_front: ZMP reference ahead of the support-sole centre at the touch-down
            of such a step, along its swing direction [m], >= 0 (keep it inside the sole).
        crossing_com_lowering: CoM height reduction [m] from the lift-off of the first to
            the touch-down of the last of consecutive crossing steps, in [0, com_height).
        replan_height_hold: After a replan changes the CoM height under way, it reaches
            the new profile over at least this time [s].
    """

    step_period: float = 0.8
    double_support_fraction: float = 0.2
    initial_double_support: float = 1.0
    final_double_support: float = 1.0
    step_height: float = 0.05
    com_height: float = 0.81
    gravity: float = 9.81
    preview_horizon: float = 1.6
    dt: float = 0.005
    q_zmp: float = 1.0
    r_jerk: float = 1e-6
    crossing_single_support: float = 1.2
    crossing_double_support: float = 0.4
    crossing_zmp_front: float = 0.05
    crossing_com_lowering: float = 0.03
    replan_height_hold: float = 0.5

    def __post_init__(self) -> None:
        for f in fields(self):
            v = getattr(self, f.name)
            if not (isinstance(v, (int, float)) and math.isfinite(v)):
                raise WalkingError(f"gait.{f.name}: {v!r} is not a finite number")
        positive = (
            "step_period",
            "initial_double_support",
            "final_double_support",
            "step_height",
            "com_height",
            "gravity",
            "preview_horizon",
            "dt",
            "q_zmp",
            "r_jerk",
            "crossing_single_support",
            "crossing_double_support",
        )
        for name in positive:
            if getattr(self, name) <= 0.0:
                raise WalkingError(f"gait.{name}: {getattr(self, name)} must be > 0")
        if not (0.0 <= self.crossing_com_lowering < self.com_height):
            raise WalkingError(
                f"gait.crossing_com_lowering: {self.crossing_com_lowering} must be in "
                f"[0, com_height={self.com_height}) [m]"
            )
        for name in ("crossing_zmp_front", "replan_height_hold"):
            if getattr(self, name) < 0.0:
                raise WalkingError(f"gait.{name}: {getattr(self, name)} must be >= 0 [m]")
        if not (0.0 < self.double_support_fraction < 1.0):
            raise WalkingError(f"gait.double_support_fraction: {self.double_support_fraction} must be in (0, 1)")
        if self.preview_horizon < 2 * self.dt:
            raise WalkingError(f"gait.preview_horizon: {self.preview_horizon} s is shorter than two dt")
        if self.single_support < 2 * self.dt or self.double_support < self.dt:
            raise WalkingError(
                "gait: single and double support must each last at least a few dt; lengthen step_period or shorten dt"
            )
        if self.crossing_single_support < 2 * self.dt or self.crossing_double_support < self.dt:
            raise WalkingError(
                "gait: crossing_single_support must last at least two dt and crossing_double_support at least one dt"
            )

    @property
    def double_support(self) -> float:
        """Double-support duration between two steps ``T_ds`` [s]."""
        return self.double_support_fraction * self.step_period

    @property
    def single_support(self) -> float:
        """Single-support (swing) duration ``T_ss = T - T_ds`` [s]."""
        return self.step_period - self.double_support

    @staticmethod
    def is_crossing(arc: SwingArc | None) -> bool:
        """True for the arc of a step over an obstacle: it holds a clearance while moving."""
        return arc is not None and arc.clearance > 0.0

    def single_support_of(self, crossing: bool) -> float:
        """Single-support duration [s] of a crossing step or of an ordinary one."""
        return self.crossing_single_support if crossing else self.single_support

    def double_support_of(self, before: bool, after: bool) -> float:
        """Double support [s] between the touch-down of a step and the lift-off of the next one,
        given whether each crosses an obstacle: longer if either does."""
        return self.crossing_double_support if (before or after) else self.double_support

    @property
    def preview_steps(self) -> int:
        """Number of preview samples ``N = round(preview_horizon / dt)``."""
        return int(round(self.preview_horizon / self.dt))

    @property
    def default_arc(self) -> SwingArc:
        """Arc of an ordinary step: a single bump of ``step_height``, no clearance hold."""
        return SwingArc(height=self.step_height, clearance=0.0, rise_fraction=0.5)

    @classmethod
    def from_dict(cls, d: Mapping[str, Any]) -> GaitParams:
        """Build from a mapping of field names (e.g. a TOML ``[gait]`` table).

        Raises:
            ConfigError: an unknown key (named, with a suggestion).
            WalkingError: a value the gait cannot walk.
        """
        return from_dict(cls, d, "gait")

    @classmethod
    def from_toml(cls, path: str | Path, table: str = "gait") -> GaitParams:
        """Load from ``[table]`` of a TOML file (the whole file if the table is absent)."""
        return from_toml(cls, path, table)
