"""``stepopt serve perception SCENE.json``: the robot's stereo perception as a process of its own.

The process opens its own Zenoh session (peer on loopback by default) and builds the
scene's world in a PyBullet DIRECT client of its own, used for rendering only
(:class:`~stepopt.sim.perception_link.MirrorWorld`: same URDF, same textured bar and
ball, the head cameras with the configured mount error). Then, per robot prefix
``stepopt`` (or ``stepopt/<robot>``):

* subscriber ``<prefix>/robot/state``: the controller's measured configuration, kept by
  time stamp (the last 2 s);
* subscriber ``<prefix>/sim/world``: the simulation's true world at a frame's instant
  (``{"version", "t", "q", "ball", "obstacles"}``: the robot's configuration, the ball's
  pose, the obstacles where they are). This is the simulated camera's input: the world is
  set to it and both head cameras are rendered. Frames that arrive while one is being
  processed are dropped but for the newest (``frames_dropped``);
* the pipeline (:class:`~stepopt.perception.pipeline.Perception`) runs with the camera
  pose from the *measured* configuration of the same stamp (Pinocchio FK and the extrinsic
  loaded with ``--calibration``); it never reads an object's or the camera's pose from
  PyBullet;
* publication ``<prefix>/perception/objects``: ``{"version", "frame", "stamp",
  "result": {...PerceptionResult.to_json()}, "dropped", "render_ms", "cpu_ms", "extrinsic"}`` per
  frame, stamped with the frame's simulation time (``cpu_ms``: the process's CPU time for the frame,
  all threads: mirror, render, pipeline);
* publication ``<prefix>/camera/left`` every ``--feed-every`` frames: the left image as
  JPEG bytes, attachment ``{"stamp", "frame", "width", "height", "encoding": "jpeg"}``;
* liveliness token ``<prefix>/alive/perception`` once all of the above are declared.

The controller (``services/controller.py``) publishes ``sim/world`` at the camera rate and
consumes ``perception/objects`` (:class:`services.controller.ZenohPerceptionLink`).

This module also holds what the commands share for perception: the command-line options
(``--perception``, ``--calibration``, ``--mount-error``), loading or running the
calibration, and the keys.
"""

from __future__ import annotations

import argparse
import collections
import contextlib
import json
import logging
import math
import os
import sys
import tempfile
import threading
import time
from collections.abc import Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import zenoh
from numpy.typing import NDArray

from services.config import setup_logging, stop_on_signals
from services.protocol import Keys, encode
from services.zenoh_session import DEFAULT_ENDPOINT, ZenohConfig, open_session
from stepopt.errors import StepoptError
from stepopt.perception.errors import PerceptionError
from stepopt.perception.extrinsic import Extrinsic
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene, load_scene
from stepopt.sim.cameras import CameraParams, MountError
from stepopt.sim.perception_link import DEFAULT_MOUNT_ERROR, MirrorWorld, StereoConfig, StereoProcessor, WorldTruth

log = logging.getLogger("stepopt.service.perception")

PERCEPTION_VERSION = 1
_JSON = zenoh.Encoding.APPLICATION_JSON
STATE_HISTORY_S = 2.0
"""[s] Robot states kept for pairing with frames."""
CHILD_NICE = 5
"""The perception child of ``stepopt simulate`` runs at a lower CPU priority than the control loop: on two
shared cores a late frame costs nothing (it is stamped), a late control cycle costs real time."""


@dataclass(frozen=True)
class PerceptionKeys:
    """The key expressions of the perception data flow of one robot prefix."""

    keys: Keys

    @property
    def objects(self) -> str:
        """Publication of the perception service: object estimates per frame."""
        return f"{self.keys.prefix}/perception/objects"

    @property
    def sim_world(self) -> str:
        """Publication of the simulation: its true world at a frame's instant (the simulated camera's input)."""
        return f"{self.keys.prefix}/sim/world"

    @property
    def camera_left(self) -> str:
        """Publication of the perception service: the left image (JPEG)."""
        return f"{self.keys.prefix}/camera/left"

    @property
    def alive(self) -> str:
        return self.keys.alive("perception")


