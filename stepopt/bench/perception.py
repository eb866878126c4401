"""Perception benchmarks: accuracy of the bar and ball estimates, pipeline and render times, calibration.

Run (figures in docs/perception.md)::

    nice -n 10 python -m stepopt.bench.perception --json perception_bench.json

Scenes: the robot stands at the origin in its reference posture; the object
is placed at a known distance and the neck aims the left camera at it
(:meth:`~stepopt.perception.camera_pose.CameraPoseModel.look_at`). The camera
pose handed to perception is the *model's* (Pinocchio FK of the joints with the
extrinsic in use), not the renderer's: with no mount error the two agree, so
these figures are the stereo pipeline's own.
"""

from __future__ import annotations

import argparse
import json
import math
import os
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np
import pinocchio as pin
import pybullet as pb
from numpy.typing import NDArray

from stepopt.bench.machine import cpu_name
from stepopt.geometry.obstacles import Bar
from stepopt.perception.camera_pose import CameraPoseModel
from stepopt.perception.errors import CalibrationError
from stepopt.perception.estimates import ExtrinsicSigma
from stepopt.perception.extrinsic import Extrinsic
from stepopt.perception.pipeline import BallTarget, BarTarget, Perception, PerceptionParams
from stepopt.perception.tracking import ColourModel
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene, parse_scene
from stepopt.sim.calibration import CalibrationRunParams, calibrate_in_simulation
from stepopt.sim.cameras import CameraParams, HeadStereoCamera, MountError
from stepopt.sim.world import BALL_RGBA, BAR_RGBA, World, WorldParams, build_world

START = {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}}
TABLE_HEIGHT = 0.75
"""[m] Top of the benchmark's table."""


def scene_with(obstacles: Sequence[dict[str, Any]], ball: Sequence[float] | NDArray[np.float64] | None = None) -> Scene:
    """A scene starting at the origin with ``obstacles`` (JSON dicts) and, if given, a ball (hand goal) at ``ball``."""
    goal: dict[str, Any] = (
        {"hand": [float(v) for v in ball], "side": "right"} if ball is not None else {"x": 0.5, "y": 0.0, "theta": 0.0}
    )
    return parse_scene({"version": 1, "start": START, "goal": goal, "obstacles": list(obstacles)})


def bar_json(x: float, y: float, yaw: float, length: float = 2.0, radius: float = 0.03) -> dict[str, Any]:
    """A bar of the scene format, centred at ``(x, y)`` [m] along ``yaw`` [rad]."""
    c, s = 0.5 * length * math.cos(yaw), 0.5 * length * math.sin(yaw)
    return {"type": "bar", "x0": x - c, "y0": y - s, "x1": x + c, "y1": y + s, "radius": radius}


def table_json(x: float, y: float, sx: float = 0.6, sy: float = 1.0) -> dict[str, Any]:
    """A table (box) of top ``TABLE_HEIGHT`` centred at ``(x, y)`` [m]."""
    return {"type": "box", "x": x, "y": y, "z": 0.5 * TABLE_HEIGHT, "sx": sx, "sy": sy, "sz": TABLE_HEIGHT}


@dataclass
class View:
    """A world, its head cameras, the robot's configuration and the camera model perception uses."""

    world: World
    camera: HeadStereoCamera
    q: NDArray[np.float64]
    pose_model: CameraPoseModel

    def aim(self, point: NDArray[np.float64]) -> None:
        """Turn the neck so that the left camera looks at ``point`` (world), and teleport the robot there."""
        self.q = self.pose_model.look_at(self.q, point)
        self.world.set_configuration(self.q)

    def camera_pose(self) -> pin.SE3:
        """The left camera's pose from the model (FK of ``q`` and the extrinsic), what perception is given."""
        return self.pose_model.camera_pose(self.q)

    def close(self) -> None:
        self.world.close()


