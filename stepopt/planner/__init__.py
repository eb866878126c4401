"""The footstep planner: parametric NLP, solvers, verification, warm-started replanning."""

from stepopt.planner.cache import SolverCache
from stepopt.planner.config import Margins, PlannerConfig, Weights
from stepopt.planner.plan import Plan, PlanStats
from stepopt.planner.planner import FootstepPlanner

__all__ = ["FootstepPlanner", "Margins", "Plan", "PlanStats", "PlannerConfig", "SolverCache", "Weights"]
