"""The topics of a stepopt session: name, schema, what each carries, who publishes it.

This is the contract between the processes that record (planner service, controller,
perception), the readers (session check, replay, report) and the viewer layout
(``docs/foxglove_layout.json``). Every channel is ``json`` with a ``jsonschema`` schema
(:mod:`stepopt.record.schemas`); message ``timestamp`` fields and the MCAP ``log_time``
use the same clock (:class:`stepopt.record.writer.Recorder`'s).

Frames: ``world`` (z up, the scene's frame), and one frame per robot link (URDF link
names, e.g. ``base_link``, ``l_sole``, ``head_cam_left``) published on :data:`TF`.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

Producer = Literal["planner", "controller", "perception", "any"]


@dataclass(frozen=True)
class Topic:
    """One recorded topic.

    Attributes:
        name: MCAP topic (channel) name.
        schema: Schema name (``foxglove.*`` or ``stepopt.*``, see :mod:`stepopt.record.schemas`).
        carries: What one message holds.
        producer: The process that records it.
        period: Smallest interval between two messages that is worth recording [s];
            0 for every message (see :meth:`stepopt.record.writer.Recorder.due`).
        droppable: A full recorder queue may drop it without waiting (state, images,
            drawings); the others (plans, obstacles) wait up to the recorder's
            ``block_timeout`` first.
    """

    name: str
    schema: str
    carries: str
    producer: Producer
    period: float = 0.0
    droppable: bool = True


PLAN_REQUEST = Topic(
    "/stepopt/plan/request",
    "stepopt.PlanRequest",
    "A plan request as received (wire protocol v1), with its request_id.",
    "planner",
    droppable=False,
)
PLAN_REPLY = Topic(
    "/stepopt/plan/reply",
    "stepopt.PlanReply",
    "The reply to one request (plan or error), as sent; exactly one per request_id.",
    "planner",
    droppable=False,
)
SOLVE_STATS = Topic(
    "/stepopt/plan/stats",
    "stepopt.SolveStats",
    "One planning call, flat for plots: status, solve_ms, total_ms, iterations, built.",
    "planner",
    droppable=False,
)
FOOTSTEPS = Topic(
    "/stepopt/viz/footsteps",
    "foxglove.SceneUpdate",
    "The latest plan: a cube per sole, blue left / red right; committed steps opaque, planned ones translucent.",
    "planner",
    droppable=False,
)
OBSTACLES = Topic(
    "/stepopt/viz/obstacles",
    "foxglove.SceneUpdate",
    "The scene's obstacles as simulated (holes, bars, boxes), one entity each with the obstacle JSON in its "
    "metadata; sent at the start and whenever one moves.",
    "controller",
    droppable=False,
)
COM_ZMP = Topic(
    "/stepopt/viz/com_zmp",
    "foxglove.SceneUpdate",
    "Planned CoM and ZMP as lines (entity 'planned', on each new walk), measured CoM and ZMP as points and the "
    "support polygon as a loop (entity 'measured').",
    "controller",
    period=0.05,
)
EXECUTED = Topic(
    "/stepopt/viz/executed",
    "foxglove.SceneUpdate",
    "Executed footprints: one entity per landed step (measured sole), kept for the whole session.",
    "controller",
)
ROBOT_LINKS = Topic(
    "/stepopt/viz/robot",
    "foxglove.SceneUpdate",
    "The robot drawn as the primitives of its URDF visuals, one frame-locked entity per link (sent once; /tf "
    "moves them).",
    "controller",
    droppable=False,
)
TF = Topic(
    "/tf",
    "foxglove.FrameTransforms",
    "world -> every robot link (Pinocchio forward kinematics of the measured configuration), 25 Hz.",
    "controller",
    period=0.04,
)
ROBOT_STATE = Topic(
    "/stepopt/robot/state",
    "stepopt.RobotState",
    "Base pose, joint names and angles, CoM and ZMP measured and planned, ZMP error, soles, support polygon; at "
    "100 Hz (every other cycle of the 200 Hz control loop).",
    "controller",
    period=0.01,
)
EXECUTED_STEPS = Topic(
    "/stepopt/robot/steps",
    "stepopt.ExecutedStep",
    "A landed step: planned footprint and measured sole.",
    "controller",
    droppable=False,
)
PERCEIVED = Topic(
    "/stepopt/perception/objects",
    "stepopt.PerceivedObjects",
    "Objects perception estimated (bar, ball, ...), world frame.",
    "perception",
)
PERCEIVED_VIZ = Topic(
    "/stepopt/viz/perceived",
    "foxglove.SceneUpdate",
    "Perceived objects drawn in 3D (a translucent bar or ball where perception puts it).",
    "perception",
)
CAMERA_LEFT = Topic(
    "/stepopt/camera/left/image",
    "foxglove.CompressedImage",
    "Left head camera (frame head_cam_left), JPEG or PNG.",
    "perception",
    period=0.1,
)
CAMERA_RIGHT = Topic(
    "/stepopt/camera/right/image",
    "foxglove.CompressedImage",
    "Right head camera (frame head_cam_right), JPEG or PNG.",
    "perception",
    period=0.1,
)
CAMERA_LEFT_ANNOTATIONS = Topic(
    "/stepopt/camera/left/annotations",
    "foxglove.ImageAnnotations",
    "Tracked windows on the left image (a rectangle and a label each).",
    "perception",
    period=0.1,
)
LOG = Topic(
    "/stepopt/log",
    "foxglove.Log",
    "Python logging records of the recording process; a walk's recording narrates the walk (plans followed, "
    "obstacles moved, a fall).",
    "any",
    droppable=False,
)

TOPICS: tuple[Topic, ...] = (
    PLAN_REQUEST,
    PLAN_REPLY,
    SOLVE_STATS,
    FOOTSTEPS,
    OBSTACLES,
    COM_ZMP,
    EXECUTED,
    ROBOT_LINKS,
    TF,
    ROBOT_STATE,
    EXECUTED_STEPS,
    PERCEIVED,
    PERCEIVED_VIZ,
    CAMERA_LEFT,
    CAMERA_RIGHT,
    CAMERA_LEFT_ANNOTATIONS,
    LOG,
)
"""Every topic of the contract."""


def topic_named(name: str) -> Topic | None:
    """The contract's topic called ``name``, or ``None``."""
    for topic in TOPICS:
        if topic.name == name:
            return topic
    return None
