"""Walking pattern generation: ZMP preview control of the cart-table model.

Footprints (sole centres, world frame) go in; CoM, ZMP and sole trajectories
come out, online (:class:`PatternGenerator`, one call per control cycle) or for a
whole walk (:func:`generate_walk`). Modules, one concept each:

- ``gait``: :class:`GaitParams` (timing, heights, weights), :class:`SwingArc`
- ``stance``: :class:`Stance` and step-list parsing (steps are :class:`stepopt.footsteps.Footstep`)
- ``schedule``: lift-off / touch-down times, support phases
- ``zmp_reference``: the ZMP reference through the support soles
- ``com_height``: the CoM lowered around steps that cross an obstacle
- ``preview``: cart-table model and preview-control gains (Kajita 2003)
- ``swing``: swing-foot arcs
- ``generator``: the online pattern generator
- ``batch``: whole trajectories as arrays; ``plot``: top view
- ``foothold``: the controller's model world kept on the measured stance sole (slip)
"""

from stepopt.walking.batch import PHASE_CODES, WalkTrajectory, generate_walk, run
from stepopt.walking.com_height import ComHeight, build_com_height
from stepopt.walking.errors import CommittedStepError, WalkingError
from stepopt.walking.foothold import FootholdCorrection, FootholdParams
from stepopt.walking.gait import GaitParams, SwingArc
from stepopt.walking.generator import PatternGenerator, WalkingSample
from stepopt.walking.preview import CartTable, PreviewController, PreviewGains, preview_gains
from stepopt.walking.schedule import Schedule, SupportPhase
from stepopt.walking.stance import Stance, parse_footsteps
from stepopt.walking.swing import FootState, swing_state
from stepopt.walking.zmp_reference import ZmpReference, build_zmp_reference

__all__ = [
    "PHASE_CODES",
    "CartTable",
    "ComHeight",
    "CommittedStepError",
    "FootState",
    "FootholdCorrection",
    "FootholdParams",
    "GaitParams",
    "PatternGenerator",
    "PreviewController",
    "PreviewGains",
    "Schedule",
    "Stance",
    "SupportPhase",
    "SwingArc",
    "WalkTrajectory",
    "WalkingError",
    "WalkingSample",
    "ZmpReference",
    "build_com_height",
    "build_zmp_reference",
    "generate_walk",
    "parse_footsteps",
    "preview_gains",
    "run",
    "swing_state",
]
