"""Foothold correction: land the swing foot on the planned footprint although the stance foot slipped.

The stack of tasks integrates its own kinematics: in its model the stance sole is
where the pattern generator put it. When the real stance sole slips (a few
millimetres and milliradians per step, more on a long stride), the whole robot is
offset from the model by a planar transform ``E`` (model = ``E ∘`` world) and the
swing foot lands at ``E⁻¹ ∘`` the planned footprint; the offsets of successive
stance feet add up (4 cm after 23 steps in ``sim_bar_moved``).

Every control cycle, from the sole poses measured in the simulation:

- single support: the stance sole's model pose is its commanded target
  ``M = E_s ∘ P_s`` (``E_s`` the offset it was placed with, ``P_s`` its planned pose);
  with its measured pose ``r``, ``Ê = M ∘ r⁻¹`` and ``E ← E + (dt/τ)(Ê - E)``;
- each sole is commanded at ``E_f ∘ P_f``; a standing sole keeps its ``E_f``
  (a foot on the ground is never moved), a swinging sole's ``E_f`` follows ``E``
  (``E_f ← E_f + (dt/τ_swing)(E - E_f)``), so it lands where it was planned;
- the CoM is commanded at ``E ∘ c`` (its velocity rotated by ``E``), so the real CoM
  follows the world-frame reference the stabilizer asked for.

All transforms are in SE(2), as ``(x, y, θ)`` [m, m, rad]; ``E`` is held when it
would move the stance sole by more than ``max_offset`` or turn it by more than
``max_yaw`` (beyond that something else than slip is wrong).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace

import numpy as np

from stepopt.footsteps.step import Side
from stepopt.geometry.se2 import compose, inverse
from stepopt.walking.errors import WalkingError
from stepopt.walking.generator import WalkingSample
from stepopt.walking.schedule import SupportPhase
from stepopt.walking.swing import FootState


@dataclass(frozen=True)
class FootholdParams:
    """Parameters of :class:`FootholdCorrection`.

    Attributes:
        enabled: Apply the correction (``False`` passes the samples through).
        filter: Time constant ``τ`` of the low-pass filter on the estimated offset [s].
        swing_filter: Time constant ``τ_swing`` with which a swinging sole adopts it [s].
        max_offset: Largest correction of the stance sole position ``|E ∘ r - r|`` [m].
        max_yaw: Largest heading correction ``|θ_E|`` [rad]. Beyond either bound the
            offset is held (something else than slip is wrong: a fall, a foot off the ground).
    """

    enabled: bool = True
    filter: float = 0.05
    swing_filter: float = 0.1
    max_offset: float = 0.1
    max_yaw: float = 0.2

    def __post_init__(self) -> None:
        for name in ("filter", "swing_filter", "max_offset", "max_yaw"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0.0):
                raise WalkingError(f"foothold.{name}: {v} must be a finite number > 0")


def _rotate(theta: float, v: np.ndarray) -> np.ndarray:
    c, s = math.cos(theta), math.sin(theta)
    out = np.array(v, dtype=float)
    out[0], out[1] = c * v[0] - s * v[1], s * v[0] + c * v[1]
    return out


def _apply_foot(E: np.ndarray, f: FootState) -> FootState:
    xy = compose(E, np.array([f.position[0], f.position[1], f.yaw]))
    return FootState(
        np.array([xy[0], xy[1], f.position[2]]), float(xy[2]), _rotate(float(E[2]), f.velocity), f.yaw_rate
    )


class FootholdCorrection:
    """Offset between the controller's model world and the measured world (see the module docstring).

    Example (every control cycle, after the stabilizer)::

        fh = FootholdCorrection(FootholdParams(), dt=0.005)
        command = fh.correct(stabilized_sample, m.left.xy_yaw, m.right.xy_yaw)
        q = controller.step(command)
    """

    def __init__(self, params: FootholdParams = FootholdParams(), dt: float = 0.005) -> None:
        if not (math.isfinite(dt) and dt > 0.0):
            raise WalkingError(f"foothold: dt {dt} s must be > 0")
        self.params = params
        self.dt = dt
        self.offset = np.zeros(3)
        """Current ``E`` ``(x, y, θ)`` [m, m, rad]."""
        self.foot_offsets = {"left": np.zeros(3), "right": np.zeros(3)}
        """``E_f`` each sole is commanded with."""

    def correct(self, sample: WalkingSample, left: np.ndarray, right: np.ndarray) -> WalkingSample:
        """``sample`` expressed in the controller's model world.

        Args:
            sample: Pattern-generator (or stabilized) sample, world frame.
            left: Measured left sole ``(x, y, yaw)`` [m, rad].
            right: Measured right sole ``(x, y, yaw)`` [m, rad].
        """
        P = self.params
        if not P.enabled:
            return sample
        phase = getattr(sample.phase, "value", sample.phase)
        measured = {"left": np.asarray(left, float), "right": np.asarray(right, float)}
        if phase in (SupportPhase.LEFT.value, SupportPhase.RIGHT.value):
            stance: Side = "left" if phase == SupportPhase.LEFT.value else "right"
            swing = "right" if stance == "left" else "left"
            f = sample.foot(stance)
            model = compose(self.foot_offsets[stance], np.array([f.position[0], f.position[1], f.yaw]))
            r = measured[stance]
            est = compose(model, inverse(r))
            est[2] = self.offset[2] + math.remainder(est[2] - self.offset[2], 2.0 * math.pi)
            new = self.offset + (self.dt / (P.filter + self.dt)) * (est - self.offset)
            shift = float(np.linalg.norm(compose(new, r)[:2] - r[:2]))
            if shift <= P.max_offset and abs(new[2]) <= P.max_yaw:
                self.offset = new
            Ef = self.foot_offsets[swing]
            Ef += (self.dt / (P.swing_filter + self.dt)) * (self.offset - Ef)
        E = self.offset
        c = compose(E, np.array([sample.com[0], sample.com[1], 0.0]))
        com = np.array(sample.com, dtype=float)
        com[:2] = c[:2]
        return replace(
            sample,
            com=com,
            com_vel=_rotate(float(E[2]), sample.com_vel),
            com_acc=_rotate(float(E[2]), sample.com_acc),
            left=_apply_foot(self.foot_offsets["left"], sample.left),
            right=_apply_foot(self.foot_offsets["right"], sample.right),
        )
