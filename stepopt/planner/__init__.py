"""The footstep planner: formulate → seed → solve and verify → plan, on prebuilt NLPs from terms."""

from stepopt.planner.config import Margins, PlannerConfig, Weights
from stepopt.planner.plan import Plan, PlanStats
from stepopt.planner.planner import FootstepPlanner, WarmStart
from stepopt.planner.solvers import SolverCache
from stepopt.planner.terms import default_terms

__all__ = [
    "FootstepPlanner",
    "Margins",
    "Plan",
    "PlanStats",
    "PlannerConfig",
    "SolverCache",
    "WarmStart",
    "Weights",
    "default_terms",
]
