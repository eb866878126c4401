"""Parameters of the walking loop (frozen dataclasses)."""

from __future__ import annotations

import math
from dataclasses import dataclass, field

from stepopt.control import WalkingControllerConfig
from stepopt.control.errors import ControlError
from stepopt.control.grasp import GraspParams
from stepopt.control.stabilizer import StabilizerParams
from stepopt.loop.arcs import ArcParams
from stepopt.planner import PlannerConfig
from stepopt.walking import FootholdParams, GaitParams

HAND_CORRECTIONS = ("encoders", "none")
"""Sources of the reach's hand-eye correction (:attr:`LoopConfig.hand_correction`)."""


@dataclass(frozen=True)
class LoopConfig:
    """Everything the walking loop needs besides the robot, the scene and a plan source.

    Attributes:
        gait: Pattern generator (its ``dt`` is the control period).
        controller: Stack of tasks (its ``dt`` must equal ``gait.dt``).
        planner: Footstep planner (in-process planning).
        arcs: Swing arcs over bars.
        stabilizer: ZMP/DCM feedback on the CoM reference.
        foothold: Correction of the stance-foot slip (the swing foot lands on the planned footprint).
        grasp: Reach of a hand goal (timing, way-point, retargeting).
        landing_delay: A landed sole is measured this long after touch-down [s].
        commit_ahead: Requests for hand goals also commit the steps lifting off
            within this time [s] (covers the whole-body planner's latency).
        restep_distance: With every step of a hand goal's plan committed, a new plan (it can only add steps after
            the last stance) is asked for only when the target moved more than this [m] from the plan's; closer,
            the reach follows the ball from the last stance.
        ball_rest_speed: The ball counts as at rest (its place is taken as the
            target) below this speed [m/s].
        hand_correction: Where the reach's hand-eye correction measures the gripper: ``"encoders"``
            (forward kinematics of the measured configuration: joint encoders and base estimate,
            the frame the cameras measure the ball in) or ``"none"`` (the controller's own model only).
            The plant's ground-truth gripper is never used.
        gaze: Point the head's camera at what perception tracks (:mod:`stepopt.loop.gaze`): the ball
            of a hand goal, a bar until its crossing steps have lifted off.
    """

    gait: GaitParams = field(default_factory=GaitParams)
    controller: WalkingControllerConfig = field(default_factory=WalkingControllerConfig)
    planner: PlannerConfig = field(default_factory=PlannerConfig)
    arcs: ArcParams = field(default_factory=ArcParams)
    stabilizer: StabilizerParams = field(default_factory=StabilizerParams)
    foothold: FootholdParams = field(default_factory=FootholdParams)
    grasp: GraspParams = field(default_factory=GraspParams)
    landing_delay: float = 0.1
    commit_ahead: float = 1.0
    restep_distance: float = 0.05
    ball_rest_speed: float = 0.01
    hand_correction: str = "encoders"
    gaze: bool = False

    def __post_init__(self) -> None:
        if self.hand_correction not in HAND_CORRECTIONS:
            raise ControlError(f"loop.hand_correction {self.hand_correction!r} must be one of {HAND_CORRECTIONS}")
        if abs(self.controller.dt - self.gait.dt) > 1e-12:
            raise ControlError(f"controller.dt {self.controller.dt} s must equal gait.dt {self.gait.dt} s")
        if not (math.isfinite(self.restep_distance) and self.restep_distance >= 0.0):
            raise ControlError(f"loop.restep_distance {self.restep_distance} must be a finite number >= 0 [m]")
