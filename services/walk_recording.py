"""``stepopt simulate --record FILE.mcap``: one session file for a simulated walk and its planner.

The session's clock is the walk's: ``t0 + t`` [ns] (``t0`` the wall time at the start, ``t``
the simulated time), so the file plays at the walk's speed whatever the real-time factor.

- The controller's topics come from :class:`stepopt.record.simulation.WalkRecording`, called
  after every control cycle (``on_cycle``).
- In process (``--inprocess``) the planner is a :class:`~services.recording.RecordingPlanner`
  on the same recorder: a request is stamped with the walk time at which the loop asked for
  it, its reply that plus the solve's wall time.
- With the planner service (the default), the child service records its own queries
  (``serve planner --record``, to a side file next to the session); when the walk is over
  and the child stopped, its plan topics are merged into the session, each wall-clock time
  mapped onto the walk's clock by the (wall time, walk time) pairs of the control cycles
  (:class:`~services.recording.TimeMap`), and the side file is removed. A run killed before
  the merge leaves the side file (``<session>.planner.mcap``) beside the session.

:func:`controller_recording` is the recording of the Zenoh controller alone (``stepopt serve
controller --record``), on the wall clock, beside the planner service's own file.
"""

from __future__ import annotations

import time
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from pathlib import Path
from types import TracebackType
from typing import Any

from services.recording import (
    CONTROLLER_TOPICS,
    PLANNER_TOPICS,
    PlannerRecording,
    RecordingPlanner,
    TimeMap,
    merge_session,
    open_recording,
    record_path,
    robot_name,
    session_config,
)
from stepopt.record import topics as T
from stepopt.record.errors import RecordingError
from stepopt.record.perception import CameraRecording
from stepopt.record.simulation import WalkRecording, WalkRecordingParams
from stepopt.record.writer import Recorder

CAMERA_TOPICS = (T.CAMERA_LEFT, T.CAMERA_RIGHT, T.CAMERA_LEFT_ANNOTATIONS, T.PERCEIVED, T.PERCEIVED_VIZ)


