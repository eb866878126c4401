"""The planner's built-in terms, in order, from its configuration."""

from __future__ import annotations

from stepopt.nlp.term import Term
from stepopt.nlp.terms.bar_side import BarSide
from stepopt.nlp.terms.chain import Chain
from stepopt.nlp.terms.feet import FeetSeparation
from stepopt.nlp.terms.goal import GoalStance
from stepopt.nlp.terms.obstacles import ObstacleSeparation
from stepopt.nlp.terms.pinned import PinnedStep
from stepopt.nlp.terms.reach import Reach
from stepopt.nlp.terms.regularization import StepRegularization
from stepopt.planner.config import PlannerConfig


def default_terms(config: PlannerConfig) -> list[Term]:
    """Chain, reach, feet separation, obstacle separation, bar sides, pinned steps, goal, regularisation."""
    m, w, eps = config.margins, config.weights, config.smooth_eps
    return [
        Chain(),
        Reach(config.bounds),
        FeetSeparation(m.feet, config.self_collision, config.smooth_k, eps),
        ObstacleSeparation(m.obstacle, m.bar, config.smooth_k, eps),
        BarSide(m.bar, eps),
        PinnedStep(),
        GoalStance(w.goal_xy, w.goal_theta),
        StepRegularization(w.step, w.final_stance, config.bounds.width_nominal),
    ]
