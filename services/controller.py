"""``stepopt serve controller``: the walking controller and its PyBullet simulation, on Zenoh.

The process opens its own Zenoh session (peer on loopback by default), waits
for the planner's liveliness token ``stepopt/alive/planner``, asks
``stepopt/plan`` for a plan of the scene, and walks it in PyBullet (DIRECT, or
``--gui``): the walking loop (:mod:`stepopt.loop`) joined to the PyBullet plant by
:class:`stepopt.sim.runner.Simulation`:

- plan requests carry the committed steps (those that have lifted off) and run
  in a background thread, so the control loop never waits for the planner;
- plans published on ``stepopt/plan/current`` (e.g. answering a perception
  target) are followed as well; a plan that would change a started step is
  rejected and replanning is requested with the current committed steps;
- ``stepopt/robot/state`` gets a JSON message every ``--state-period`` control
  cycles: ``{"version", "t", "base": {"position", "orientation"}, "joints":
  {"names", "positions"}, "phase", "step_index", "com", "zmp", "fell"}``
  (lengths [m], angles [rad], quaternion xyzw, time [s] of the simulation);
- scripted events (``--script EVENTS.json``) move obstacles or the goal;
- hand goals: the ball is a PyBullet body, the goal follows its measured place, the
  planner service answers with whole-body plans and the reach is
  :class:`stepopt.loop.grasp.GraspPhase`;
- with ``--perception stereo`` the bar and the ball are seen by the perception service
  (``stepopt serve perception``, waited for by its liveliness token): every 1/rate s of
  simulation time the true world goes out on ``stepopt/sim/world`` (the simulated camera's
  input) and the robot state of that cycle on ``stepopt/robot/state``; the estimates come
  back on ``stepopt/perception/objects`` (:class:`ZenohPerceptionLink`) and reach the
  planner through the loop's scene (:mod:`stepopt.loop.perceived`);
- the summary (:class:`stepopt.loop.summary.Summary`) is printed on stdout at
  the end and written with ``--json FILE``.
"""

from __future__ import annotations

import argparse
import contextlib
import sys
import threading
from collections.abc import Sequence
from typing import Any

import zenoh

from services.protocol import Keys, encode
from services.zenoh_session import DEFAULT_ENDPOINT, ZenohConfig, open_session
from stepopt.errors import SceneError, StepoptError
from stepopt.footsteps.step import Footstep
from stepopt.loop import Observation, PlanUpdate
from stepopt.loop.events import load_events
from stepopt.perception.errors import PerceptionError
from stepopt.perception.pipeline import PerceptionResult
from stepopt.planner.plan import Plan
from stepopt.robot import Robot
from stepopt.scene import Scene, load_scene
from stepopt.sim.perception_link import FrameRequest, perceives
from stepopt.sim.runner import CycleCallback, SimConfig, Simulation

STATE_VERSION = 1
_JSON = zenoh.Encoding.APPLICATION_JSON


class ZenohPlanSource:
    """Plans from the planner service: requests on ``stepopt/plan``, updates on ``stepopt/plan/current``.

    Args:
        client: A :class:`services.client.PlannerClient`.
        timeout: Wall time a request may take [s].
        follow_current: Also apply the plans published on ``stepopt/plan/current``.
    """

    def __init__(self, client: Any, timeout: float = 5.0, follow_current: bool = True) -> None:
        self.client = client
        self.timeout = timeout
        self._cv = threading.Condition()
        self._queue: list[PlanUpdate] = []
        self._latest: tuple[Scene, list[Footstep]] | None = None
        self._stop = False
        self._thread = threading.Thread(target=self._worker, name="plan-requests", daemon=True)
        self._thread.start()
        if follow_current:
            client.subscribe_plans(self._on_current)

    def _push(self, u: PlanUpdate) -> None:
        with self._cv:
            self._queue.append(u)
            self._cv.notify_all()

    def _push_plan(self, obj: dict[str, Any]) -> None:
        """A plan from the wire, typed (a malformed one is an error update, not a crash)."""
        try:
            self._push(PlanUpdate(plan=Plan.from_json(obj)))
        except SceneError as exc:
            self._push(PlanUpdate(error=f"malformed plan from the service: {exc}"))

    def _on_current(self, update: dict[str, Any]) -> None:
        if "plan" in update:
            self._push_plan(update["plan"])

    def request(self, scene: Scene, committed: Sequence[Footstep]) -> None:
        """Hand the request to the worker thread; a newer request replaces one not sent yet."""
        with self._cv:
            self._latest = (scene, list(committed))
            self._cv.notify()

    def _worker(self) -> None:
        from services.client import ServiceError

        while True:
            with self._cv:
                self._cv.wait_for(lambda: self._stop or self._latest is not None)
                if self._stop:
                    return
                job, self._latest = self._latest, None
            scene, committed = job  # type: ignore[misc]
            try:
                plan = self.client.plan(scene.to_json(), committed=committed, timeout=self.timeout)
                self._push_plan(plan)
            except ServiceError as exc:
                self._push(PlanUpdate(error=str(exc)))

    def poll(self) -> list[PlanUpdate]:
        with self._cv:
            out, self._queue = self._queue, []
        return out

    def wait(self, timeout: float) -> bool:
        """Block until an update can be polled, at most ``timeout`` [s]."""
        with self._cv:
            return self._cv.wait_for(lambda: bool(self._queue), timeout)

    def close(self) -> None:
        with self._cv:
            self._stop = True
            self._cv.notify()
        self._thread.join(timeout=self.timeout)