class SimulateRecording:
    """The recording of one ``stepopt simulate`` run (module docstring). A context manager.

    Args:
        path: The session file.
        config: Its ``config.json`` (:func:`services.recording.session_config`).
        robot: Robot name of the metadata.
        params: What the walk recording keeps.
        urdf: The robot's URDF, attached to the file as ``robot.urdf`` when given.
        cameras: Also record the head cameras and what perception sees, at this rate [Hz]
            (:class:`stepopt.record.perception.CameraRecording`: images and windows; the estimates are the
            closed loop's own when it perceives, the recording's pipeline's when it is told the truth).
        live: Also stream every message to this live view (:class:`stepopt.record.live.LiveSink`), closed
            with the recording. The planner child's messages, merged at the end, are not streamed (their
            times are in the past by then): with the planner service the live view shows the controller's
            topics; ``--inprocess`` shows the plans too.

    Attributes:
        recorder: The open recorder (inside the ``with`` block).
        walk: The controller's recording (``on_cycle``).
        planner_side: Where the planner service child records (:meth:`child_args`).
        merged: Planner messages merged from the child's file at the end.
    """

    def __init__(
        self,
        path: Path,
        config: Mapping[str, Any],
        robot: str = "hrp2like",
        params: WalkRecordingParams = WalkRecordingParams(),
        urdf: Path | None = None,
        cameras: float | None = None,
        live: Any = None,
    ) -> None:
        self.path = path
        self.live = live
        self.config = config
        self.robot = robot
        self.params = params
        self.urdf = urdf
        self.cameras_hz = cameras
        self.cameras: CameraRecording | None = None
        self.t0_ns = time.time_ns()
        self._walk_t = 0.0
        self.times = TimeMap(self.t0_ns)
        self.planner_side = path.with_name(path.stem + ".planner.mcap")
        self.merged = 0
        self._context: Any = None
        self.recorder: Recorder | None = None
        self.walk: WalkRecording | None = None
        self._planner: PlannerRecording | None = None

    def clock(self) -> int:
        """The session clock [ns]: ``t0`` + the walk time of the last control cycle."""
        return self.t0_ns + round(self._walk_t * 1e9)

    def __enter__(self) -> SimulateRecording:
        try:
            return self._enter()
        except BaseException:
            if self.live is not None:
                self.live.close()
            raise

    def _enter(self) -> SimulateRecording:
        self._context = open_recording(
            self.path,
            "simulate",
            self.config,
            robot=self.robot,
            clock=self.clock,
            topics=PLANNER_TOPICS + CONTROLLER_TOPICS,
            live=self.live,
        )
        self.recorder = self._context.__enter__()
        if self.urdf is not None:
            self.recorder.attach("robot.urdf", "application/xml", self.urdf.read_bytes(), self.t0_ns)
        self.walk = WalkRecording(self.recorder, self.walk_ns, self.params)
        if self.cameras_hz is not None:
            self.recorder.prepare(CAMERA_TOPICS)
            self.cameras = CameraRecording(self.recorder, self.walk_ns, self.cameras_hz)
        return self

    def walk_ns(self, t: float) -> int:
        """Walk time ``t`` [s] on the session clock [ns]."""
        return self.t0_ns + round(t * 1e9)

    def on_cycle(self, sim: Any, obs: Any) -> None:
        """After every control cycle: the walk clock, its wall-time pair, the controller's topics."""
        self._walk_t = float(obs.t)
        self.times.add(time.time_ns(), self._walk_t)
        assert self.walk is not None
        self.walk(sim, obs)
        if self.cameras is not None:
            self.cameras(sim, obs)

    def planner(self, inner: Any, client_id: str = "simulate") -> RecordingPlanner:
        """``inner`` (a :class:`~stepopt.planning.GoalPlanner`) with its calls recorded in this session."""
        assert self.recorder is not None
        if self._planner is None:
            self._planner = PlannerRecording(self.recorder, id_prefix="simulate")
        return RecordingPlanner(inner, self._planner, client_id)

    def child_args(self) -> list[str]:
        """Arguments for the planner service child: record to :attr:`planner_side`."""
        return ["--record", str(self.planner_side)]

    def __exit__(
        self, exc_type: type[BaseException] | None, exc: BaseException | None, tb: TracebackType | None
    ) -> None:
        try:
            if self.recorder is not None:
                self.recorder.live = None  # the merged planner messages are the past: not streamed
            if self.planner_side.exists() and self.recorder is not None:
                try:
                    self.merged = merge_session(self.planner_side, self.recorder, self.times)
                except RecordingError:
                    if exc is None:
                        raise
                else:
                    self.planner_side.unlink()
        finally:
            try:
                self._context.__exit__(exc_type, exc, tb)
            finally:
                if self.live is not None:
                    self.live.close()

    @property
    def cost_s(self) -> float:
        """Wall time the control loop's thread spent recording [s] (the cameras' rendering not included)."""
        walk = self.walk.seconds if self.walk is not None else 0.0
        return walk + (self._planner.seconds if self._planner is not None else 0.0)


@contextmanager
def controller_recording(
    path: str | Path | None,
    scene: Any,
    robot: Any = None,
    params: WalkRecordingParams = WalkRecordingParams(),
    live: Any = None,
) -> Iterator[WalkRecording | None]:
    """The recording of ``stepopt serve controller --record FILE``: the controller's topics on the wall clock.

    Yields the ``on_cycle`` callback to give :func:`services.controller.run` (``None`` without a path). The
    planner service records its queries in its own file (``serve planner --record``); both use the wall clock,
    so the two files open side by side in Foxglove (several files at once) on one time line. ``live``
    (:func:`services.recording.open_live`) also gets every message, and is closed with the recording.

    Raises:
        RecordingError: the file cannot be created.
    """
    try:
        with _controller_recording(path, scene, robot, params, live) as recording:
            yield recording
    finally:
        if live is not None:
            live.close()


@contextmanager
def _controller_recording(
    path: str | Path | None, scene: Any, robot: Any, params: WalkRecordingParams, live: Any
) -> Iterator[WalkRecording | None]:
    if path is None:
        yield None
        return
    target = record_path(str(path))
    assert target is not None
    config = session_config(scene=scene.to_json(), controller={"scene": scene.to_json()})
    with open_recording(
        target, "controller", config, robot=robot_name(robot), topics=CONTROLLER_TOPICS, live=live
    ) as rec:
        yield WalkRecording(rec, lambda t: rec.now(), params)


__all__ = ["SimulateRecording", "controller_recording"]