# ------------------------------------------------------------ shared by the commands


def add_perception_arguments(p: argparse.ArgumentParser | argparse._ArgumentGroup, with_mode: bool = True) -> None:
    """``--perception stereo|truth``, ``--calibration FILE|nominal|auto``, ``--mount-error MM DEG``."""
    if with_mode:
        p.add_argument(
            "--perception",
            choices=("stereo", "truth"),
            default="stereo",
            help="see the bar and the ball with the head cameras (default, when the scene has one) "
            "or tell the loop the ground truth",
        )
    p.add_argument(
        "--calibration",
        metavar="FILE|nominal|auto",
        default="auto",
        help="camera extrinsic: a file of `stepopt calibrate`, `nominal` (the URDF's mount) or `auto` "
        "(default: calibrate in simulation at start, about 5-10 s)",
    )
    p.add_argument(
        "--mount-error",
        nargs=2,
        type=float,
        metavar=("MM", "DEG"),
        default=None,
        help="true camera mount error of the simulated robot (default 20 mm, 2 deg)",
    )
    if with_mode:
        p.add_argument(
            "--perception-trace",
            action="store_true",
            help="keep every frame's estimates and the truth in the summary (perception.trace)",
        )


def mount_error_of(args: argparse.Namespace) -> MountError:
    """The ``--mount-error`` (default :data:`~stepopt.sim.perception_link.DEFAULT_MOUNT_ERROR`)."""
    if args.mount_error is None:
        return DEFAULT_MOUNT_ERROR
    mm, deg = args.mount_error
    return MountError.of_size(1e-3 * mm, math.radians(deg))


def run_calibration(
    mount_error: MountError, poses: int = 18, robot: Robot | None = None, progress: Any = None, seed: int = 0
) -> Any:
    """The simulated hand-eye calibration (:func:`~stepopt.sim.calibration.calibrate_in_simulation`) with
    one progress line per attempt on ``progress`` (a text stream, default stderr)."""
    from stepopt.sim.calibration import CalibrationProgress, CalibrationRunParams, calibrate_in_simulation

    stream = sys.stderr if progress is None else progress

    def report(p: CalibrationProgress) -> None:
        stream.write(
            json.dumps(
                {
                    "calibration": {
                        "accepted": p.accepted,
                        "wanted": p.wanted,
                        "attempts": p.attempts,
                        "outcome": p.outcome,
                    }
                }
            )
            + "\n"
        )
        stream.flush()

    return calibrate_in_simulation(mount_error, CalibrationRunParams(poses=poses, seed=seed), robot, report)


def extrinsic_of(calibration: str, mount_error: MountError, robot: Robot, progress: Any = None) -> Extrinsic:
    """The extrinsic ``--calibration`` names: a file, the nominal mount, or a calibration run now (``auto``).

    Raises:
        PerceptionError: the file cannot be read; CalibrationError: the calibration failed.
    """
    if calibration == "nominal":
        return Extrinsic.nominal(robot)
    if calibration == "auto":
        return run_calibration(mount_error, robot=robot, progress=progress).extrinsic
    return Extrinsic.load(calibration)


