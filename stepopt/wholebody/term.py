"""The seam of the whole-body NLP's body part: a :class:`BodyTerm` is one constraint or cost on the final posture.

The whole-body NLP is the footstep NLP (:mod:`stepopt.nlp.term`: chain, reach, feet and obstacle
separation, step regularisation) plus the robot standing on its final stance. The final stance
is the last two footprints of the ``n`` active steps, ``A = p_{n-2}`` (the start support when
``n = 1``) and ``B = p_{n-1}``; the body is placed by sole ``A`` lying flat on its footprint,

    oM_A = (x_A, y_A, 0, Rz(θ_A)),      oM_f(q_j) = oM_A · AM_f(q_j),

so every body point is a function of the joint angles ``q_j`` [rad] in the frame of ``A``
(:mod:`stepopt.wholebody.body`) composed with a planar transform. A body term sees, for the one
final stance (:class:`BodySymbols`):

- ``stance``: the pose ``(x_A, y_A, θ_A)`` [m, rad] of footprint ``A`` (world);
- ``link``: ``q_{n-1} = (dx, dy, dθ)``, the pose of footprint ``B`` in the frame of ``A``
  (the chain's last link: ``B = A ⊕ q_{n-1}``);
- the body variables ``z``: the joint angles ``q_j`` (always) and the auxiliary variables the
  terms declare (:meth:`BodyTerm.variables`, e.g. the CoM segment parameter ``λ``);
- the robot's quantities in the frame of ``A`` (:class:`~stepopt.wholebody.body.SoleFrame`):
  sole ``B``'s placement, both grippers, the CoM and the body spheres' centres [m];
- its parameter blocks (:meth:`BodyTerm.parameters`, values per solve from :meth:`BodyTerm.values`).

Like a footstep term, a body term declares its rows (``lb ≤ g ≤ ub``, bounds per solve from
:meth:`BodyTerm.row_bounds`, ``∓inf`` parks a row) and/or weighted residuals (a least-squares
cost ``‖r‖²``), the bounds it puts on ``z`` (:meth:`BodyTerm.variable_bounds`), its part of
the solver-cache key (:meth:`BodyTerm.key`), its *level* in the strict cascade (1 hard, 2
inequalities, 3 the hand, 4 the posture: :mod:`stepopt.wholebody.cascade`), and its exact check
(:meth:`BodyTerm.verify`) on the posture as Pinocchio places it (not the NLP's expressions).
"""

from __future__ import annotations

from collections.abc import Hashable, Mapping
from dataclasses import dataclass, field

import casadi as ca
import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.step import Side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Box
from stepopt.geometry.se2 import transform_point
from stepopt.wholebody.body import SoleFrame
from stepopt.wholebody.config import BodyCapacity


class BodySymbols:
    """The symbols of the final stance (see the module docstring).

    Attributes:
        cap: The body capacity being built.
        stance: Pose ``(x_A, y_A, θ_A)`` of footprint ``A`` [m, rad].
        link: ``q_{n-1} = (dx, dy, dθ)``: footprint ``B`` in the frame of ``A``.
        qj: Joint angles [rad].
        frame: The robot's quantities in the frame of sole ``A`` (functions of ``qj``).
    """

    def __init__(
        self,
        cap: BodyCapacity,
        stance: ca.SX,
        link: ca.SX,
        qj: ca.SX,
        frame: SoleFrame,
        variables: Mapping[str, ca.SX],
        params: Mapping[str, ca.SX],
    ) -> None:
        self.cap = cap
        self.stance = stance
        self.link = link
        self.qj = qj
        self.frame = frame
        self._vars = dict(variables)
        self._params = dict(params)

    def var(self, name: str) -> ca.SX:
        """A body variable block (``"qj"`` or one a term declared)."""
        try:
            return self._vars[name]
        except KeyError:
            raise KeyError(f"no body variable {name!r}; declare it in BodyTerm.variables") from None

    def param(self, name: str) -> ca.SX:
        """A parameter block."""
        try:
            return self._params[name]
        except KeyError:
            raise KeyError(f"no body parameter block {name!r}; declare it in BodyTerm.parameters") from None

    def world(self, point: ca.SX) -> ca.SX:
        """World point of ``point`` (3) given in the frame of sole ``A``: ``oM_A · point`` [m]."""
        return transform_point(self.stance, point)


