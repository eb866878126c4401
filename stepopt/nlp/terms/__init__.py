"""The built-in terms of the footstep NLP, one per file (see :mod:`stepopt.nlp.term`).

- :class:`Chain`: the virtual links, ``p_i = p_{i-1} ⊕ q_i``
- :class:`Reach`: step bounds and the coupled reach (eq. 7); parks and commits steps
- :class:`FeetSeparation`: footprints on the ground together stay apart (eq. 8)
- :class:`ObstacleSeparation`: footprints stay off holes, boxes and bars (eq. 9)
- :class:`BarSide`: each footprint wholly on its side of a bar it crosses
- :class:`PinnedStep`: steps held at a pose (Algorithm 1)
- :class:`GoalStance`: the final stance to the goal (cost)
- :class:`StepRegularization`: small steps, a final step in place (cost)

:func:`stepopt.planner.default_terms` gives them in the planner's order, from its config.
"""

from stepopt.nlp.terms.bar_side import BarSide
from stepopt.nlp.terms.chain import Chain
from stepopt.nlp.terms.feet import FeetSeparation
from stepopt.nlp.terms.goal import GoalStance
from stepopt.nlp.terms.obstacles import ObstacleSeparation
from stepopt.nlp.terms.pinned import PinnedStep
from stepopt.nlp.terms.reach import Reach
from stepopt.nlp.terms.regularization import StepRegularization

__all__ = [
    "BarSide",
    "Chain",
    "FeetSeparation",
    "GoalStance",
    "ObstacleSeparation",
    "PinnedStep",
    "Reach",
    "StepRegularization",
]