@contextlib.contextmanager
def perception_for(
    args: argparse.Namespace, scene: Scene, config: Any, child: bool
) -> Iterator[tuple[Any, tuple[str, ...]]]:
    """The simulation's configuration with perception, and with ``child`` the perception service started.

    Perception is on with ``--perception stereo`` (the default) when the scene has a bar or a
    ball; ``--calibration auto`` (the default) calibrates the simulated robot first (the
    progress goes to stderr), with the ``--mount-error`` the simulated head really has.

    Yields:
        ``(config, endpoints)``: the :class:`~stepopt.sim.runner.SimConfig` (``perception`` set or
        not) and the endpoints of the started perception service (empty in process or without
        perception).

    Raises:
        PerceptionError: the calibration file cannot be read; CalibrationError: the calibration failed;
        LaunchError: the perception service did not start.
    """
    from stepopt.sim.perception_link import perceives

    if args.perception != "stereo" or not perceives(scene):
        yield replace(config, perception=None), ()
        return
    robot = load_robot()
    mount = mount_error_of(args)
    extrinsic = extrinsic_of(args.calibration, mount, robot)
    config = replace(
        config,
        perception=StereoConfig(
            mount_error=mount, extrinsic=extrinsic, keep_trace=bool(getattr(args, "perception_trace", False))
        ),
    )
    if not child:
        yield config, ()
        return
    from services.launch import ChildService

    with tempfile.TemporaryDirectory(prefix="stepopt-extrinsic-") as tmp:
        path = Path(tmp) / "extrinsic.json"
        extrinsic.save(path)
        mm, deg = 1e3 * mount.distance, math.degrees(mount.angle)
        child_args = [args.scene, "--calibration", str(path), "--log-level", "WARNING", "--nice", str(CHILD_NICE)]
        if args.mount_error is not None:
            child_args += ["--mount-error", f"{args.mount_error[0]}", f"{args.mount_error[1]}"]
        log.debug("perception child", extra={"fields": {"mount_mm": mm, "mount_deg": deg}})
        with ChildService("perception", "perception", child_args, ready_timeout=getattr(args, "timeout", 30.0)) as p:
            yield config, (p.endpoint,)


# ------------------------------------------------------------ the service


def configuration_of_state(msg: dict[str, Any], robot: Robot) -> tuple[float, NDArray[np.float64]]:
    """``(t, q)`` of a ``stepopt/robot/state`` message (joints matched by name).

    Raises:
        PerceptionError: the message is malformed or misses joints of the model.
    """
    try:
        t = float(msg["t"])
        pos, orn = msg["base"]["position"], msg["base"]["orientation"]
        joints = dict(zip(msg["joints"]["names"], msg["joints"]["positions"]))
        q = np.array([*pos, *orn, *(joints[n] for n in robot.joint_names)], dtype=float)
    except (KeyError, TypeError, ValueError) as exc:
        raise PerceptionError(f"robot state: malformed message ({exc!r})") from None
    if q.shape != (robot.model.nq,) or not np.all(np.isfinite(q)):
        raise PerceptionError(f"robot state: configuration of {q.shape} values, the model needs {robot.model.nq}")
    return t, q