@dataclass(frozen=True)
class BodyFormulation:
    """One solve's numbers for the body terms.

    Attributes:
        cap: Body capacity.
        reference: Foot of footprint ``A`` (the sole the body is placed by).
        hand: The grasping hand.
        target: Hand target [m] (world).
        boxes: Box obstacles kept away from the body, in their slots (at most ``cap.boxes``).
        foot: Sole rectangle.
        frozen: Joint angles the posture is held at [rad] (``None``: free).
        slices: Where each body variable block lies in ``z``.
    """

    cap: BodyCapacity
    reference: Side
    hand: Side
    target: NDArray[np.float64]
    boxes: tuple[Box, ...]
    foot: FootSize
    frozen: NDArray[np.float64] | None = None
    slices: Mapping[str, slice] = field(default_factory=dict)


@dataclass(frozen=True)
class PostureCheck:
    """The final posture as Pinocchio places it (world frame), for the exact checks.

    Attributes:
        q: Pinocchio configuration (base from sole ``A`` on its footprint).
        q_joints: Its joint angles [rad].
        stance: Footprint poses ``A`` and ``B`` ``(x, y, θ)`` [m, rad].
        sole_b: Placement of sole ``B``: translation (3) [m] and rotation (3×3).
        grippers: Gripper positions ``{"left", "right"}`` [m].
        com: Centre of mass [m].
        centres: Body sphere centres by name [m].
        target: The hand target [m]; ``hand``: the grasping hand.
        boxes: Every box obstacle of the scene.
        foot: Sole rectangle.
        metrics: What the terms' checks measured (``hand_error``, ``com_margin``, ``min_box_distance``,
            ``min_self_distance`` [m]), for the plan's report.
    """

    q: NDArray[np.float64]
    q_joints: NDArray[np.float64]
    stance: tuple[NDArray[np.float64], NDArray[np.float64]]
    sole_b: tuple[NDArray[np.float64], NDArray[np.float64]]
    grippers: Mapping[str, NDArray[np.float64]]
    com: NDArray[np.float64]
    centres: Mapping[str, NDArray[np.float64]]
    target: NDArray[np.float64]
    hand: Side
    boxes: tuple[Box, ...]
    foot: FootSize
    metrics: dict[str, float] = field(default_factory=dict)

    @property
    def hand_position(self) -> NDArray[np.float64]:
        """The grasping gripper's position [m]."""
        return self.grippers[self.hand]


class BodyTerm:
    """One constraint or cost of the final posture (see the module docstring); override what you use.

    Attributes:
        name: Prefix of its parameter and variable blocks.
        level: Its level in the strict cascade (1: hard, 2: inequalities, 3: the hand, 4: posture).
    """

    name: str = "body"
    level: int = 1

    def key(self) -> tuple[Hashable, ...]:
        """What fixes this term's expressions (joins the solver-cache key): its class and constants."""
        return (type(self).__module__, type(self).__qualname__, self.level)

    def variables(self, cap: BodyCapacity) -> Mapping[str, int]:
        """Auxiliary body variables it adds to ``z``, ``name -> size``."""
        return {}

    def parameters(self, cap: BodyCapacity) -> Mapping[str, int]:
        """Parameter blocks, ``name -> size`` (names prefixed by the term's name)."""
        return {}

    def n_rows(self, cap: BodyCapacity) -> int:
        """Constraint rows (0 for a pure cost)."""
        return 0

    def rows(self, b: BodySymbols) -> ca.SX | None:
        """Its constraint rows (``n_rows`` × 1), or ``None``."""
        return None

    def n_residuals(self, cap: BodyCapacity) -> int:
        """Residuals (0 when there is no cost)."""
        return 0

    def residuals(self, b: BodySymbols) -> ca.SX | None:
        """Weighted residuals ``r`` of its least-squares cost ``‖r‖²`` (``√w`` in the residual), or ``None``."""
        return None

    def values(self, f: BodyFormulation) -> Mapping[str, NDArray[np.float64]]:
        """The value of each parameter block for the solve ``f``."""
        return {}

    def row_bounds(self, f: BodyFormulation) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """``(lb, ub)`` of its rows for the solve ``f`` (``∓inf`` parks a row)."""
        m = self.n_rows(f.cap)
        return np.full(m, -np.inf), np.full(m, np.inf)

    def variable_bounds(self, f: BodyFormulation, lbz: NDArray[np.float64], ubz: NDArray[np.float64]) -> None:
        """Tighten the bounds of the body variables ``z`` for the solve ``f`` in place."""

    def initial(self, f: BodyFormulation, z: NDArray[np.float64]) -> None:
        """Set a cold start's value of its own variables in ``z`` in place."""

    def verify(self, check: PostureCheck) -> list[str]:
        """Violations of this term by the posture ``check`` (empty: it holds)."""
        return []

    def __repr__(self) -> str:
        return f"{type(self).__name__}()"