class ZenohPerceptionLink:
    """Frames from the perception service: the world's truth out on ``sim/world``, estimates in on
    ``perception/objects`` (a :class:`~stepopt.sim.perception_link.PerceptionLink`).

    Args:
        session: An open Zenoh session.
        keys: The perception keys (:class:`services.perception.PerceptionKeys`).
    """

    def __init__(self, session: zenoh.Session, keys: Any) -> None:
        self.keys = keys
        self._lock = threading.Lock()
        self._done: list[PerceptionResult] = []
        self.errors: list[str] = []
        self.dropped = 0
        self.extrinsic: Any = None  # what the service reports of the extrinsic it uses
        self.render_ms: list[float] = []
        self.cpu_ms: list[float] = []
        self._pub = session.declare_publisher(keys.sim_world, encoding=_JSON)
        self._sub = session.declare_subscriber(keys.objects, self._on_objects)

    def _on_objects(self, sample: zenoh.Sample) -> None:
        import json

        try:
            msg = json.loads(sample.payload.to_bytes())
            result = PerceptionResult.from_json(msg.get("result"), "perception/objects.result")
        except (json.JSONDecodeError, PerceptionError, AttributeError) as exc:
            with self._lock:
                self.errors.append(str(exc))
            return
        with self._lock:
            self._done.append(result)
            self.dropped = int(msg.get("dropped", self.dropped))
            self.extrinsic = msg.get("extrinsic", self.extrinsic)
            for key, into in (("render_ms", self.render_ms), ("cpu_ms", self.cpu_ms)):
                if isinstance(msg.get(key), (int, float)):
                    into.append(float(msg[key]))

    def request(self, frame: FrameRequest) -> None:
        """Publish the frame's true world (the robot state of the cycle goes out on ``robot/state``)."""
        self._pub.put(encode({"version": 1, **frame.truth.to_json()}))

    def poll(self) -> list[PerceptionResult]:
        with self._lock:
            out, self._done = self._done, []
        return out

    def close(self) -> None:
        self._sub.undeclare()
        self._pub.undeclare()


def state_message(sim: Simulation, m: Observation) -> dict[str, Any]:
    """The ``stepopt/robot/state`` message of one cycle (all from the simulation)."""
    loop = sim.loop
    s = loop.sample
    assert s is not None
    return {
        "version": STATE_VERSION,
        "t": m.t,
        "base": {"position": m.q[:3].tolist(), "orientation": m.q[3:7].tolist()},
        "joints": {"names": list(loop.robot.joint_names), "positions": m.q[7:].tolist()},
        "phase": getattr(s.phase, "value", str(s.phase)),
        "step_index": int(s.step_index),
        "com": m.com.tolist(),
        "zmp": None if m.zmp is None else m.zmp.tolist(),
        "fell": m.fell,
    }