def make_view(
    robot: Robot,
    scene: Scene,
    camera: CameraParams,
    textured: bool = True,
    mount_error: MountError = MountError(),
    extrinsic: Extrinsic | None = None,
) -> View:
    """Build the world of ``scene`` with the robot at its start and the head cameras.

    Perception's camera model uses ``extrinsic`` (default: the URDF's mount, taken as exact: zero sigma).
    """
    world = build_world(scene, robot, WorldParams(textured=textured))
    cam = HeadStereoCamera(world, camera, mount_error)
    q = robot.standing_at(scene.left, scene.right)
    world.set_configuration(q)
    ext = Extrinsic.nominal(robot, camera.head_frame, sigma=ExtrinsicSigma()) if extrinsic is None else extrinsic
    return View(world, cam, q, CameraPoseModel(robot, ext))


def bar_perception(view: View, radius: float, params: PerceptionParams = PerceptionParams()) -> Perception:
    """A perception of the bar (colour model from the nominal bar colour)."""
    return Perception(
        view.camera.rig,
        params,
        bar=BarTarget(ColourModel.from_rgb(BAR_RGBA), radius),
        extrinsic_sigma=view.pose_model.extrinsic.sigma,
    )


def ball_perception(view: View, radius: float, params: PerceptionParams = PerceptionParams()) -> Perception:
    """A perception of the ball (colour model from the nominal ball colour)."""
    return Perception(
        view.camera.rig,
        params,
        ball=BallTarget(ColourModel.from_rgb(BALL_RGBA), radius),
        extrinsic_sigma=view.pose_model.extrinsic.sigma,
    )


def bar_errors(est_point: NDArray[np.float64], est_yaw: float, bar: Bar) -> tuple[float, float]:
    """``(|offset| [m], |yaw error| [rad])`` of an estimated axis line against the true ``bar``."""
    x, y, yaw = bar.pose
    n = np.array([-math.sin(est_yaw), math.cos(est_yaw)])
    return abs(float((np.array([x, y]) - est_point) @ n)), abs(math.remainder(est_yaw - float(yaw), math.pi))


BAR_PLACEMENTS = ((0.0, 90.0), (0.15, 75.0), (-0.15, 105.0), (0.3, 90.0))
"""(lateral offset [m], yaw [deg]) of the bars of :func:`bench_bar`: across the path, and turned by ±15°."""


def bench_bar(
    robot: Robot,
    distances: Sequence[float] = (1.0, 1.5, 2.0, 3.0),
    camera: CameraParams | None = None,
    placements: Sequence[tuple[float, float]] = BAR_PLACEMENTS,
    radius: float = 0.03,
    params: PerceptionParams = PerceptionParams(),
    mount_error: MountError = MountError(),
    extrinsic: Extrinsic | None = None,
) -> list[dict[str, Any]]:
    """Bar axis error and yaw error at each horizontal distance [m] from the left camera, for each placement.

    The cameras render with ``mount_error``; perception uses ``extrinsic`` (default: the URDF's, exact).
    """
    camera = CameraParams.accuracy() if camera is None else camera
    rows = []
    for D in distances:
        for lateral, yaw_deg in placements:
            yaw = math.radians(yaw_deg)
            probe = make_view(robot, scene_with([]), camera)  # the camera's ground position at the start
            c = probe.camera_pose().translation
            probe.close()
            # Bar axis at horizontal distance D ahead of the camera, its centre shifted by ``lateral`` along it.
            n = np.array([math.sin(yaw), -math.cos(yaw)])  # the axis' normal pointing forward (+x)
            foot = c[:2] + D * n
            centre = foot + lateral * np.array([math.cos(yaw), math.sin(yaw)])
            scene = scene_with([bar_json(float(centre[0]), float(centre[1]), yaw, radius=radius)])
            view = make_view(robot, scene, camera, mount_error=mount_error, extrinsic=extrinsic)
            bar = scene.obstacles[0]
            assert isinstance(bar, Bar)
            view.aim(np.array([foot[0], foot[1], radius]))
            per = bar_perception(view, radius, params)
            r = view.camera.render()
            res = per.process(r.images, view.camera_pose())
            est = res.bar
            row: dict[str, Any] = {
                "distance_m": D,
                "lateral_m": lateral,
                "yaw_deg": yaw_deg,
                "status": est.status.value if est else "none",
            }
            if est is not None and est.point is not None and est.yaw is not None:
                assert est.height is not None  # fitted with the point and the yaw
                off, dyaw = bar_errors(est.point, est.yaw, bar)
                row.update(
                    {
                        "offset_error_mm": 1e3 * off,
                        "yaw_error_deg": math.degrees(dyaw),
                        "height_error_mm": 1e3 * (float(est.height) - radius),
                        "sigma_offset_mm": 1e3 * est.sigma_offset,
                        "sigma_yaw_deg": math.degrees(est.sigma_yaw),
                        "points": est.points,
                        "range_m": est.range,
                    }
                )
            rows.append(row)
            view.close()
    return rows


