"""Options of the whole body's real-time SQP (:mod:`stepopt.wholebody.sqp`)."""

from __future__ import annotations

from dataclasses import dataclass

from stepopt.nlp.gnsqp_options import SqpOptions


@dataclass(frozen=True)
class WholeBodySqpOptions(SqpOptions):
    """:class:`~stepopt.nlp.gnsqp_options.SqpOptions` of the whole body's SQP, with its defaults.

    Attributes:
        tol_decrease: Also converged when the rows hold and the QP model predicts a decrease below this
            fraction of the objective, ``-(cᵀd + ½ dᵀHd) ≤ tol_decrease · f`` (0: off).
    """

    max_iter: int = 60
    tol_step: float = 1e-4
    exact_viol: float = 1e-3
    screen: float = 0.1
    second_order: bool = True
    tol_decrease: float = 1e-4