def build_parser() -> argparse.ArgumentParser:
    from services.commands.common import add_robot_option
    from services.commands.output import Exit, Parser, add_output_options, epilog
    from services.commands.query import add_prefix_option

    p = Parser(
        prog="stepopt serve controller",
        description=(__doc__ or "").split("\n\n")[0] + " Waits for the "
        "planner's liveliness token, walks the scene with plans from the service, prints a one-line summary.",
        epilog=epilog(
            Exit.INFEASIBLE,
            Exit.INVALID,
            Exit.UNAVAILABLE,
            Exit.NO_DISPLAY,
            Exit.SIMULATION,
            extra="example:\n  stepopt serve planner &\n  stepopt serve controller "
            "models/scenes/sim_holes.json --state-period 10",
        ),
    )
    p.add_argument("scene", metavar="SCENE.json", help="scene to walk (format v1, docs/scene.md)")
    p.add_argument("--script", metavar="EVENTS.json", help="scripted scene changes (docs/simulation.md)")
    add_output_options(p, "summary")
    p.add_argument("--gui", action="store_true", help="PyBullet GUI (needs a display) instead of DIRECT")
    add_robot_option(p)
    add_prefix_option(p)
    p.add_argument(
        "--connect",
        metavar="EP",
        action="append",
        help=f"endpoint of the planner or router (default {DEFAULT_ENDPOINT})",
    )
    p.add_argument("--mode", choices=("peer", "client"), default="peer", help="Zenoh mode (default peer)")
    p.add_argument(
        "--timeout",
        type=float,
        default=10.0,
        metavar="S",
        help="wait at most S seconds for the planner and each reply (default 10)",
    )
    p.add_argument(
        "--state-period",
        type=int,
        default=1,
        metavar="N",
        help="publish stepopt/robot/state every N control cycles (default 1: 200 Hz)",
    )
    p.add_argument("--max-time", type=float, default=None, metavar="S", help="stop after S simulated seconds")
    p.add_argument("--no-follow", action="store_true", help="ignore plans published on stepopt/plan/current")
    p.add_argument(
        "--perception",
        choices=("stereo", "truth"),
        default="truth",
        help="see the bar and the ball through `stepopt serve perception SCENE.json` (stereo), or tell "
        "the loop the ground truth (default)",
    )
    p.add_argument(
        "--camera-rate",
        type=float,
        default=5.0,
        metavar="HZ",
        help="frames asked of the perception service per simulated second (default 5)",
    )
    from services.recording import add_record_option

    add_record_option(
        p,
        "robot state, tf, CoM/ZMP, obstacles, landed steps, log; on the wall clock (the planner "
        "records its queries with `serve planner --record`)",
    )
    from services.recording import add_live_options

    add_live_options(p)
    return p


def _stats(values: list[float]) -> dict[str, float] | None:
    """Median, p99, max and count of ``values`` [ms] (``None`` when empty)."""
    if not values:
        return None
    import numpy as np

    a = np.asarray(values)
    return {
        "median": float(np.median(a)),
        "p99": float(np.percentile(a, 99)),
        "max": float(a.max()),
        "count": int(a.size),
    }


def wait_alive(session: zenoh.Session, key: str, timeout: float) -> bool:
    """Whether the liveliness token ``key`` is seen within ``timeout`` [s] (waited on, not slept)."""
    seen = threading.Event()
    sub = session.liveliness().declare_subscriber(key, lambda sample: seen.set(), history=True)
    try:
        return seen.wait(timeout)
    finally:
        sub.undeclare()


