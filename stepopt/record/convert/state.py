"""The walking robot's state at one control cycle, and the steps it has landed (own schemas)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from typing import TYPE_CHECKING, Any

import numpy as np
from numpy.typing import ArrayLike

from stepopt.footsteps.step import Footstep, Side
from stepopt.record import foxglove as fx

if TYPE_CHECKING:
    from stepopt.loop.observation import Observation, SoleState
    from stepopt.walking.generator import WalkingSample


@dataclass(frozen=True)
class Sole:
    """A measured sole: pose ``(x, y, z)`` [m], heading ``theta`` [rad], contact, normal force [N]."""

    x: float
    y: float
    z: float
    theta: float
    in_contact: bool
    normal_force: float

    @classmethod
    def from_state(cls, s: SoleState) -> Sole:
        """From the plant's :class:`~stepopt.sim.measurement.SoleState`."""
        pose = s.pose
        x, y, z = pose.translation.tolist()
        R = pose.rotation
        return cls(x, y, z, math.atan2(R[1, 0], R[0, 0]), bool(s.in_contact), float(s.normal_force))

    def to_json(self) -> dict[str, Any]:
        return {
            "x": self.x,
            "y": self.y,
            "z": self.z,
            "theta": self.theta,
            "in_contact": self.in_contact,
            "normal_force": self.normal_force,
        }


def _finite(v: np.ndarray) -> bool:
    """Every entry finite (a NaN or an infinity makes the sum non-finite; 5x cheaper than ``np.all(np.isfinite)``)."""
    return math.isfinite(float(v.sum()))


def _vec(a: ArrayLike, n: int, name: str) -> np.ndarray:
    v = np.asarray(a, dtype=float).reshape(-1)
    if v.shape != (n,) or not _finite(v):
        raise ValueError(f"{name}: expected {n} finite numbers, got {v.shape[0]}: {v}")
    return v


def robot_state_message(
    t_ns: int,
    t: float,
    q: ArrayLike,
    joint_names: Sequence[str],
    com: ArrayLike,
    com_planned: ArrayLike,
    zmp: ArrayLike | None,
    zmp_planned: ArrayLike,
    left: Sole,
    right: Sole,
    support: ArrayLike,
    zmp_in_support: bool,
) -> dict[str, Any]:
    """One ``stepopt.RobotState`` (topic ``/stepopt/robot/state``).

    Args:
        t_ns: Time stamp [ns] (recorder clock); ``t``: time of the walk [s].
        q: Pinocchio configuration (7 + n,): base xyz [m], quaternion xyzw, joints [rad].
        joint_names: The n actuated joints, in ``q[7:]`` order.
        com, com_planned: Measured and planned CoM (3,) [m].
        zmp: Measured ZMP (2,) [m], ``None`` when nothing touches the robot.
        zmp_planned: The pattern generator's reference ZMP (2,) [m].
        left, right: Measured soles.
        support: Support polygon (k, 2) [m], counter-clockwise.
        zmp_in_support: Measured ZMP inside it (with the sensor margin).

    The ZMP error is ``‖zmp - zmp_planned‖`` [m] (0 without a measured ZMP).
    """
    qv = np.asarray(q, dtype=float).reshape(-1)
    if qv.shape[0] != 7 + len(joint_names) or not _finite(qv):
        raise ValueError(f"q: expected 7 + {len(joint_names)} finite numbers (base, joints), got {qv.shape[0]}")
    cx, cy, cz = _vec(com, 3, "com").tolist()  # Python floats at once: cheaper than float() of numpy scalars
    px, py, pz = _vec(com_planned, 3, "com_planned").tolist()
    rx, ry = _vec(zmp_planned, 2, "zmp_planned").tolist()
    z = None if zmp is None else _vec(zmp, 2, "zmp").tolist()
    x, y, zb, qx, qy, qz, qw = qv[:7].tolist()
    poly = np.asarray(support, dtype=float).reshape(-1, 2).tolist()
    return {
        "timestamp": fx.stamp(t_ns),
        "t": float(t),
        "base": {"position": {"x": x, "y": y, "z": zb}, "orientation": {"x": qx, "y": qy, "z": qz, "w": qw}},
        "joint_names": list(joint_names),
        "joint_positions": qv[7:].tolist(),
        "com": {"x": cx, "y": cy, "z": cz},
        "com_planned": {"x": px, "y": py, "z": pz},
        "zmp": {"x": z[0], "y": z[1]} if z is not None else {"x": 0.0, "y": 0.0},
        "zmp_planned": {"x": rx, "y": ry},
        "zmp_valid": z is not None,
        "zmp_error": math.hypot(z[0] - rx, z[1] - ry) if z is not None else 0.0,
        "zmp_in_support": bool(zmp_in_support),
        "support": [{"x": a, "y": b} for a, b in poly],
        "soles": {"left": left.to_json(), "right": right.to_json()},
    }


def robot_state_from_measurement(
    t_ns: int, m: Observation, joint_names: Sequence[str], sample: WalkingSample
) -> dict[str, Any]:
    """:func:`robot_state_message` from the plant's measurement and the pattern generator's sample."""
    return robot_state_message(
        t_ns,
        m.t,
        m.q,
        joint_names,
        m.com,
        sample.com,
        m.zmp,
        sample.zmp_ref,
        Sole.from_state(m.left),
        Sole.from_state(m.right),
        m.support,
        m.zmp_in_support,
    )


def executed_step_message(
    t_ns: int, t: float, index: int, planned: Footstep, measured: Sequence[float]
) -> dict[str, Any]:
    """One ``stepopt.ExecutedStep`` (topic ``/stepopt/robot/steps``): step ``index`` landed at ``t`` [s].

    ``planned`` is the committed footprint; ``measured`` the settled sole ``(x, y, θ)`` [m, rad].
    """
    if index < 0:
        raise ValueError(f"index = {index}: step indices start at 0")
    x, y, th = (float(v) for v in measured)
    side: Side = planned.side
    return {
        "timestamp": fx.stamp(t_ns),
        "t": float(t),
        "index": int(index),
        "side": side,
        "planned": {"x": float(planned.x), "y": float(planned.y), "theta": float(planned.theta)},
        "measured": {"x": x, "y": y, "theta": th},
    }
