"""What the robot's cameras saw: head images, tracked windows and perception's estimates, recorded.

:func:`perception_messages` turns one :class:`~stepopt.perception.pipeline.PerceptionResult`
(and, when given, the stereo pair it came from) into the perception topics of
:mod:`stepopt.record.topics`: ``/stepopt/perception/objects`` and ``/stepopt/viz/perceived``
(a seen bar as the scene's bar moved onto the perceived axis, a seen ball as its centre),
``/stepopt/camera/left|right/image`` (JPEG) and ``/stepopt/camera/left/annotations`` (the
tracked windows). A closed perception loop records each result as it reaches the loop
(:class:`~stepopt.record.simulation.WalkRecording` reads ``Simulation.perception_results``).

:class:`CameraRecording` is an ``on_cycle`` callback that runs perception *for the record*
in a simulation whose loop is told the ground truth (``stepopt simulate --record-cameras HZ``):
every ``1 / rate`` s of walk time it renders the head stereo pair in the plant's world
(:class:`~stepopt.sim.cameras.HeadStereoCamera`, TinyRenderer), takes the camera pose from
the measured joints and the URDF's nominal mount, runs the perception pipeline on the
scene's first bar and on the ball of a hand goal, and records it all. The loop is not told:
what it shows is what perception would have seen; when the loop does perceive, only the
images and windows are recorded from here (the estimates are the loop's own). A frame costs 40-90 ms of the control
loop's thread (the rendering): at 2 Hz, about 10 % of the walk's wall time.
"""

from __future__ import annotations

from collections.abc import Callable
from typing import TYPE_CHECKING, Any

import numpy as np

from stepopt.geometry.obstacles import Bar, Obstacle
from stepopt.record import topics as T
from stepopt.record.convert.camera import compressed_image, tracked_windows
from stepopt.record.convert.perception import PerceivedObject, perceived_objects_message, perceived_scene
from stepopt.record.errors import RecordingError
from stepopt.record.writer import Recorder

if TYPE_CHECKING:
    from stepopt.loop.observation import Observation
    from stepopt.perception.images import StereoImages
    from stepopt.perception.pipeline import PerceptionResult
    from stepopt.sim.runner import Simulation

JPEG_QUALITY = 80
"""Quality of the recorded camera images (320x240: about 10 kB a frame)."""


def perceived_objects(result: PerceptionResult, obstacles: tuple[Obstacle, ...]) -> list[PerceivedObject]:
    """The estimates of ``result`` that were seen, as recorded objects.

    A bar estimate fixes the axis' line and heading; its centre is the scene's first bar
    (``obstacles``: as the robot knows them) moved onto that line
    (:meth:`~stepopt.perception.estimates.BarEstimate.apply_to`), so that it compares with the
    bar's centre of the obstacles topic. A ball is its estimated centre.
    """
    from stepopt.perception.estimates import Status

    out: list[PerceivedObject] = []
    bar_index = next((k for k, o in enumerate(obstacles) if isinstance(o, Bar)), None)
    if result.bar is not None and result.bar.status == Status.SEEN and bar_index is not None:
        known = obstacles[bar_index]
        assert isinstance(known, Bar)
        moved = result.bar.apply_to(known)
        x, y, yaw = (float(v) for v in moved.pose)
        sigma = max(result.bar.sigma_offset, 1e-6)
        out.append(
            PerceivedObject(
                "bar", "bar", (x, y, known.radius), yaw, bar_index, float(np.clip(0.01 / (0.01 + sigma), 0.0, 1.0))
            )
        )
    if result.ball is not None and result.ball.status == Status.SEEN and result.ball.centre is not None:
        c = np.asarray(result.ball.centre, dtype=float)
        sigma = result.ball.sigma if np.isfinite(result.ball.sigma) else 1.0
        out.append(
            PerceivedObject(
                "ball",
                "ball",
                (float(c[0]), float(c[1]), float(c[2])),
                0.0,
                -1,
                float(np.clip(0.01 / (0.01 + sigma), 0.0, 1.0)),
            )
        )
    return out