def run(
    scene_path: str,
    script: str | None,
    config: SimConfig,
    zenoh_config: ZenohConfig,
    robot: str | None = None,
    timeout: float = 10.0,
    state_period: int = 1,
    gui: bool = False,
    follow_current: bool = True,
    robot_model: Robot | None = None,
    scene: Scene | None = None,
    on_cycle: CycleCallback | None = None,
) -> dict[str, Any]:
    """Walk ``scene_path`` with plans from the service; return the summary JSON.

    Args:
        robot: Zenoh key prefix (``stepopt/<robot>/...``), not a robot model.
        robot_model: The robot walked (default: the bundled model).
        scene: The scene of ``scene_path`` already loaded (e.g. with a robot's sole).
        on_cycle: Also called after every control cycle (progress, video).

    With ``config.perception`` the bar and the ball come from the perception service.

    Raises:
        SceneError: invalid scene or events; InfeasibleError: no first plan;
        StepoptError: the planner (or perception) service is not reachable.
    """
    from services.client import PlannerClient
    from services.perception import PerceptionKeys

    scene = scene if scene is not None else load_scene(scene_path)
    events = load_events(script, scene) if script else ()
    keys = Keys(robot)
    session = open_session(zenoh_config)
    try:
        client = PlannerClient(session=session, robot=robot)
        if not client.wait_ready(timeout):
            raise StepoptError(
                f"no planner service alive on {keys.alive('planner')} after {timeout:g} s; "
                "start `stepopt serve planner` or check --connect/--robot"
            )
        link = None
        if config.perception is not None and perceives(scene):
            pkeys = PerceptionKeys(keys)
            if not wait_alive(session, pkeys.alive, timeout):
                raise StepoptError(
                    f"no perception service alive on {pkeys.alive} after {timeout:g} s; "
                    "start `stepopt serve perception SCENE.json` or use --perception truth"
                )
            link = ZenohPerceptionLink(session, pkeys)
        elif config.perception is not None:
            from dataclasses import replace

            config = replace(config, perception=None)  # nothing to perceive: the ground truth
        source = ZenohPlanSource(client, timeout=timeout, follow_current=follow_current)
        pub = session.declare_publisher(keys.robot_state, encoding=_JSON)
        counter = [0]

        def publish(sim: Simulation, m: Observation) -> None:
            counter[0] += 1
            if counter[0] % state_period == 0 or sim.frame_requested_at == m.t:  # a frame needs its state
                pub.put(encode(state_message(sim, m)))
            if on_cycle is not None:
                on_cycle(sim, m)

        try:
            sim = Simulation(
                scene,
                source,
                events,
                config,
                robot=robot_model,
                gui=gui,
                on_cycle=publish,
                plan_timeout=timeout,
                perception=link,
            )
            summary = sim.run().to_json()
            if link is not None and summary.get("perception") is not None:
                if config.perception is not None and config.perception.extrinsic is None:  # `serve controller`
                    summary["calibration"] = {"perception_service": link.extrinsic}  # what the service uses
                summary["perception"]["service"] = {
                    "frames_dropped": link.dropped,
                    "extrinsic": link.extrinsic,
                    "malformed_messages": len(link.errors),
                    "render_ms": _stats(link.render_ms),
                    "cpu_ms_per_frame": _stats(link.cpu_ms),
                }
        finally:
            source.close()
            pub.undeclare()
            client.close()
        return summary
    finally:
        session.close()


def main(argv: list[str] | None = None) -> int:
    """Exit 0 after a run (the summary says whether the robot fell), 2 invalid scene or events,
    1 infeasible first plan, 3 planner unreachable, 5 --gui without a display."""
    from services.commands.output import guarded

    return guarded(lambda: _main(build_parser().parse_args(argv)))


def _main(args: argparse.Namespace) -> int:
    from services.commands.common import (
        check_display,
        import_pybullet_quietly,
        load_robot_option,
        read_scene,
        stdout_to_stderr,
    )
    from services.commands.output import emit
    from services.commands.query import prefix_of
    from services.commands.simulate import summary_line

    if args.gui:
        check_display()
    import_pybullet_quietly()
    robot = load_robot_option(args.robot_config)
    scene = read_scene(args.scene, robot)
    config = SimConfig() if args.max_time is None else SimConfig(max_time=args.max_time)
    if args.perception == "stereo":  # the service renders and holds the extrinsic; this side asks and listens
        from dataclasses import replace

        from stepopt.sim.cameras import CameraParams
        from stepopt.sim.perception_link import StereoConfig

        config = replace(config, perception=StereoConfig(camera=CameraParams(rate=args.camera_rate)))
    zc = ZenohConfig(mode=args.mode, connect=tuple(args.connect or (DEFAULT_ENDPOINT,)))
    from services.recording import open_live
    from services.walk_recording import controller_recording

    live = open_live(args)
    if live is not None:
        print(f"live view on {live.url} (foxglove.sdk.v1)", file=sys.stderr, flush=True)
    with (
        stdout_to_stderr() if args.gui else contextlib.nullcontext(),
        controller_recording(args.record, scene, robot, live=live) as recording,
    ):
        summary = run(
            args.scene,
            args.script,
            config,
            zc,
            robot=prefix_of(args),
            timeout=args.timeout,
            state_period=max(args.state_period, 1),
            gui=args.gui,
            follow_current=not args.no_follow,
            robot_model=robot,
            scene=scene,
            on_cycle=recording,
        )
    emit(summary_line(args.scene, summary, config.max_time), summary, args)
    return 0


if __name__ == "__main__":
    sys.exit(main())
