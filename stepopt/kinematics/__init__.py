"""CasADi forward kinematics built from a Pinocchio model.

- :mod:`~stepopt.kinematics.spatial`: SE(3) helpers on CasADi expressions;
- :mod:`~stepopt.kinematics.joints`: joint motions ``X_j(q_j)``;
- :mod:`~stepopt.kinematics.tree`: ancestors and paths in the joint tree;
- :mod:`~stepopt.kinematics.com`: centre of mass from joint placements;
- :mod:`~stepopt.kinematics.fk`: :class:`CasadiKinematics`, the functions.
"""

from stepopt.kinematics.fk import BaseOrientation, CasadiKinematics
from stepopt.kinematics.joints import KinematicsError
from stepopt.kinematics.spatial import Transform

__all__ = ["BaseOrientation", "CasadiKinematics", "KinematicsError", "Transform"]