def perception_messages(
    recorder: Recorder,
    t_ns: int,
    result: PerceptionResult,
    obstacles: tuple[Obstacle, ...],
    images: StereoImages | None = None,
    frames: tuple[str, str] = ("head_cam_left", "head_cam_right"),
    estimates: bool = True,
) -> None:
    """Record one perception result (and its images) on the perception topics at ``t_ns``.

    Args:
        recorder: The session.
        t_ns: The frame's time on the recorder's clock [ns].
        result: What the pipeline estimated.
        obstacles: The scene's obstacles as the robot knows them (the bar's length and radius).
        images: The rectified stereo pair the result came from (RGB), to record as JPEG.
        frames: Frame ids of the left and right cameras.
        estimates: Also the estimates (``False``: the images and windows only, when the closed loop's own
            perception records its estimates).
    """
    if estimates:
        objects = perceived_objects(result, obstacles)
        recorder.log(T.PERCEIVED, perceived_objects_message(t_ns, result.stamp, objects), t_ns)
        recorder.log(T.PERCEIVED_VIZ, perceived_scene(t_ns, objects), t_ns)
    if images is not None:
        recorder.log(T.CAMERA_LEFT, compressed_image(t_ns, images.left, frames[0], quality=JPEG_QUALITY), t_ns)
        recorder.log(T.CAMERA_RIGHT, compressed_image(t_ns, images.right, frames[1], quality=JPEG_QUALITY), t_ns)
        names = sorted(result.windows)
        windows = [tuple(float(v) for v in result.windows[n]) for n in names]
        recorder.log(T.CAMERA_LEFT_ANNOTATIONS, tracked_windows(t_ns, windows, names), t_ns)


class CameraRecording:
    """Perception for the record in a simulation (module docstring); use as ``on_cycle``.

    Args:
        recorder: The session.
        time_ns: Walk time [s] -> recorder clock [ns].
        rate: Frames per second of walk time [Hz].

    Attributes:
        frames: Frames recorded. seconds: Wall time spent (render, pipeline, messages) [s].
    """

    def __init__(self, recorder: Recorder, time_ns: Callable[[float], int], rate: float = 2.0) -> None:
        if not (np.isfinite(rate) and rate > 0.0):
            raise RecordingError(f"camera recording rate {rate} Hz: must be > 0")
        self.recorder = recorder
        self.time_ns = time_ns
        self.rate = rate
        self._next = 0.0
        self._camera: Any = None
        self._pose: Any = None
        self._perception: Any = None
        self._frames: tuple[str, str] = ("", "")
        self.frames = 0
        self.seconds = 0.0

    def _build(self, sim: Simulation) -> None:
        from stepopt.perception.camera_pose import CameraPoseModel
        from stepopt.perception.extrinsic import Extrinsic
        from stepopt.perception.pipeline import BallTarget, BarTarget, Perception
        from stepopt.perception.tracking import ColourModel
        from stepopt.scene import HandGoal
        from stepopt.sim.cameras import CameraParams, HeadStereoCamera
        from stepopt.sim.world import BALL_RGBA, BAR_RGBA

        world, robot, scene = sim.plant.world, sim.robot, sim.plant.scene
        params = CameraParams(rate=self.rate)
        self._camera = HeadStereoCamera(world, params)
        self._pose = CameraPoseModel(robot, Extrinsic.nominal(robot, params.head_frame))
        bar = next((o for o in scene.obstacles if isinstance(o, Bar)), None)
        hand = isinstance(scene.goal, HandGoal)
        if bar is None and not hand:
            raise RecordingError("camera recording: the scene has no bar and no ball for perception to look for")
        self._perception = Perception(
            self._camera.rig,
            ball=BallTarget(ColourModel.from_rgb(BALL_RGBA), world.params.ball_radius) if hand else None,
            bar=BarTarget(ColourModel.from_rgb(BAR_RGBA), bar.radius) if bar is not None else None,
        )
        ball = np.asarray(scene.goal.point, dtype=float) if isinstance(scene.goal, HandGoal) else None
        self._perception.set_prior(ball=ball, bar=bar)
        self._frames = (robot.config.left_camera, robot.config.right_camera)

    def __call__(self, sim: Simulation, obs: Observation) -> None:
        import time

        if obs.t < self._next - 1e-9:
            return
        c0 = time.perf_counter()
        self._next = max(self._next + 1.0 / self.rate, obs.t)
        if self._camera is None:
            self._build(sim)
        images = self._camera.render(obs.t).images
        result = self._perception.process(images, self._pose.camera_pose(obs.q))
        perception_messages(
            self.recorder,
            self.time_ns(obs.t),
            result,
            tuple(sim.loop.scene.obstacles),
            images,
            self._frames,
            estimates=sim.perception is None,
        )  # else the loop's own are recorded
        self.frames += 1
        self.seconds += time.perf_counter() - c0
