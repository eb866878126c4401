"""Whole-body planning: footsteps and the final posture in one prioritized NLP (issue 3).

- :mod:`~stepopt.wholebody.config`: parameters (weights, margins, body spheres, solver options);
- :mod:`~stepopt.wholebody.body`: the robot's kinematics in the frame of a sole;
- :mod:`~stepopt.wholebody.term`: the body-term seam (:class:`~stepopt.wholebody.term.BodyTerm`), and
  :mod:`~stepopt.wholebody.terms`: the built-in body terms (sole, joints, CoM, boxes, self-collision, hand,
  posture) and the whole body's footstep terms;
- :mod:`~stepopt.wholebody.problem`: the footstep NLP plus one body block, composed from terms;
- :mod:`~stepopt.wholebody.blocks`: the body block's derivatives beside the step blocks;
- :mod:`~stepopt.wholebody.sqp`: the real-time SQP on the body variables too;
- :mod:`~stepopt.wholebody.cascade`: the strict cascade, a list of levels of terms (IPOPT);
- :mod:`~stepopt.wholebody.solver`: the solvers and the solver cache (compiled libraries on disk);
- :mod:`~stepopt.wholebody.formulate`: a hand request as one solve's numbers, and the seeds;
- :mod:`~stepopt.wholebody.verify`: independent check with Pinocchio (every body term's exact check);
- :mod:`~stepopt.wholebody.collision`: exact distances of the URDF's collision shapes (coal);
- :mod:`~stepopt.wholebody.planner`: :class:`WholeBodyPlanner`;
- :mod:`~stepopt.wholebody.bench`: warm vs cold replanning benchmark (Table I columns).
"""

from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.planner import WholeBodyPlanner, WholeBodySolverCache

__all__ = ["WholeBodyConfig", "WholeBodyPlanner", "WholeBodySolverCache"]
