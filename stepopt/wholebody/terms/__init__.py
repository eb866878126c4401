"""The built-in terms of the whole-body NLP's body part, one per file (see :mod:`stepopt.wholebody.term`).

- :class:`SoleOnFootprint` (level 1): sole ``B`` flat on the last footprint
- :class:`JointLimits` (level 1): joint limits, or a frozen posture
- :class:`ComInSupport` (level 2): the CoM above the support polygon
- :class:`BodyBoxSeparation` (level 2): body spheres off the boxes
- :class:`SelfCollision` (level 2): body sphere pairs apart
- :class:`HandTarget` (level 3): the gripper on the target (cost)
- :class:`ReferencePosture` (level 4): the reference posture (cost)

:func:`default_body_terms` gives them from a :class:`~stepopt.wholebody.config.WholeBodyConfig` and
the robot; :func:`step_terms` the footstep terms of the whole-body NLP (the footstep planner's,
without its stance goal: the hand task replaces it).
"""

from __future__ import annotations

from stepopt.nlp.term import Term
from stepopt.nlp.terms import Chain, FeetSeparation, ObstacleSeparation, Reach, StepRegularization
from stepopt.robot import Robot
from stepopt.wholebody.config import WholeBodyConfig
from stepopt.wholebody.term import BodyTerm
from stepopt.wholebody.terms.boxes import BodyBoxSeparation, box_distance
from stepopt.wholebody.terms.com import ComInSupport, com_margin
from stepopt.wholebody.terms.hand import HandTarget
from stepopt.wholebody.terms.joints import JointLimits
from stepopt.wholebody.terms.posture import ReferencePosture
from stepopt.wholebody.terms.self_collision import SelfCollision
from stepopt.wholebody.terms.sole import SoleOnFootprint

__all__ = [
    "BodyBoxSeparation",
    "ComInSupport",
    "HandTarget",
    "JointLimits",
    "ReferencePosture",
    "SelfCollision",
    "SoleOnFootprint",
    "box_distance",
    "com_margin",
    "default_body_terms",
    "step_terms",
]


def step_terms(config: WholeBodyConfig) -> list[Term]:
    """Chain, reach, feet separation, obstacle separation and small steps (weight ``weights.step``)."""
    fs = config.footsteps
    m, eps = fs.margins, fs.smooth_eps
    return [
        Chain(),
        Reach(fs.bounds),
        FeetSeparation(m.feet, fs.self_collision, fs.smooth_k, eps),
        ObstacleSeparation(m.obstacle, m.bar, fs.smooth_k, eps),
        StepRegularization(config.weights.step, 0.0, fs.bounds.width_nominal),
    ]


def default_body_terms(config: WholeBodyConfig, robot: Robot) -> list[BodyTerm]:
    """Sole on its footprint, joint limits, CoM, boxes, self-collision, hand, posture (levels 1 to 4)."""
    model = robot.model
    sphere = config.sphere
    w, m = config.weights, config.margins
    return [
        SoleOnFootprint(),
        JointLimits(model.lowerPositionLimit[7:], model.upperPositionLimit[7:], robot.joint_names),
        ComInSupport(m.com, w.segment),
        BodyBoxSeparation([(n, sphere(n).radius) for n in config.box_spheres], m.box, config.footsteps.smooth_k),
        SelfCollision([((a, sphere(a).radius), (b, sphere(b).radius)) for a, b in config.self_pairs], m.self),
        HandTarget(w.hand, config.reach_tolerance),
        ReferencePosture(robot.q0_joints, w.posture),
    ]
