"""The walking loop as a controller: ``cycle(observation, dt) -> command``, no simulator inside.

Modules, one concept each:

- ``observation``: what the loop reads from the robot (:class:`Observation`) and sends (:class:`JointCommand`)
- ``plans``: where plans come from (:class:`PlanSource`, :class:`InProcessPlanner`)
- ``events``: scripted scene changes (a goal or an obstacle moved at time t)
- ``arcs``: high swing arcs over bars
- ``grasp``: the grasp of a hand goal inside the loop (:class:`GraspPhase`)
- ``summary``: the summary of a run, computed from the observations
- ``config``: :class:`LoopConfig`
- ``controller``: :class:`WalkingLoop`, plans → pattern generator → stabilizer → stack of tasks

The PyBullet plant that produces observations is :mod:`stepopt.sim`.
"""

from stepopt.loop.config import LoopConfig
from stepopt.loop.controller import LoopError, WalkingLoop
from stepopt.loop.observation import JointCommand, ObjectObservation, Observation, SoleState
from stepopt.loop.plans import InProcessPlanner, PlanSource, PlanUpdate
from stepopt.loop.summary import Summary

__all__ = [
    "InProcessPlanner",
    "JointCommand",
    "LoopConfig",
    "LoopError",
    "ObjectObservation",
    "Observation",
    "PlanSource",
    "PlanUpdate",
    "SoleState",
    "Summary",
    "WalkingLoop",
]