def bench_ball(
    robot: Robot,
    ranges: Sequence[float] = (0.7, 0.8, 0.9, 1.0),
    camera: CameraParams | None = None,
    laterals: Sequence[float] = (-0.1, 0.0, 0.1),
    radius: float = 0.05,
    textured: bool = True,
    params: PerceptionParams = PerceptionParams(),
    mount_error: MountError = MountError(),
    extrinsic: Extrinsic | None = None,
) -> list[dict[str, Any]]:
    """Ball centre error of both estimators, the ball on a table at each range [m] from the left camera.

    The cameras render with ``mount_error``; perception uses ``extrinsic`` (default: the URDF's, exact).
    """
    camera = CameraParams.accuracy() if camera is None else camera
    rows = []
    probe = make_view(robot, scene_with([]), camera)
    z = TABLE_HEIGHT + radius
    for rng in ranges:
        for lateral in laterals:
            ball = np.array([1.0, lateral, z])
            for _ in range(5):  # the camera moves when the neck aims it: place the ball at the range seen
                c = probe.pose_model.camera_pose(probe.pose_model.look_at(probe.q, ball)).translation
                d = ball - c
                ball[0] = c[0] + math.sqrt(max(rng * rng - d[1] ** 2 - d[2] ** 2, 0.05**2))
            ball[2] += 0.002  # settles onto the table
            scene = scene_with([table_json(float(ball[0]) + 0.15, 0.0)], ball)
            view = make_view(robot, scene, camera, textured=textured, mount_error=mount_error, extrinsic=extrinsic)
            true = view.world.ball_position()
            assert true is not None
            view.aim(true)
            r = view.camera.render()
            row: dict[str, Any] = {
                "range_m": float(np.linalg.norm(true - view.camera_pose().translation)),
                "lateral_m": lateral,
                "textured": textured,
            }
            for method in ("centroid", "sphere_fit"):
                per = ball_perception(view, radius, replace(params, ball_method=method))
                res = per.process(r.images, view.camera_pose())
                est = res.ball
                if est is not None and est.centre is not None:
                    row[f"{method}_error_mm"] = 1e3 * float(np.linalg.norm(est.centre - true))
                    row[f"{method}_sigma_mm"] = 1e3 * est.sigma
                    row[f"{method}_ms"] = res.timings_ms["total"]
                    row["points"] = est.points
                else:
                    row[f"{method}_status"] = est.status.value if est else "none"
            rows.append(row)
            view.close()
    probe.close()
    return rows


def percentiles(v: Sequence[float]) -> dict[str, float]:
    """Median, p99, max and count of ``v``."""
    a = np.asarray(v, dtype=float)
    return {"p50": float(np.median(a)), "p99": float(np.percentile(a, 99)), "max": float(a.max()), "n": int(len(a))}


def approach_scene(bar_x: float = 3.2, ball: Sequence[float] = (3.9, -0.1, 0.8)) -> Scene:
    """A bar across the path, then a table with the ball on it: what the closed loop will see."""
    return scene_with([bar_json(bar_x, 0.0, math.pi / 2), table_json(float(ball[0]) + 0.2, 0.0)], ball)


