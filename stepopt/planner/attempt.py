"""Solve and verify: one solve of a formulation, checked on the exact geometry (the third stage).

:func:`initial_point` is the formulation's poses as a point of the NLP (parked steps repeat
the final stance); :func:`solve_and_verify` runs the solver, reads the footsteps of the
active steps, runs every term's exact check and measures the goal error. An
:class:`Attempt` that is not :attr:`~Attempt.verified` never leaves the planner.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from stepopt.footsteps.chain import relative_parameters
from stepopt.footsteps.step import Footstep
from stepopt.geometry.se2 import midpose, wrap_angle
from stepopt.nlp.formulation import Formulation
from stepopt.nlp.problem import Packed
from stepopt.nlp.solver import Solver, SolveResult
from stepopt.nlp.term import Term


def initial_point(f: Formulation) -> NDArray[np.float64]:
    """``x = (q, p)`` (6N) of the formulation's poses (:meth:`Formulation.parked_poses`: the seed, the
    committed steps, the pins, the parked steps repeating the final stance), ``q`` their links."""
    P = f.parked_poses()
    return np.concatenate([relative_parameters(f.support, P), P.reshape(-1)])


def goal_error(
    steps: Sequence[Footstep],
    support_left: NDArray[np.float64],
    support_right: NDArray[np.float64],
    goal: NDArray[np.float64],
) -> tuple[float, float]:
    """Distance [m] and heading error [rad] of the final stance (midpose of the last two soles) to ``goal``."""
    feet = [support_left, support_right] + [s.pose for s in steps]
    m = midpose(feet[-1], feet[-2])
    return float(np.linalg.norm(m[:2] - goal[:2])), abs(wrap_angle(float(m[2] - goal[2])))


@dataclass
class Attempt:
    """One solve and its exact check.

    Attributes:
        formulation: What was solved.
        result: The solver's run.
        steps: Footsteps of the active steps.
        violations: Every term's exact violations (empty: verified).
        goal_error_xy, goal_error_theta: Final stance to the goal [m, rad].
    """

    formulation: Formulation
    result: SolveResult
    steps: list[Footstep]
    violations: list[str] = field(default_factory=list)
    goal_error_xy: float = math.inf
    goal_error_theta: float = math.inf

    @property
    def verified(self) -> bool:
        """Solved (constraints met to tolerance) and no exact violation."""
        return self.result.success and not self.violations

    def reached(self, tol_xy: float, tol_theta: float, slack: float = 1.0) -> bool:
        """Verified and within ``slack`` × the goal tolerances [m, rad]."""
        return self.verified and self.goal_error_xy <= slack * tol_xy and self.goal_error_theta <= slack * tol_theta

    @property
    def why(self) -> str:
        """Why it is refused: the solver status, else the first violation."""
        if not self.result.success:
            return f"solver {self.result.status}"
        return self.violations[0] if self.violations else "verified"


def solve_and_verify(
    solver: Solver,
    terms: Sequence[Term],
    f: Formulation,
    packed: Packed,
    x0: NDArray[np.float64],
    lam_x: NDArray[np.float64] | None = None,
    lam_g: NDArray[np.float64] | None = None,
    deadline: float | None = None,
) -> Attempt:
    """Solve ``f`` from ``x0`` (warm with the multipliers when given) and check the result exactly."""
    res = solver.solve(packed, x0, lam_x, lam_g, deadline)
    steps = f.footsteps(res.x)
    att = Attempt(f, res, steps)
    if not res.success:
        return att
    for t in terms:
        att.violations += t.verify(f, steps)
    scene = f.scene
    att.goal_error_xy, att.goal_error_theta = goal_error(steps, scene.left, scene.right, f.goal)
    return att