class PerceptionService:
    """The perception process (module docstring).

    Args:
        scene: The scene (the simulation's).
        config: Cameras, mount error, pipeline, extrinsic.
        zenoh_config: How to join the network.
        robot_name: Key prefix ``stepopt/<robot_name>`` (``None``: ``stepopt``).
        feed_every: Publish the left image every N frames (0: never).
        robot: The robot model.
    """

    def __init__(
        self,
        scene: Scene,
        config: StereoConfig,
        zenoh_config: ZenohConfig,
        robot_name: str | None = None,
        feed_every: int = 5,
        robot: Robot | None = None,
    ) -> None:
        self.scene = scene
        self.config = config
        self.zenoh_config = zenoh_config
        self.keys = PerceptionKeys(Keys(robot_name))
        self.feed_every = max(int(feed_every), 0)
        self.robot = robot or load_robot()
        self.frames = 0
        self.dropped = 0
        self.no_state = 0
        self._cv = threading.Condition()
        self._pending: dict[str, Any] | None = None
        self._states: collections.deque[tuple[float, NDArray[np.float64]]] = collections.deque()
        self._stop = False
        self._entities: list[Any] = []
        self._session: zenoh.Session | None = None
        self._mirror: MirrorWorld | None = None
        self._worker: threading.Thread | None = None

    def start(self) -> None:
        """Build the world, open the session, declare everything, then the liveliness token."""
        self._mirror = MirrorWorld(self.scene, self.robot)
        self._processor = StereoProcessor(self._mirror.world, self.scene, self.config)
        ext = self._processor.pose.extrinsic
        self._extrinsic = {
            "source": ext.source,
            "sigma_translation_m": ext.sigma.translation,
            "sigma_rotation_rad": ext.sigma.rotation,
        }
        self._session = open_session(self.zenoh_config)
        s, k = self._session, self.keys
        self._pub = s.declare_publisher(k.objects, encoding=_JSON)
        self._feed = s.declare_publisher(k.camera_left)
        self._entities += [
            self._pub,
            self._feed,
            s.declare_subscriber(k.keys.robot_state, self._on_state),
            s.declare_subscriber(k.sim_world, self._on_world),
        ]
        self._worker = threading.Thread(target=self._work, name="perception", daemon=True)
        self._worker.start()
        self._entities.append(s.liveliness().declare_token(k.alive))
        log.info(
            "ready",
            extra={
                "fields": {
                    "objects": k.objects,
                    "camera": f"{self.config.camera.width}x{self.config.camera.height}",
                    "extrinsic": self.config.extrinsic_for(self.robot).source,
                }
            },
        )

    def _on_state(self, sample: zenoh.Sample) -> None:
        try:
            t, q = configuration_of_state(json.loads(sample.payload.to_bytes()), self.robot)
        except (PerceptionError, json.JSONDecodeError) as exc:
            log.warning("bad robot state", extra={"fields": {"message": str(exc)}})
            return
        with self._cv:
            self._states.append((t, q))
            while self._states and self._states[0][0] < t - STATE_HISTORY_S:
                self._states.popleft()
            self._cv.notify_all()

    def _on_world(self, sample: zenoh.Sample) -> None:
        try:
            msg = json.loads(sample.payload.to_bytes())
        except json.JSONDecodeError:
            log.warning("bad world message", extra={"fields": {}})
            return
        with self._cv:
            if self._pending is not None:
                self.dropped += 1
            self._pending = msg
            self._cv.notify_all()

    def _state_at(self, t: float, timeout: float = 0.5) -> NDArray[np.float64] | None:
        """The measured configuration stamped ``t`` [s] (waited for up to ``timeout``), else the newest before it."""

        def exact() -> NDArray[np.float64] | None:
            for ts, q in reversed(self._states):
                if abs(ts - t) < 1e-9:
                    return q
            return None

        with self._cv:
            self._cv.wait_for(lambda: self._stop or exact() is not None, timeout)
            q = exact()
            if q is not None:
                return q
            before = [q for ts, q in self._states if ts <= t]
            return before[-1] if before else None

    def _work(self) -> None:
        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._stop or self._pending is not None)
                if self._stop:
                    return
                msg, self._pending = self._pending, None
            try:
                self._frame(msg)  # type: ignore[arg-type]
            except StepoptError as exc:
                log.warning("frame not processed", extra={"fields": {"message": str(exc)}})

    def _frame(self, msg: dict[str, Any]) -> None:
        assert self._mirror is not None
        truth = WorldTruth.from_json(msg, self.robot.model.nq)
        q = self._state_at(truth.t)
        if q is None:
            self.no_state += 1
            return
        t0, c0 = time.perf_counter(), time.process_time()
        self._mirror.apply(truth)
        render = self._processor.camera.render(truth.t)
        t1 = time.perf_counter()
        result = self._processor.perception.process(render.images, self._processor.pose.camera_pose(q))
        self.frames += 1
        self._pub.put(
            encode(
                {
                    "version": PERCEPTION_VERSION,
                    "frame": self.frames,
                    "stamp": truth.t,
                    "result": result.to_json(),
                    "dropped": self.dropped,
                    "render_ms": 1e3 * (t1 - t0),
                    "cpu_ms": 1e3 * (time.process_time() - c0),
                    "extrinsic": self._extrinsic,
                }
            )
        )
        if self.feed_every and self.frames % self.feed_every == 0:
            ok, jpg = cv2.imencode(".jpg", cv2.cvtColor(render.images.left, cv2.COLOR_RGB2BGR))
            if ok:
                att = {
                    "stamp": truth.t,
                    "frame": self.frames,
                    "width": self.config.camera.width,
                    "height": self.config.camera.height,
                    "encoding": "jpeg",
                }
                self._feed.put(jpg.tobytes(), attachment=json.dumps(att).encode())

    def stop(self) -> None:
        """Withdraw the token, stop the worker, close the session and the world."""
        with self._cv:
            self._stop = True
            self._cv.notify_all()
        for e in reversed(self._entities):
            try:
                e.undeclare()
            except Exception:  # already closed by a dropped session
                pass
        self._entities = []
        if self._worker is not None:
            self._worker.join(timeout=5.0)
        if self._session is not None:
            self._session.close()
            self._session = None
        if self._mirror is not None:
            self._mirror.close()
            self._mirror = None


