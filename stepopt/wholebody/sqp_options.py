"""Options of the whole body's real-time SQP (:mod:`stepopt.wholebody.sqp`)."""

from __future__ import annotations

from dataclasses import dataclass

from stepopt.nlp.gnsqp_options import SqpOptions


@dataclass(frozen=True)
class WholeBodySqpOptions(SqpOptions):
    """:class:`~stepopt.nlp.gnsqp_options.SqpOptions` of the whole body's SQP, with its defaults.

    ``tol_viol`` is the planner's acceptance (:data:`~stepopt.nlp.solver.FEASIBILITY`, 1e-6 m): every plan is
    verified exactly anyway, and polishing the rows from 1e-6 to 1e-13 was the last Newton step of one warm
    replan in four.

    Attributes:
        tol_decrease: Also converged when the rows hold and the QP model predicts a decrease below this
            fraction of the objective, ``-(cᵀd + ½ dᵀHd) ≤ tol_decrease · f`` (0: off).
    """

    max_iter: int = 60
    tol_step: float = 1e-4
    tol_viol: float = 1e-6
    exact_viol: float = 1e-3
    screen: float = 0.1
    second_order: bool = True
    tol_decrease: float = 1e-4