def bench_pipeline_time(
    robot: Robot, frames: int = 120, camera: CameraParams | None = None, params: PerceptionParams = PerceptionParams()
) -> dict[str, Any]:
    """Time per stereo frame of the pipeline (tracking, SGBM, filter, fit of the bar and the ball), walking in."""
    camera = CameraParams() if camera is None else camera
    scene = approach_scene()
    view = make_view(robot, scene, camera)
    per = Perception(
        view.camera.rig,
        params,
        ball=BallTarget(ColourModel.from_rgb(BALL_RGBA), 0.05),
        bar=BarTarget(ColourModel.from_rgb(BAR_RGBA), 0.03),
    )
    ball = view.world.ball_position()
    assert ball is not None
    totals: list[float] = []
    cpu: list[float] = []
    stages: dict[str, list[float]] = {k: [] for k in ("track", "stereo", "points", "filter", "fit")}
    seen = {"ball": 0, "bar": 0}
    for k in range(frames):
        s = 1.6 * k / max(frames - 1, 1)  # the robot walks 1.6 m towards the bar
        q = view.q.copy()
        q[0] = s
        view.q = q
        view.aim(np.array([3.2, 0.0, 0.03]) if k % 2 == 0 else ball)  # alternate the gaze: both in view
        r = view.camera.render(stamp=0.2 * k)
        T = view.camera_pose()
        c0 = time.process_time()
        res = per.process(r.images, T)
        cpu.append(1e3 * (time.process_time() - c0))
        totals.append(res.timings_ms["total"])
        for key, times in stages.items():
            times.append(res.timings_ms[key])
        seen["ball"] += int(res.ball is not None and res.ball.status.value == "seen")
        seen["bar"] += int(res.bar is not None and res.bar.status.value == "seen")
    view.close()
    return {
        "camera": f"{camera.width}x{camera.height}",
        "total_ms": percentiles(totals),
        "cpu_ms": percentiles(cpu),
        "stage_ms_p50": {k: float(np.median(v)) for k, v in stages.items()},
        "frames_seen": seen,
        "frames": frames,
    }


def bench_render_time(robot: Robot, frames: int = 30) -> dict[str, Any]:
    """Time of one stereo render (both cameras, TinyRenderer) at 320x240 and 640x480, scene of the approach;
    and of mirroring the robot's state (base, 30 joints, ball) into the world before it (``mirror_*``)."""
    out: dict[str, Any] = {}
    for camera in (CameraParams(), CameraParams.accuracy()):
        view = make_view(robot, approach_scene(), camera)
        view.aim(np.array([3.2, 0.0, 0.03]))
        ts, mirror = [], []
        ball = view.world.ball_position()
        assert ball is not None
        for k in range(frames):
            q = view.q.copy()
            q[7:] += 1e-3 * math.sin(k)
            t = time.perf_counter()  # what a render-only client mirroring the simulation does per frame
            view.world.set_configuration(q)
            view.world.place_ball(ball)
            mirror.append(1e3 * (time.perf_counter() - t))
            t = time.perf_counter()
            view.camera.render()
            ts.append(1e3 * (time.perf_counter() - t))
        out[f"{camera.width}x{camera.height}"] = percentiles(ts)
        out[f"mirror_{camera.width}x{camera.height}"] = percentiles(mirror)
        view.close()
    return out


