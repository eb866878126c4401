"""What several commands share: the robot and planner options, loading a scene for a robot, explaining
an infeasible goal, quiet imports and display checks."""

from __future__ import annotations

import argparse
import contextlib
import ctypes
import ctypes.util
import os
import sys
from collections.abc import Iterator
from dataclasses import replace
from pathlib import Path
from typing import TYPE_CHECKING, Any

from services.commands.output import CommandError, Exit
from stepopt.config import ConfigError
from stepopt.errors import SceneError

if TYPE_CHECKING:
    from stepopt.planner import PlannerConfig
    from stepopt.robot import Robot
    from stepopt.scene import Scene
    from stepopt.wholebody import WholeBodyConfig

ROBOT_HELP = (
    "robot model: a *.robot.toml (URDF, sole/gripper/camera frames, sole size, reference posture; "
    "see docs/robots.md); default: the bundled HRP-2-class model. Scenes without 'foot' get its sole"
)
CONFIG_HELP = (
    "planner parameters (TOML): PlannerConfig options and tables [bounds], [margins], ...; an optional "
    "[wholebody] table (body spheres, ...) for hand goals; see docs/scene.md and docs/robots.md"
)


def add_robot_option(p: argparse.ArgumentParser | argparse._ArgumentGroup) -> None:
    """``--robot-config FILE.robot.toml``."""
    p.add_argument("--robot-config", metavar="FILE.robot.toml", help=ROBOT_HELP)


def load_robot_option(path: str | None) -> Robot | None:
    """The robot of ``--robot-config`` (``None`` without it).

    Raises:
        CommandError: exit 2, ``invalid_config`` naming ``--robot-config``, when it cannot be loaded.
    """
    if path is None:
        return None
    from stepopt.robot import RobotModelError, load_robot

    try:
        return load_robot(path)
    except RobotModelError as exc:
        raise CommandError(Exit.INVALID, "invalid_config", str(exc), "--robot-config") from None


def planning_configs(
    config_path: str | None, robot: Robot | None, base: PlannerConfig | None = None
) -> tuple[PlannerConfig, WholeBodyConfig | None]:
    """The footstep planner's parameters of ``--config`` and, for hand goals, the whole-body ones.

    The file holds :class:`~stepopt.planner.PlannerConfig` options; its optional ``[wholebody]``
    table holds :class:`~stepopt.wholebody.WholeBodyConfig` options (body spheres, ...), whose
    ``footsteps`` are the file's footstep options. With a robot, the whole-body planner uses it
    (``robot_config``). Returns ``(footsteps, None)`` when neither a ``[wholebody]`` table nor a
    robot is given (the whole-body defaults).

    Raises:
        ConfigError: unreadable file or an unknown option (named, with a suggestion); exit 2.
    """
    from stepopt.config import read_toml
    from stepopt.planner import PlannerConfig

    table: dict[str, Any] = {}
    if config_path is not None:
        try:
            table = read_toml(config_path)
        except ConfigError as exc:
            raise ConfigError("config", f"--config {exc.message}") from None
    wb_table = table.pop("wholebody", None)
    footsteps = PlannerConfig.from_dict(table, "config") if config_path is not None else (base or PlannerConfig())
    if wb_table is None and robot is None:
        return footsteps, None
    from stepopt.wholebody import WholeBodyConfig

    if wb_table is not None and not isinstance(wb_table, dict):
        raise ConfigError("config.wholebody", "expected a table of WholeBodyConfig options")
    wb = WholeBodyConfig.from_dict({k: v for k, v in (wb_table or {}).items() if k != "footsteps"}, "config.wholebody")
    wb = replace(wb, footsteps=footsteps)
    if robot is not None:
        wb = replace(wb, robot_config=str(robot.config.config_path))
        check_body_frames(wb, robot)
    return footsteps, wb


def check_body_frames(wb: WholeBodyConfig, robot: Robot) -> None:
    """Every body sphere of ``wb`` is on a frame of ``robot``.

    Raises:
        ConfigError: field ``config.wholebody.spheres``, naming the first missing frame.
    """
    for s in wb.spheres:
        if not robot.model.existFrame(s.frame):
            raise ConfigError(
                "config.wholebody.spheres",
                f"body sphere {s.name!r} is on frame {s.frame!r}, which {robot.config.urdf_path.name} "
                "does not have: give this robot's [[wholebody.spheres]] in --config "
                "(see docs/robots.md)",
            )