def build_parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="stepopt serve perception", description=__doc__.split("\n\n")[0])
    p.add_argument("scene", metavar="SCENE.json", help="the scene the simulation walks (format v1)")
    add_perception_arguments(p, with_mode=False)
    p.add_argument("--size", default="320x240", metavar="WxH", help="image size (default 320x240)")
    p.add_argument(
        "--feed-every",
        type=int,
        default=5,
        metavar="N",
        help="publish the left image every N frames on stepopt/camera/left (0: never; default 5)",
    )
    p.add_argument("--robot", metavar="NAME", help="robot key prefix stepopt/NAME/...")
    p.add_argument("--listen", metavar="EP", action="append", help="listen endpoint, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--connect", metavar="EP", action="append", help="connect endpoint")
    p.add_argument("--mode", choices=("peer", "client"), default="peer", help="Zenoh mode (default peer)")
    p.add_argument(
        "--nice",
        type=int,
        default=0,
        metavar="N",
        help="lower this process's CPU priority by N (the control loop comes first; default 0)",
    )
    p.add_argument("--log-level", default="INFO", help="DEBUG, INFO (default), WARNING")
    return p


def camera_of(size: str) -> CameraParams:
    """``WxH`` → :class:`CameraParams`.

    Raises:
        PerceptionError: not ``WxH``.
    """
    try:
        w, h = (int(v) for v in size.lower().split("x"))
    except ValueError:
        raise PerceptionError(f"--size {size!r}: expected WxH, e.g. 320x240") from None
    return CameraParams(width=w, height=h)


def main(argv: list[str] | None = None) -> int:
    """Run until SIGINT or SIGTERM. Exit 0 on a clean stop, 2 on a bad scene or option, 1 if it cannot start."""
    args = build_parser().parse_args(argv)
    setup_logging(args.log_level)
    if args.nice > 0:
        os.nice(args.nice)
    try:
        scene = load_scene(args.scene)
        robot = load_robot()
        mount = mount_error_of(args)
        config = StereoConfig(
            camera=camera_of(args.size), mount_error=mount, extrinsic=extrinsic_of(args.calibration, mount, robot)
        )
        listen = tuple(args.listen or ())
        connect = tuple(args.connect or (() if listen else (DEFAULT_ENDPOINT,)))
        service = PerceptionService(
            scene,
            config,
            ZenohConfig(mode=args.mode, listen=listen, connect=connect),
            args.robot,
            args.feed_every,
            robot,
        )
    except StepoptError as exc:
        log.error("bad configuration", extra={"fields": {"message": str(exc)}})
        return 2
    with stop_on_signals() as stop:
        try:
            service.start()
        except (ConnectionError, StepoptError) as exc:
            log.error("cannot start", extra={"fields": {"message": str(exc)}})
            service.stop()
            return 1
        stop.wait()
        log.info("stopping", extra={"fields": {"frames": service.frames, "dropped": service.dropped}})
        service.stop()
        return 0


if __name__ == "__main__":
    sys.exit(main())
