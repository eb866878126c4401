"""Whole-body planning: footsteps and the final posture in one prioritized NLP (issue 3).

- :mod:`~stepopt.wholebody.config`: parameters (weights, margins, body spheres);
- :mod:`~stepopt.wholebody.body`: the robot's kinematics in the frame of a sole;
- :mod:`~stepopt.wholebody.nlp`: the augmented NLP (footstep chain + posture), by task level;
- :mod:`~stepopt.wholebody.solve`: weighted-sum and strict-cascade solves;
- :mod:`~stepopt.wholebody.verify`: independent check with Pinocchio;
- :mod:`~stepopt.wholebody.collision`: exact distances of the URDF's collision shapes (coal);
- :mod:`~stepopt.wholebody.planner`: :class:`WholeBodyPlanner`;
- :mod:`~stepopt.wholebody.bench`: warm vs cold replanning benchmark (Table I columns).
"""

from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.planner import WholeBodyPlanner, WholeBodySolverCache

__all__ = ["WholeBodyConfig", "WholeBodyPlanner", "WholeBodySolverCache"]
