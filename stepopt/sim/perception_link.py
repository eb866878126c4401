"""The simulated robot's stereo perception as the simulation uses it: frames asked for, estimates back.

The runner (:class:`~stepopt.sim.runner.Simulation`) asks for a frame every ``1 / rate``
seconds of simulation time with a :class:`FrameRequest`: the time, the *measured*
configuration (what the camera pose is computed from: Pinocchio FK and the extrinsic in
use, :class:`~stepopt.perception.camera_pose.CameraPoseModel`) and the world's true state
(:class:`WorldTruth`: what a camera would see; only the renderer uses it). A
:class:`PerceptionLink` answers, sooner or later, with
:class:`~stepopt.perception.pipeline.PerceptionResult` objects stamped with the frame's time:

- :class:`InProcessStereo` renders in the plant's own PyBullet client at the request and
  processes the frame at once (the simulation waits for it: simple and deterministic, but
  the control loop stalls 40-90 ms per frame);
- the perception service (``services/perception.py``) renders in a world of its own
  (:class:`MirrorWorld`: the same scene built in another DIRECT client, its robot, ball
  and obstacles set to the :class:`WorldTruth` of each frame) on the other core.

:func:`build_perception` configures the pipeline for a scene: the ball of a hand goal and
the scene's first bar, their colour models from the configured appearance (never from a
ground-truth mask), the scene's objects as the priors.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np
import pinocchio as pin
import pybullet as pb
from numpy.typing import NDArray

from stepopt.errors import SceneError
from stepopt.geometry.obstacles import Bar, Obstacle
from stepopt.loop.perceived import ObjectTruth, PerceivedParams
from stepopt.perception.camera_model import StereoRig
from stepopt.perception.camera_pose import CameraPoseModel
from stepopt.perception.errors import PerceptionError
from stepopt.perception.extrinsic import Extrinsic
from stepopt.perception.pipeline import BallTarget, BarTarget, Perception, PerceptionParams, PerceptionResult
from stepopt.perception.tracking import ColourModel
from stepopt.robot import Robot
from stepopt.scene import HandGoal, Scene, parse_obstacle
from stepopt.sim.cameras import CameraParams, HeadStereoCamera, MountError
from stepopt.sim.world import BALL_RGBA, BAR_RGBA, SimulationError, World, WorldParams, build_world

DEFAULT_MOUNT_ERROR = MountError.of_size(0.02, math.radians(2.0))
"""The camera mount error of closed-loop runs: 2 cm / 2° (the calibration has something to find)."""


@dataclass(frozen=True)
class StereoConfig:
    """Perception with the simulated head cameras.

    Attributes:
        camera: Image size and frame rate (320x240 at 5 Hz for closed-loop runs).
        mount_error: The true camera mount against the URDF's (the renderer's; the robot does not know it).
        pipeline: The perception pipeline's settings.
        perceived: Change filters: which estimates reach the planner.
        extrinsic: The mount the robot believes (a calibration's result); ``None``: the URDF's nominal mount.
        keep_trace: Keep every frame's estimates and truth in the summary (``perception.trace``).
    """

    camera: CameraParams = field(default_factory=CameraParams)
    mount_error: MountError = DEFAULT_MOUNT_ERROR
    pipeline: PerceptionParams = field(default_factory=PerceptionParams)
    perceived: PerceivedParams = field(default_factory=PerceivedParams)
    extrinsic: Extrinsic | None = None
    keep_trace: bool = False

    def extrinsic_for(self, robot: Robot) -> Extrinsic:
        """The extrinsic in use: the configured one or the robot's nominal (URDF) mount."""
        return self.extrinsic if self.extrinsic is not None else Extrinsic.nominal(robot, self.camera.head_frame)

    def calibration_summary(self, robot: Robot) -> dict[str, Any]:
        """The summary's ``calibration`` field: the extrinsic in use and, in simulation, its error."""
        ext = self.extrinsic_for(robot)
        out: dict[str, Any] = {
            "source": ext.source,
            "sigma_translation_m": ext.sigma.translation,
            "sigma_rotation_rad": ext.sigma.rotation,
            "mount_error": {
                "translation_m": list(self.mount_error.translation),
                "rotation_rad": list(self.mount_error.rotation),
            },
        }
        if ext.calibration:
            out["calibration"] = dict(ext.calibration)
        return out


@dataclass(frozen=True)
class WorldTruth:
    """The simulated world's true state at one instant: what the cameras see (the renderer's input only).

    Attributes:
        t: Simulation time [s].
        q: The robot's true configuration (nq,) (Pinocchio: xyz, quaternion xyzw, joints).
        ball: The ball's pose ``(x, y, z, qx, qy, qz, qw)`` (its texture turns with it), ``None`` without one.
        obstacles: The scene's obstacles where they are now.
    """

    t: float
    q: NDArray[np.float64]
    ball: NDArray[np.float64] | None
    obstacles: tuple[Obstacle, ...]

    def objects(self, bar_index: int | None) -> ObjectTruth:
        """The truth of the tracked objects (the summary's errors)."""
        bar = self.obstacles[bar_index] if bar_index is not None else None
        return ObjectTruth(None if self.ball is None else self.ball[:3].copy(), bar if isinstance(bar, Bar) else None)

    def to_json(self) -> dict[str, Any]:
        """Plain JSON: ``{"t", "q", "ball", "obstacles"}`` (obstacles in the scene format)."""
        return {
            "t": float(self.t),
            "q": [float(v) for v in self.q],
            "ball": None if self.ball is None else [float(v) for v in self.ball],
            "obstacles": [o.to_json() for o in self.obstacles],
        }

    @classmethod
    def from_json(cls, obj: Any, nq: int) -> WorldTruth:
        """Parse :meth:`to_json`'s form.

        Raises:
            SimulationError: a field is missing or malformed (named).
        """
        if not isinstance(obj, dict):
            raise SimulationError(f"world truth: expected an object, got {type(obj).__name__}")
        try:
            t = float(obj["t"])
            q = np.asarray(obj["q"], dtype=float)
            ball = None if obj.get("ball") is None else np.asarray(obj["ball"], dtype=float)
            obstacles = tuple(parse_obstacle(o, f"obstacles[{k}]") for k, o in enumerate(obj["obstacles"]))
        except SceneError as exc:
            raise SimulationError(f"world truth: {exc}") from None
        except (KeyError, TypeError, ValueError) as exc:
            raise SimulationError(f"world truth: malformed message ({exc!r})") from None
        if q.shape != (nq,) or not np.all(np.isfinite(q)):
            raise SimulationError(f"world truth: q must be {nq} finite numbers, got shape {q.shape}")
        if ball is not None and (ball.shape != (7,) or not np.all(np.isfinite(ball))):
            raise SimulationError(f"world truth: ball must be 7 finite numbers (xyz, quaternion xyzw), got {ball}")
        return cls(t, q, ball, obstacles)


def world_truth(world: World, q: NDArray[np.float64], t: float) -> WorldTruth:
    """The true state of ``world`` now (``q``: the robot's configuration read from it)."""
    ball = None
    if world.ball_body is not None:
        pos, orn = pb.getBasePositionAndOrientation(world.ball_body, physicsClientId=world.client)
        ball = np.array([*pos, *orn], dtype=float)
    return WorldTruth(t, np.asarray(q, dtype=float).copy(), ball, tuple(world.scene.obstacles))


@dataclass(frozen=True)
class FrameRequest:
    """A stereo frame to take.

    Attributes:
        t: Simulation time [s]: the frame's stamp.
        q: The *measured* configuration (nq,): the camera pose is computed from it.
        truth: The world's true state (rendering only).
    """

    t: float
    q: NDArray[np.float64]
    truth: WorldTruth


class PerceptionLink(Protocol):
    """Where frames are taken and processed (module docstring)."""

    def request(self, frame: FrameRequest) -> None:
        """Take and process a frame (may return before it is done)."""

    def poll(self) -> list[PerceptionResult]:
        """Results finished since the last call, oldest first."""

    def close(self) -> None:
        """Release resources."""


def build_perception(
    scene: Scene, rig: StereoRig, params: PerceptionParams, extrinsic: Extrinsic, world: WorldParams = WorldParams()
) -> Perception:
    """The pipeline for ``scene``: a ball target for a hand goal, a bar target for its first bar.

    Colour models from the world's appearance (``BALL_RGBA``, ``BAR_RGBA``); priors from the scene.

    Raises:
        PerceptionError: the scene has neither a bar nor a hand goal (nothing to perceive).
    """
    bar = next((o for o in scene.obstacles if isinstance(o, Bar)), None)
    hand = isinstance(scene.goal, HandGoal)
    if bar is None and not hand:
        raise PerceptionError("perception: the scene has no bar and no ball to perceive; use the ground truth")
    per = Perception(
        rig,
        params,
        ball=BallTarget(ColourModel.from_rgb(BALL_RGBA), world.ball_radius) if hand else None,
        bar=BarTarget(ColourModel.from_rgb(BAR_RGBA), bar.radius) if bar is not None else None,
        extrinsic_sigma=extrinsic.sigma,
    )
    per.set_prior(ball=np.asarray(scene.goal.point, dtype=float) if isinstance(scene.goal, HandGoal) else None, bar=bar)
    return per


def perceives(scene: Scene) -> bool:
    """The scene has something perception tracks (a bar, or the ball of a hand goal)."""
    return isinstance(scene.goal, HandGoal) or any(isinstance(o, Bar) for o in scene.obstacles)


class StereoProcessor:
    """Head cameras of a world, the camera pose model and the pipeline: one frame in, estimates out.

    Args:
        world: The world to render (the plant's, or a :class:`MirrorWorld`'s).
        scene: The scene as the robot is told it (targets and priors).
        config: Camera, mount error, pipeline, extrinsic.
    """

    def __init__(self, world: World, scene: Scene, config: StereoConfig) -> None:
        self.config = config
        self.camera = HeadStereoCamera(world, config.camera, config.mount_error)
        extrinsic = config.extrinsic_for(world.robot)
        if extrinsic.head_frame != config.camera.head_frame:
            raise PerceptionError(f"extrinsic on {extrinsic.head_frame!r}, cameras on {config.camera.head_frame!r}")
        self.pose = CameraPoseModel(world.robot, extrinsic)
        self.perception = build_perception(scene, self.camera.rig, config.pipeline, extrinsic, world.params)

    def process(self, t: float, q_measured: NDArray[np.float64]) -> PerceptionResult:
        """Render the world as it is now, stamp ``t`` [s]; estimates with the camera pose of ``q_measured``."""
        images = self.camera.render(t).images
        T_world_cam: pin.SE3 = self.pose.camera_pose(q_measured)
        return self.perception.process(images, T_world_cam)


class InProcessStereo:
    """A :class:`PerceptionLink` rendering in the plant's own world, synchronously (module docstring).

    Args:
        world: The plant's world.
        scene: The scene as the robot is told it.
        config: Camera, mount error, pipeline, extrinsic.
    """

    def __init__(self, world: World, scene: Scene, config: StereoConfig) -> None:
        self.processor = StereoProcessor(world, scene, config)
        self._done: list[PerceptionResult] = []

    def request(self, frame: FrameRequest) -> None:
        self._done.append(self.processor.process(frame.t, frame.q))

    def poll(self) -> list[PerceptionResult]:
        out, self._done = self._done, []
        return out

    def close(self) -> None:
        pass


class MirrorWorld:
    """The world of a scene in a DIRECT client of its own, set to a :class:`WorldTruth` before each render.

    Nothing is simulated in it (no physics step): the robot is teleported, the ball and the
    obstacles put where the truth says.

    Args:
        scene: The scene (the same file as the simulation's).
        robot: The robot.
        params: World parameters (the simulation's: same radius, textures).
    """

    def __init__(self, scene: Scene, robot: Robot, params: WorldParams = WorldParams()) -> None:
        self.world = build_world(scene, robot, params)

    def apply(self, truth: WorldTruth) -> None:
        """Put robot, ball and obstacles where ``truth`` says.

        Raises:
            SimulationError: the truth's obstacles do not match the scene's (count or kinds).
        """
        w = self.world
        w.set_configuration(truth.q)
        if truth.ball is not None and w.ball_body is not None:
            pb.resetBasePositionAndOrientation(
                w.ball_body, truth.ball[:3].tolist(), truth.ball[3:].tolist(), physicsClientId=w.client
            )
        obs: Sequence[Obstacle] = w.scene.obstacles
        if len(truth.obstacles) != len(obs):
            raise SimulationError(f"mirror: {len(truth.obstacles)} obstacles in the truth, {len(obs)} in the scene")
        for k, (old, new) in enumerate(zip(obs, truth.obstacles)):
            if old != new:
                w.move_obstacle(k, new)

    def close(self) -> None:
        self.world.close()