def bench_render_gil(robot: Robot, seconds: float = 3.0) -> dict[str, Any]:
    """Does a render in another thread let the control thread run? (the in-process layout's question)

    A thread renders the 320x240 stereo pair of the approach scene in a loop (with 50 ms pauses);
    the main thread counts iterations of a pure-Python loop. ``ratio`` is its rate while a render
    is in progress against its rate alone: about 1 if the renderer released the GIL on a free core,
    about 0 if it held it throughout.
    """
    import threading

    view = make_view(robot, approach_scene(), CameraParams())
    intervals: list[tuple[float, float]] = []
    stop = threading.Event()

    def render() -> None:
        while not stop.is_set():
            a = time.perf_counter()
            view.camera.render()
            intervals.append((a, time.perf_counter()))
            stop.wait(0.05)

    def count(duration: float) -> list[float]:
        stamps, t0 = [], time.perf_counter()
        while (now := time.perf_counter()) - t0 < duration:
            stamps.append(now)
        return stamps

    alone = len(count(1.0)) / 1.0
    th = threading.Thread(target=render, daemon=True)
    th.start()
    stamps = np.asarray(count(seconds))
    stop.set()
    th.join()
    view.close()
    rates = [float(np.sum((stamps > a) & (stamps < b))) / (b - a) for a, b in intervals[1:] if b - a > 0.005]
    return {
        "alone_per_s": alone,
        "during_render_per_s": float(np.median(rates)) if rates else None,
        "ratio": float(np.median(rates)) / alone if rates else None,
        "renders": len(intervals),
        "render_ms": percentiles([1e3 * (b - a) for a, b in intervals]) if intervals else None,
        "loadavg": os.getloadavg(),
    }


def bench_calibration(
    robot: Robot,
    seeds: Sequence[int] = (0, 1, 2),
    poses: Sequence[int] = (15, 20),
    mount_error: MountError | None = None,
    encoder_noise: float = 0.0,
    camera: CameraParams | None = None,
) -> list[dict[str, Any]]:
    """Tsai's error against the true mount, per seed and number of poses, and the residuals."""
    mount_error = MountError.of_size(0.02, math.radians(2.0)) if mount_error is None else mount_error
    rows = []
    for n in poses:
        for seed in seeds:
            p = CalibrationRunParams(
                poses=n,
                seed=seed,
                encoder_noise=encoder_noise,
                camera=CameraParams.accuracy() if camera is None else camera,
            )
            t = time.perf_counter()
            row: dict[str, Any] = {
                "poses": n,
                "seed": seed,
                "encoder_noise_rad": encoder_noise,
                "camera": f"{p.camera.width}x{p.camera.height}",
            }
            try:
                sim = calibrate_in_simulation(mount_error, p, robot)
            except CalibrationError as exc:
                row["error"] = str(exc)
            else:
                row.update(
                    {
                        "error_translation_mm": 1e3 * sim.error_translation,
                        "error_rotation_deg": math.degrees(sim.error_rotation),
                        "nominal_error_translation_mm": 1e3 * sim.nominal_error_translation,
                        "nominal_error_rotation_deg": math.degrees(sim.nominal_error_rotation),
                        "attempts": sim.collected.outcomes,
                        **sim.result.summary(),
                    }
                )
            row["wall_s"] = time.perf_counter() - t
            rows.append(row)
    return rows


def bench_degenerate(robot: Robot, seeds: Sequence[int] = (0, 1, 2)) -> list[dict[str, Any]]:
    """A ±5° pose set must raise (OpenCV's Tsai would return the identity)."""
    rows: list[dict[str, Any]] = []
    for seed in seeds:
        p = CalibrationRunParams(
            poses=15,
            seed=seed,
            rotation_range=math.radians(5.0),
            position_jitter=0.02,
            neck_yaw=(-0.25, -0.25),
            neck_pitch=(0.5, 0.5),
        )
        try:
            calibrate_in_simulation(MountError.of_size(0.02, math.radians(2.0)), p, robot)
            rows.append({"seed": seed, "raised": False})
        except CalibrationError as exc:
            rows.append({"seed": seed, "raised": True, "message": str(exc)})
    return rows


@dataclass
class Report:
    """All benchmark results and the machine they ran on."""

    machine: dict[str, Any] = field(default_factory=dict)
    results: dict[str, Any] = field(default_factory=dict)