def read_scene(path: str, robot: Robot | None) -> Scene:
    """Load a scene file (schema-checked); without ``foot`` it gets the robot's sole.

    A scene whose ``foot`` differs from the robot's sole is planned with the scene's, with a warning.
    """
    from stepopt.geometry.footprint import FootSize
    from stepopt.scene import load_scene

    sole = FootSize(robot.config.sole_length, robot.config.sole_width) if robot is not None else None
    scene = load_scene(path, default_foot=sole)
    if sole is not None and scene.foot != sole:
        print(
            f"[stepopt] warning: the scene's foot {scene.foot.length:g} x {scene.foot.width:g} m differs from the "
            f"sole of {robot.config.config_path.name} ({sole.length:g} x {sole.width:g} m); planning with the "  # type: ignore[union-attr]
            "scene's",
            file=sys.stderr,
        )
    return scene


def goal_obstacle(scene: Scene) -> str | None:
    """``obstacles[k] (kind)`` when the goal stance centre lies in the ground region of obstacle ``k``."""
    from shapely.geometry import Point

    from stepopt.geometry.obstacles import exact_distance
    from stepopt.scene import StanceGoal

    if not isinstance(scene.goal, StanceGoal):
        return None
    p = Point(scene.goal.x, scene.goal.y)
    for k, o in enumerate(scene.obstacles):
        if exact_distance(o, p) <= 0.0:
            return f"obstacles[{k}] ({o.kind})"
    return None


def explain_infeasible(reason: str, scene: Scene) -> str:
    """``reason``, and the obstacle the goal lies in when the reason does not name it already."""
    if "obstacles[" in reason:
        return reason
    inside = goal_obstacle(scene)
    if inside is None:
        return reason
    g = scene.goal
    return (
        f"the goal stance centre ({g.x:.3f}, {g.y:.3f}) lies inside {inside}: move the goal out of it "  # type: ignore[union-attr]
        f"(a stance can only straddle a small hole); planner: {reason}"
    )


def import_pybullet_quietly() -> None:
    """Import pybullet with stdout and stderr (fds 1, 2) sent to /dev/null around it.

    Its import prints ``pybullet build time: ...`` from C on every run; imported once here, later
    imports are silent. C stdio is flushed before the descriptors come back.
    """
    if "pybullet" in sys.modules:
        return
    sys.stdout.flush()
    sys.stderr.flush()
    saved = (os.dup(1), os.dup(2))
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        os.dup2(devnull, 2)
        import pybullet  # noqa: F401

        _flush_c_stdio()
    finally:
        os.dup2(saved[0], 1)
        os.dup2(saved[1], 2)
        for fd in (*saved, devnull):
            os.close(fd)


def _flush_c_stdio() -> None:
    try:
        ctypes.CDLL(None).fflush(None)
    except (OSError, AttributeError):
        pass


@contextlib.contextmanager
def stdout_to_stderr() -> Iterator[None]:
    """Send fd 1 to stderr while the block runs (PyBullet's GUI prints on stdout; stdout keeps the result)."""
    sys.stdout.flush()
    saved = os.dup(1)
    try:
        os.dup2(2, 1)
        yield
    finally:
        sys.stdout.flush()
        _flush_c_stdio()
        os.dup2(saved, 1)
        os.close(saved)


def check_display() -> None:
    """Fail before anything is started when PyBullet's GUI could not open a window.

    Raises:
        CommandError: exit 5 (``no_display``): ``DISPLAY`` unset, or the X server does not answer.
    """
    display = os.environ.get("DISPLAY")
    hint = "run without --gui (headless), or with --video FILE.mp4 to watch the walk afterwards"
    if not display:
        raise CommandError(
            Exit.NO_DISPLAY, "no_display", f"--gui needs a display and DISPLAY is not set; {hint}", "--gui"
        )
    name = ctypes.util.find_library("X11")
    if name is None:
        return  # cannot check; PyBullet will say
    try:
        x11 = ctypes.CDLL(name)
        x11.XOpenDisplay.restype = ctypes.c_void_p
        x11.XOpenDisplay.argtypes = [ctypes.c_char_p]
        handle = x11.XOpenDisplay(display.encode())
    except OSError:
        return
    if not handle:
        raise CommandError(
            Exit.NO_DISPLAY, "no_display", f"--gui: cannot open the display {display!r}; {hint}", "--gui"
        )
    x11.XCloseDisplay.argtypes = [ctypes.c_void_p]
    x11.XCloseDisplay(handle)


def scene_error_in(field_prefix: str, exc: SceneError) -> SceneError:
    """``exc`` with its field under ``field_prefix``."""
    return SceneError(f"{field_prefix}{exc.field}", exc.message)


def repo_file(rel: str) -> Path:
    """A file of the source checkout (``models/...``)."""
    import stepopt

    return Path(stepopt.__file__).resolve().parents[1] / rel
