"""The robot in a recorded posture, rendered by PyBullet (DIRECT, TinyRenderer): the paper's Fig. 12–13.

The world (floor, holes, bars, boxes, the ball of a hand goal) is built from a recorded
scene with :func:`stepopt.sim.world.build_world`, the robot is placed at the recorded
configuration, and PyBullet's software renderer draws it (no display, no GPU).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from typing import Any

import numpy as np

from stepopt.record.errors import RecordingError
from stepopt.robot import Robot
from stepopt.scene import Scene


@dataclass(frozen=True)
class RenderView:
    """Camera of the rendering, aimed at the robot.

    Attributes:
        width, height: Image size [px].
        distance: Camera distance from the target [m].
        yaw: Camera yaw relative to the robot's heading [deg] (0: behind it; -120: front-left).
        pitch: Camera pitch [deg] (negative: looking down).
        fov: Vertical field of view [deg].
        target_height: Height of the aimed point above the robot's base xy [m].
    """

    width: int = 800
    height: int = 600
    distance: float = 2.8
    yaw: float = -120.0
    pitch: float = -20.0
    fov: float = 45.0
    target_height: float = 0.7


def configuration(
    robot: Robot, base: Mapping[str, Any], joint_names: Sequence[str], joint_positions: Sequence[float]
) -> np.ndarray:
    """The Pinocchio configuration of ``robot`` from a recorded state (base pose, named joint angles [rad]).

    Raises:
        RecordingError: a joint of the robot is missing from the record, or the counts differ.
    """
    if len(joint_names) != len(joint_positions):
        raise RecordingError(f"{len(joint_names)} joint names for {len(joint_positions)} positions")
    by_name = dict(zip(joint_names, joint_positions, strict=True))
    missing = [n for n in robot.joint_names if n not in by_name]
    if missing:
        raise RecordingError(
            f"the recorded state lacks joints {missing[:5]} of robot "
            f"{robot.config.urdf_path.name}: was it recorded with another robot?"
        )
    p, o = base["position"], base["orientation"]
    q = np.array(
        [p["x"], p["y"], p["z"], o["x"], o["y"], o["z"], o["w"]] + [float(by_name[n]) for n in robot.joint_names],
        dtype=float,
    )
    q[3:7] /= np.linalg.norm(q[3:7])
    return q


def render_posture(robot: Robot, q: np.ndarray, scene: Scene, view: RenderView = RenderView()) -> np.ndarray:
    """An RGB image (H, W, 3) uint8 of ``robot`` at configuration ``q`` in the world of ``scene``."""
    from stepopt.sim.video import orbit_image
    from stepopt.sim.world import build_world

    with build_world(scene, robot) as world:
        world.set_configuration(q)
        base = world.base_frame()
        heading = math.degrees(math.atan2(base.rotation[1, 0], base.rotation[0, 0]))
        target = [float(base.translation[0]), float(base.translation[1]), view.target_height]
        return orbit_image(
            world.client,
            target,
            view.distance,
            heading + view.yaw - 90.0,
            view.pitch,
            view.fov,
            view.width,
            view.height,
            shadow=True,
        )