def run(parts: Sequence[str], quick: bool = False) -> Report:
    """Run the benchmark ``parts`` (``bar``, ``ball``, ``pipeline``, ``render``, ``gil``, ``calibration``,
    ``degenerate``)."""
    robot = load_robot()
    calibrated: Extrinsic | None = None
    rep = Report(
        machine={
            "cpu": cpu_name(),
            "cores": os.cpu_count(),
            "opencv": cv2.__version__,
            "pybullet_api": pb.getAPIVersion(),
            "loadavg_start": os.getloadavg(),
        }
    )
    for part in parts:
        t = time.perf_counter()
        if part in ("bar", "ball") and calibrated is None:
            mount = MountError.of_size(0.02, math.radians(2.0))
            calibrated = calibrate_in_simulation(mount, CalibrationRunParams(poses=18), robot).extrinsic
            nominal = Extrinsic.nominal(robot)
            rep.results["extrinsic_calibrated"] = calibrated.to_json()
        if part == "bar":
            pl = BAR_PLACEMENTS[:2] if quick else BAR_PLACEMENTS
            stereo = PerceptionParams(bar_fit="stereo")
            rep.results["bar_640_stereo_exact"] = bench_bar(robot, placements=pl, params=stereo)
            rep.results["bar_640_fused_calibrated"] = bench_bar(
                robot, placements=pl, mount_error=mount, extrinsic=calibrated
            )
            rep.results["bar_640_fused_uncalibrated"] = bench_bar(
                robot, placements=pl[:2], mount_error=mount, extrinsic=nominal
            )
            rep.results["bar_640_stereo_uncalibrated"] = bench_bar(
                robot, placements=pl[:2], mount_error=mount, extrinsic=nominal, params=stereo
            )
            rep.results["bar_320_stereo_exact"] = bench_bar(robot, camera=CameraParams(), placements=pl, params=stereo)
            rep.results["bar_320_fused_calibrated"] = bench_bar(
                robot, camera=CameraParams(), placements=pl, mount_error=mount, extrinsic=calibrated
            )
        elif part == "ball":
            lat = (0.0,) if quick else (-0.1, 0.0, 0.1)
            rep.results["ball_640_exact"] = bench_ball(robot, laterals=lat)
            rep.results["ball_640_calibrated"] = bench_ball(
                robot, laterals=lat, mount_error=mount, extrinsic=calibrated
            )
            rep.results["ball_640_uncalibrated"] = bench_ball(
                robot, laterals=(0.0,), mount_error=mount, extrinsic=nominal
            )
            rep.results["ball_320_calibrated"] = bench_ball(
                robot, camera=CameraParams(), laterals=lat, mount_error=mount, extrinsic=calibrated
            )
            rep.results["ball_640_untextured"] = bench_ball(robot, laterals=(0.0,), textured=False)
        elif part == "pipeline":
            rep.results["pipeline_320"] = bench_pipeline_time(robot, frames=40 if quick else 120)
            rep.results["pipeline_640"] = bench_pipeline_time(
                robot, frames=20 if quick else 40, camera=CameraParams.accuracy()
            )
        elif part == "render":
            rep.results["render"] = bench_render_time(robot, frames=10 if quick else 30)
        elif part == "gil":
            rep.results["render_gil"] = bench_render_gil(robot)
        elif part == "calibration":
            seeds = (0,) if quick else (0, 1, 2, 3, 4)
            rep.results["calibration"] = bench_calibration(robot, seeds=seeds, poses=(15, 18, 20))
            rep.results["calibration_encoder_noise"] = bench_calibration(
                robot, seeds=seeds[:3], poses=(18,), encoder_noise=1e-3
            )
            rep.results["calibration_320"] = bench_calibration(
                robot, seeds=seeds[:3], poses=(18,), camera=CameraParams()
            )
        elif part == "degenerate":
            rep.results["degenerate_5deg"] = bench_degenerate(robot, seeds=(0,) if quick else (0, 1, 2))
        else:
            raise SystemExit(f"unknown part {part!r}")
        rep.results.setdefault("wall_s", {})[part] = time.perf_counter() - t
    rep.machine["loadavg_end"] = os.getloadavg()
    return rep


