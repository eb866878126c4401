"""A synthetic-but-realistic recorded session, built with the real planner, pattern generator and converters.

Not a test module (no ``test_`` prefix): the ``test_record_*`` files import it.

The session is the paper's moved-bar experiment in small: ``models/scenes/sim_bar_moved.json``
planned by :class:`stepopt.planner.FootstepPlanner` (cold), the bar moved by 0.15 m at
12 s and the walk replanned with the steps lifted off by then committed, the walk's
CoM/ZMP from the real pattern generator at 50 Hz, plus what a plant and perception would
add (measured = planned + seeded noise): robot state, tf of every link, executed steps,
obstacles, perceived bar, camera images with tracked windows, and log records. One plan
request fails (a goal 20 m away: ``infeasible``) on its own client id.
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pinocchio as pin
import shapely
from shapely.geometry import MultiPoint, Point

from services.recording import error_reply_message, plan_reply_message, plan_request_message, protocol_schemas
from stepopt.errors import StepoptError
from stepopt.footsteps.step import Footstep
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Bar
from stepopt.planner import FootstepPlanner
from stepopt.planner.plan import Plan
from stepopt.record import topics as T
from stepopt.record.convert.balance import com_zmp_scene, measured_balance_entity, planned_balance_entity
from stepopt.record.convert.camera import compressed_image, tracked_windows
from stepopt.record.convert.footsteps import executed_step_scene, footsteps_scene
from stepopt.record.convert.obstacles import obstacles_scene
from stepopt.record.convert.perception import PerceivedObject, perceived_objects_message, perceived_scene
from stepopt.record.convert.plans import solve_stats_message
from stepopt.record.convert.robot import frame_transforms, link_frames, robot_links_scene
from stepopt.record.convert.state import Sole, executed_step_message, robot_state_message
from stepopt.record.loghandler import RecorderLogHandler
from stepopt.record.session import SessionInfo, planner_config_json
from stepopt.record.writer import Recorder
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene, StanceGoal, load_scene
from stepopt.walking import GaitParams, PatternGenerator, Stance, WalkTrajectory, run

ROOT = Path(__file__).resolve().parents[1]
SCENE = ROOT / "models" / "scenes" / "sim_bar_moved.json"
MOVE_AT = 12.0  # [s], as in sim_bar_moved.events.json
MOVE_DX = 0.15  # [m]
T0 = 1_700_000_000_000_000_000  # [ns] session clock origin


@dataclass(frozen=True)
class BuiltSession:
    """What went into the file, for the tests to compare with what comes out."""

    path: Path
    scene: Scene
    moved: Scene
    plans: tuple[Plan, ...]
    request_ids: tuple[str, ...]
    committed: int
    states: int
    duration: float


def _walk(scene: Scene, steps: tuple[Footstep, ...], dt: float) -> tuple[WalkTrajectory, np.ndarray]:
    start = Stance.of(scene.left, scene.right)
    pg = PatternGenerator(start, [f.to_json() for f in steps], GaitParams(dt=dt))
    return WalkTrajectory.from_samples(run(pg), pg), pg.schedule.touch_down.copy()


def _support(left: np.ndarray, right: np.ndarray, phase: int, scene: Scene) -> np.ndarray:
    """Convex hull of the soles in contact (phase 0 double, 1 left, 2 right support), counter-clockwise."""
    soles = [s for s, on in ((left, phase in (0, 1)), (right, phase in (0, 2))) if on]
    pts = np.vstack([FootSize().corners(np.array([p[0], p[1], p[3]])) for p in soles])
    hull = shapely.geometry.polygon.orient(MultiPoint([tuple(p) for p in pts]).convex_hull, 1.0)
    return np.asarray(hull.exterior.coords)[:-1]


def _camera_image(bar_x: float, robot_x: float) -> np.ndarray:
    """A 160×120 RGB picture of the floor with the bar as a horizontal band (nearer: lower)."""
    img = np.full((120, 160, 3), (170, 160, 140), np.uint8)
    row = int(np.clip(120 - 25 * (bar_x - robot_x), 5, 115))
    cv2.rectangle(img, (10, row - 3), (150, row + 3), (255, 128, 13), -1)
    return img


def build_session(path: Path, robot: Robot | None = None, state_dt: float = 0.02) -> BuiltSession:
    """Record the session to ``path`` (see the module docstring)."""
    robot = robot or load_robot()
    rng = np.random.default_rng(7)
    scene = load_scene(SCENE)
    planner = FootstepPlanner()
    info = SessionInfo.create(
        "hrp2like", {"planner": planner_config_json(planner.config), "scene": SCENE.name}, role="test", commit="0" * 40
    )

    def plan_call(
        rec: Recorder, t: int, sc: Scene, committed: list[Footstep], rid: str, client: str
    ) -> Plan | StepoptError:
        rec.log(T.PLAN_REQUEST, plan_request_message(sc, committed, rid, client_id=client), t)
        t_wall = time.perf_counter()
        try:
            outcome: Plan | StepoptError = planner.plan(sc, committed or None)
        except StepoptError as e:
            outcome = e
        wall_ms = (time.perf_counter() - t_wall) * 1e3
        built = outcome.stats.built if isinstance(outcome, Plan) else 0  # NLPs built during the call
        t_reply = t + int(wall_ms * 1e6)
        if isinstance(outcome, Plan):
            reply = plan_reply_message(outcome, rid, wall_ms)
            rec.log(T.PLAN_REPLY, reply, t_reply)
            rec.log(
                T.FOOTSTEPS, footsteps_scene(t_reply, outcome.footsteps, outcome.foot, outcome.committed, rid), t_reply
            )
        else:
            reply = error_reply_message(outcome, rid)
            rec.log(T.PLAN_REPLY, reply, t_reply)
        rec.log(T.SOLVE_STATS, solve_stats_message(t_reply, rid, reply, wall_ms, built), t_reply)
        return outcome

    bar = scene.obstacles[0]
    assert isinstance(bar, Bar)
    moved_bar = Bar(bar.x0 + MOVE_DX, bar.y0, bar.x1 + MOVE_DX, bar.y1, bar.radius)
    moved = scene.with_obstacles((moved_bar,))
    with Recorder(path, info, references=protocol_schemas()) as rec:
        handler = RecorderLogHandler(rec)
        log = logging.getLogger("stepopt.test.session")
        log.setLevel(logging.INFO)
        log.addHandler(handler)
        try:
            rec.log(T.OBSTACLES, obstacles_scene(T0, scene.obstacles), T0)
            visual = pin.buildGeomFromUrdf(robot.model, str(robot.config.urdf_path), pin.GeometryType.VISUAL)
            rec.log(T.ROBOT_LINKS, robot_links_scene(T0, robot.model, visual), T0)
            plan1 = plan_call(rec, T0, scene, [], "walk-1", "controller")
            assert isinstance(plan1, Plan)
            log.info("first plan: %d steps", len(plan1.footsteps))
            far = plan_call(rec, T0 + int(2e9), scene.with_goal(StanceGoal(20.0, 0.0, 0.0)), [], "probe-far", "probe")
            assert not isinstance(far, Plan)
            log.warning("probe: %s", far)
            _, touch1 = _walk(scene, plan1.footsteps, 0.02)
            lift1 = touch1 - GaitParams().step_period * (1.0 - GaitParams().double_support_fraction)
            k = int(np.sum(lift1 <= MOVE_AT))
            t_move = T0 + int(MOVE_AT * 1e9)
            rec.log(T.OBSTACLES, obstacles_scene(t_move, moved.obstacles), t_move)
            log.info("bar moved by %.2f m; replanning with %d steps committed", MOVE_DX, k)
            plan2 = plan_call(rec, t_move, moved, list(plan1.footsteps[:k]), "walk-2", "controller")
            assert isinstance(plan2, Plan)

            walk, touch = _walk(scene, plan2.footsteps, state_dt)
            rec.log(T.COM_ZMP, com_zmp_scene(planned_balance_entity(T0, walk.com, walk.zmp_ref)), T0)
            q0 = robot.standing_at(scene.left, scene.right)
            frames = link_frames(robot.model)
            data = robot.model.createData()
            mg = 9.81 * 58.0
            for i, t in enumerate(walk.t):
                t_ns = T0 + round(t * 1e9)
                com = walk.com[i] + rng.normal(0.0, 0.002, 3)
                zmp = walk.zmp_ref[i] + rng.normal(0.0, 0.008, 2)
                phase = int(walk.phase[i])
                support = _support(walk.left[i], walk.right[i], phase, scene)
                inside = shapely.contains(shapely.Polygon(support), Point(*zmp))
                q = q0.copy()
                q[:2] += com[:2] - walk.com[0, :2]
                soles = [
                    Sole(
                        float(s[0]),
                        float(s[1]),
                        float(s[2]),
                        float(s[3]),
                        on,
                        mg * (0.5 if phase == 0 else 1.0) if on else 0.0,
                    )
                    for s, on in ((walk.left[i], phase in (0, 1)), (walk.right[i], phase in (0, 2)))
                ]
                rec.log(
                    T.ROBOT_STATE,
                    robot_state_message(
                        t_ns,
                        t,
                        q,
                        robot.joint_names,
                        com,
                        walk.com[i],
                        zmp,
                        walk.zmp_ref[i],
                        soles[0],
                        soles[1],
                        support,
                        inside,
                    ),
                    t_ns,
                )
                if i % 2 == 0:
                    pin.framesForwardKinematics(robot.model, data, q)
                    rec.log(T.TF, frame_transforms(t_ns, robot.model, data, frames), t_ns)
                    rec.log(T.COM_ZMP, com_zmp_scene(measured_balance_entity(t_ns, com, zmp, support)), t_ns)
            for j, step in enumerate(plan2.footsteps):
                t_land = float(touch[j]) + 0.1
                t_ns = T0 + int(t_land * 1e9)
                measured = step.pose + rng.normal(0.0, 0.003, 3) * np.array([1.0, 1.0, 0.3])
                rec.log(T.EXECUTED_STEPS, executed_step_message(t_ns, t_land, j, step, measured), t_ns)
                rec.log(T.EXECUTED, executed_step_scene(t_ns, j, step.side, measured, plan2.foot), t_ns)
            duration = float(walk.t[-1])
            for t in np.arange(0.0, duration, 0.1):
                t_ns = T0 + round(t * 1e9)
                truth = (moved_bar if t >= MOVE_AT + 0.3 else bar).pose
                xy = truth[:2] + rng.normal(0.0, 0.005, 2)
                obj = PerceivedObject(
                    "bar-0",
                    "bar",
                    (float(xy[0]), float(xy[1]), bar.radius),
                    float(truth[2] + rng.normal(0.0, 0.01)),
                    obstacle=0,
                    confidence=0.9,
                )
                rec.log(T.PERCEIVED, perceived_objects_message(t_ns, t, [obj]), t_ns)
                rec.log(T.PERCEIVED_VIZ, perceived_scene(t_ns, [obj]), t_ns)
                if round(t * 10) % 5 == 0:
                    img = _camera_image(float(xy[0]), float(np.interp(t, walk.t, walk.com[:, 0])))
                    rec.log(T.CAMERA_LEFT, compressed_image(t_ns, img, robot.config.left_camera), t_ns)
                    rec.log(T.CAMERA_RIGHT, compressed_image(t_ns, img, robot.config.right_camera, fmt="png"), t_ns)
                    rows = np.where(img[:, 80, 0] == 255)[0]
                    rec.log(
                        T.CAMERA_LEFT_ANNOTATIONS,
                        tracked_windows(t_ns, [(10.0, float(rows.min()), 140.0, float(np.ptp(rows) + 1))], ["bar"]),
                        t_ns,
                    )
            log.info("walk over after %.1f s", duration)
        finally:
            log.removeHandler(handler)
    return BuiltSession(path, scene, moved, (plan1, plan2), ("walk-1", "probe-far", "walk-2"), k, len(walk.t), duration)


def step_heading_error(plan: Plan) -> float:
    """Largest |θ| of a plan's steps [rad] (used to sanity-check a read-back plan)."""
    return max(abs(math.remainder(f.theta, 2 * math.pi)) for f in plan.footsteps)