def _summary(rep: Report) -> str:
    lines = []
    for key in [k for k in rep.results if k.startswith("bar_")]:
        rows = rep.results.get(key)
        if not rows:
            continue
        lines.append(
            f"{key}: distance -> offset error max / RMS [mm], max yaw error [deg], "
            "max free-height error [mm], max error/sigma (offset, yaw)"
        )
        for D in sorted({r["distance_m"] for r in rows}):
            rr = [r for r in rows if r["distance_m"] == D and "offset_error_mm" in r]
            lost = sum(1 for r in rows if r["distance_m"] == D and "offset_error_mm" not in r)
            if rr:
                rms = math.sqrt(float(np.mean([r["offset_error_mm"] ** 2 for r in rr])))
                lines.append(
                    f"  {D:.1f} m: {max(r['offset_error_mm'] for r in rr):6.1f} / {rms:5.1f}  "
                    f"{max(r['yaw_error_deg'] for r in rr):5.2f}  "
                    f"{max(abs(r['height_error_mm']) for r in rr):5.1f}  "
                    f"{max(r['offset_error_mm'] / r['sigma_offset_mm'] for r in rr):4.1f} "
                    f"{max(r['yaw_error_deg'] / r['sigma_yaw_deg'] for r in rr):4.1f}"
                    + (f"  ({lost} not seen)" if lost else "")
                )
    for key in [k for k in rep.results if k.startswith("ball_")]:
        rows = rep.results.get(key)
        if not rows:
            continue
        for m in ("centroid", "sphere_fit"):
            e = [r[f"{m}_error_mm"] for r in rows if f"{m}_error_mm" in r]
            if e:
                ratio = max(r[f"{m}_error_mm"] / r[f"{m}_sigma_mm"] for r in rows if f"{m}_error_mm" in r)
                lines.append(
                    f"{key} {m}: error [mm] median {np.median(e):.1f} max {max(e):.1f} (n={len(e)}), "
                    f"max error/sigma {ratio:.1f}"
                )
    for key in ("pipeline_320", "pipeline_640"):
        if key in rep.results:
            t = rep.results[key]["total_ms"]
            c = rep.results[key]["cpu_ms"]
            stages = {k: round(v, 2) for k, v in rep.results[key]["stage_ms_p50"].items()}
            lines.append(
                f"{key}: wall p50 {t['p50']:.1f} ms, p99 {t['p99']:.1f} ms, max {t['max']:.1f} ms "
                f"(n={t['n']}); CPU p50 {c['p50']:.1f} ms, p99 {c['p99']:.1f} ms; stages p50 {stages}; "
                f"frames seen {rep.results[key]['frames_seen']}"
            )
    if "render_gil" in rep.results:
        g = rep.results["render_gil"]
        lines.append(
            f"render in a thread: the main thread runs at {g['ratio']:.2f} of its rate alone during a "
            f"render (render p50 {g['render_ms']['p50']:.1f} ms, load {g['loadavg']})"
        )
    if "render" in rep.results:
        for size, t in rep.results["render"].items():
            lines.append(
                f"render {size} (stereo, or mirror): p50 {t['p50']:.2f} ms, p99 {t['p99']:.2f}, max {t['max']:.2f}"
            )
    for key in ("calibration", "calibration_encoder_noise", "calibration_320"):
        for r in rep.results.get(key, []):
            if "error" in r:
                lines.append(f"{key} n={r['poses']} seed={r['seed']}: FAILED {r['error']}")
            else:
                lines.append(
                    f"{key} n={r['poses']} seed={r['seed']}: {r['error_translation_mm']:.2f} mm "
                    f"{r['error_rotation_deg']:.3f} deg (nominal {r['nominal_error_translation_mm']:.1f} mm "
                    f"{r['nominal_error_rotation_deg']:.2f} deg); "
                    f"AX=XB {r['ax_xb_translation_rms_mm']:.2f} mm {r['ax_xb_rotation_rms_deg']:.3f} deg; "
                    f"pairs {r['informative_pairs']}; {r['wall_s']:.1f} s"
                )
    for r in rep.results.get("degenerate_5deg", []):
        lines.append(f"degenerate ±5° seed={r['seed']}: raised={r['raised']}")
    lines.append(f"machine: {rep.machine}")
    return "\n".join(lines)


def plot(rep: Report, path: Path, robot: Robot | None = None) -> None:
    """A figure: a 320x240 left image of the approach with the tracked windows, and the bar's offset error
    against the distance for each variant of the report (needs the ``bar`` part)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    robot = load_robot() if robot is None else robot
    view = make_view(robot, approach_scene(), CameraParams())
    q = view.q.copy()
    q[0] = 1.8
    view.q = q
    ball = view.world.ball_position()
    assert ball is not None
    view.aim(0.5 * (np.array([3.2, 0.0, 0.0]) + ball))
    per = Perception(
        view.camera.rig,
        ball=BallTarget(ColourModel.from_rgb(BALL_RGBA), 0.05),
        bar=BarTarget(ColourModel.from_rgb(BAR_RGBA), 0.03),
    )
    images = view.camera.render().images
    res = per.process(images, view.camera_pose())
    view.close()
    fig, (ax0, ax1) = plt.subplots(1, 2, figsize=(11, 4))
    ax0.imshow(images.left)
    for name, (x, y, w, h) in res.windows.items():
        ax0.add_patch(plt.Rectangle((x - 0.5, y - 0.5), w, h, fill=False, color="cyan", lw=1.5))
        ax0.text(x, y - 3, name, color="cyan", fontsize=9)
    ax0.set_title("left camera 320x240, CAMShift windows")
    ax0.axis("off")
    for key, style in (
        ("bar_640_stereo_exact", "o-"),
        ("bar_640_fused_calibrated", "s-"),
        ("bar_320_stereo_exact", "o--"),
        ("bar_320_fused_calibrated", "s--"),
        ("bar_640_fused_uncalibrated", "x:"),
    ):
        rows = [r for r in rep.results.get(key, []) if "offset_error_mm" in r]
        if not rows:
            continue
        Ds = sorted({r["distance_m"] for r in rows})
        mx = [max(r["offset_error_mm"] for r in rows if r["distance_m"] == D) for D in Ds]
        ax1.semilogy(Ds, mx, style, label=key.removeprefix("bar_").replace("_", " "))
    ax1.set_xlabel("horizontal distance camera to bar axis [m]")
    ax1.set_ylabel("largest axis offset error [mm]")
    ax1.grid(True, which="both", alpha=0.3)
    ax1.legend(fontsize=8)
    ax1.set_title("bar axis error (SGBM), 4 placements per distance")
    fig.tight_layout()
    fig.savefig(path, dpi=90)
    plt.close(fig)


def main(argv: Sequence[str] | None = None) -> int:
    """Command line: ``python -m stepopt.bench.perception [--parts ...] [--json FILE] [--quick]``."""
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("--parts", nargs="+", default=["bar", "ball", "pipeline", "render", "calibration", "degenerate"])
    ap.add_argument("--json", type=Path, help="write the results to this file")
    ap.add_argument("--quick", action="store_true", help="fewer placements, frames and seeds")
    ap.add_argument("--plot", type=Path, help="write the figure (PNG) of docs/perception.md (needs the bar part)")
    args = ap.parse_args(argv)
    rep = run(args.parts, args.quick)
    print(_summary(rep))
    if args.json:
        args.json.write_text(json.dumps({"machine": rep.machine, "results": rep.results}, indent=1, default=str))
    if args.plot:
        plot(rep, args.plot)
    return 0


if __name__ == "__main__":
    sys.exit(main())
