"""Humanoid robot model: a URDF plus a small config naming its key frames.

A robot config is a TOML file (see ``models/robot/hrp2like.robot.toml``)::

    urdf = "hrp2like.urdf"          # relative to the config file
    root_link = "base_link"         # the waist, attached to a free-flyer
    [frames]                        # frame names in the URDF
    left_sole = "l_sole"            # sole centre on the sole plane, z up, x forward
    right_sole = "r_sole"
    left_gripper = "l_gripper"      # grasp points
    right_gripper = "r_gripper"
    left_camera = "head_cam_left"   # optical frames: z forward, x right, y down
    right_camera = "head_cam_right"
    [sole]
    length = 0.24                   # [m]
    width = 0.14                    # [m]
    [reference_posture]             # [rad], joints not listed are 0
    l_knee = 0.87
    ...

Any humanoid URDF with such a config can be used by :func:`load_robot`.
"""

from __future__ import annotations

import tomllib
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path
from types import MappingProxyType
from typing import Any

import numpy as np
import pinocchio as pin

from stepopt.config import check_keys
from stepopt.errors import StepoptError
from stepopt.geometry.se2 import midpose

FRAME_KEYS: tuple[str, ...] = (
    "left_sole",
    "right_sole",
    "left_gripper",
    "right_gripper",
    "left_camera",
    "right_camera",
)
FLAT_TOLERANCE: float = 1e-6  # [m] and [rad]: soles coplanar in the reference posture


class RobotModelError(StepoptError):
    """The robot config or URDF is missing or inconsistent."""


@dataclass(frozen=True)
class RobotConfig:
    """What stepopt needs to know about a humanoid beyond its URDF.

    Attributes:
        urdf_path: Absolute path of the URDF.
        root_link: Name of the URDF root link (waist), used with a free-flyer.
        left_sole, right_sole: Sole frames: centre of the sole rectangle on the
            sole plane, z up (out of the ground), x forward.
        left_gripper, right_gripper: Grasp-point frames.
        left_camera, right_camera: Optical frames (z forward, x right, y down).
        sole_length: Sole size along the sole x axis [m].
        sole_width: Sole size along the sole y axis [m].
        reference_posture: Joint name -> angle [rad] of the reference
            (half-sitting) posture; joints not listed are 0.
        config_path: The TOML file this was loaded from.
    """

    urdf_path: Path
    root_link: str
    left_sole: str
    right_sole: str
    left_gripper: str
    right_gripper: str
    left_camera: str
    right_camera: str
    sole_length: float
    sole_width: float
    reference_posture: Mapping[str, float]
    config_path: Path

    @classmethod
    def from_toml(cls, path: Path | str) -> RobotConfig:
        """Load a robot config TOML; relative ``urdf`` paths are relative to the file."""
        path = Path(path).resolve()
        if not path.is_file():
            raise RobotModelError(f"robot config {path} not found: pass the path of a *.robot.toml file")
        try:
            raw = tomllib.loads(path.read_text())
        except tomllib.TOMLDecodeError as exc:
            raise RobotModelError(f"robot config {path} is not valid TOML: {exc}") from exc
        return cls.from_dict(raw, path)

    @classmethod
    def from_dict(cls, raw: Mapping[str, Any], path: Path) -> RobotConfig:
        """Build a config from the parsed TOML ``raw`` of the file ``path``."""
        where = f"robot config {path}"
        check_keys(raw, ("urdf", "root_link", "frames", "sole", "reference_posture"), where)
        check_keys(raw.get("frames", {}), FRAME_KEYS, f"{where}: frames")
        check_keys(raw.get("sole", {}), ("length", "width"), f"{where}: sole")
        try:
            frames = raw["frames"]
            names = {key: str(frames[key]) for key in FRAME_KEYS}
            sole = raw["sole"]
            length, width = float(sole["length"]), float(sole["width"])
            urdf = path.parent / str(raw["urdf"])
            root_link = str(raw["root_link"])
        except KeyError as exc:
            raise RobotModelError(f"{where}: missing key {exc.args[0]!r}; see stepopt.robot for the format") from exc
        if length <= 0.0 or width <= 0.0:
            raise RobotModelError(f"{where}: sole length and width must be > 0 [m], got {length}, {width}")
        posture = {str(k): float(v) for k, v in raw.get("reference_posture", {}).items()}
        return cls(
            urdf_path=urdf.resolve(),
            root_link=root_link,
            sole_length=length,
            sole_width=width,
            reference_posture=MappingProxyType(posture),
            config_path=path,
            **names,
        )


@dataclass(frozen=True)
class RobotFrames:
    """Pinocchio frame ids of the named frames of a :class:`RobotConfig`."""

    left_sole: int
    right_sole: int
    left_gripper: int
    right_gripper: int
    left_camera: int
    right_camera: int


@dataclass(frozen=True)
class Robot:
    """A loaded humanoid: Pinocchio model with a free-flyer root and its frames.

    Attributes:
        config: The config it was loaded from.
        model: Pinocchio model; ``q = (xyz [m], quaternion xyzw, joints [rad])``.
        data: A Pinocchio data of ``model`` (scratch space, mutable).
        frames: Frame ids of the soles, grippers and cameras.
        joint_names: Names of the actuated joints, in the order of ``q[7:]``.
        q0: Reference posture with both soles flat on z = 0, their midpoint
            at the origin and the feet heading along +x (read-only array;
            copy it to modify).
    """

    config: RobotConfig
    model: pin.Model
    data: pin.Data
    frames: RobotFrames
    joint_names: tuple[str, ...]
    q0: np.ndarray

    @property
    def q0_joints(self) -> np.ndarray:
        """Joint part ``q0[7:]`` of the reference posture [rad]."""
        return self.q0[7:].copy()

    def standing_at(self, left: np.ndarray, right: np.ndarray) -> np.ndarray:
        """``q0`` moved in the plane so that its sole midpoint and heading are those of the stance
        ``(left, right)`` (sole poses ``(x, y, θ)`` [m, rad]).

        ``oM_base = SE2(m, θ) · M_base(q0)`` with ``(m, θ) = midpose(left, right)``.
        """
        m = midpose(np.asarray(left, dtype=float), np.asarray(right, dtype=float))
        M = pin.SE3(pin.rpy.rpyToMatrix(0.0, 0.0, float(m[2])), np.array([m[0], m[1], 0.0]))
        q = np.array(self.q0, dtype=float)
        q[:7] = pin.SE3ToXYZQUAT(M * pin.XYZQUATToSE3(q[:7]))
        return q


def default_config_path() -> Path:
    """Path of the bundled HRP-2-class robot config (``models/robot/hrp2like.robot.toml``)."""
    import stepopt

    return Path(stepopt.__file__).resolve().parents[1] / "models" / "robot" / "hrp2like.robot.toml"


def reference_configuration(model: pin.Model, data: pin.Data, config: RobotConfig, frames: RobotFrames) -> np.ndarray:
    """Reference posture placed so that both soles lie flat on the ground z = 0.

    With the joints at the reference angles and the base at identity, let
    ``M_l``, ``M_r`` be the sole placements. Both must be coplanar and
    parallel (same z axis, same height along it). The base is then moved by
    ``M_m^-1``, where ``M_m`` is the midpoint frame (mean position, mean yaw
    of the two soles, z along the common sole normal), so that
    ``oM_sole = M_m^-1 M_sole`` has ``z = 0`` and the sole normal is world z.
    """
    q = pin.neutral(model)
    for name, angle in config.reference_posture.items():
        if not model.existJointName(name):
            raise RobotModelError(
                f"robot config {config.config_path}: reference_posture names joint {name!r}, "
                f"which is not in {config.urdf_path.name}"
            )
        joint = model.joints[model.getJointId(name)]
        if joint.nq != 1:
            raise RobotModelError(f"reference_posture joint {name!r} must be a 1-dof joint")
        q[joint.idx_q] = angle
    pin.framesForwardKinematics(model, data, q)
    left, right = data.oMf[frames.left_sole], data.oMf[frames.right_sole]
    normal = left.rotation[:, 2]
    tilt = np.linalg.norm(np.cross(normal, right.rotation[:, 2]))
    step = abs(float(normal @ (right.translation - left.translation)))
    if tilt > FLAT_TOLERANCE or step > FLAT_TOLERANCE:
        raise RobotModelError(
            f"robot config {config.config_path}: the soles are not coplanar in the reference posture "
            f"(tilt {tilt:.2e} rad, height step {step:.2e} m); change reference_posture"
        )
    # Midpoint frame: z = sole normal, x = mean of the sole x axes projected on the plane.
    x_mean = left.rotation[:, 0] + right.rotation[:, 0]
    x_axis = x_mean - (x_mean @ normal) * normal
    x_axis /= np.linalg.norm(x_axis)
    rotation = np.column_stack([x_axis, np.cross(normal, x_axis), normal])
    midpoint = pin.SE3(rotation, 0.5 * (left.translation + right.translation))
    base = midpoint.inverse() * pin.XYZQUATToSE3(q[:7])
    q[:7] = pin.SE3ToXYZQUAT(base)
    return q


def load_robot(config_path: Path | str | None = None) -> Robot:
    """Load a humanoid from its robot config (default: the bundled HRP-2-class model).

    Args:
        config_path: A ``*.robot.toml`` file; ``None`` for
            :func:`default_config_path`.

    Returns:
        The Pinocchio model with a free-flyer root joint, its frames and the
        reference configuration ``q0`` (soles flat on z = 0).

    Raises:
        RobotModelError: Missing file, unknown frame or joint, or a reference
            posture whose soles are not coplanar.
    """
    path = default_config_path() if config_path is None else Path(config_path)
    if config_path is None and not path.is_file():
        raise RobotModelError(
            f"bundled robot config {path} not found: run stepopt from a source checkout "
            "(models/ next to the stepopt package) or pass config_path"
        )
    config = RobotConfig.from_toml(path)
    if not config.urdf_path.is_file():
        raise RobotModelError(
            f"URDF {config.urdf_path} named by {config.config_path} not found; "
            "run models/robot/generate.py or fix the 'urdf' key"
        )
    model = pin.buildModelFromUrdf(str(config.urdf_path), pin.JointModelFreeFlyer())
    if not model.existBodyName(config.root_link) or model.frames[model.getBodyId(config.root_link)].parentJoint != 1:
        raise RobotModelError(f"root_link {config.root_link!r} is not the root link of {config.urdf_path.name}")
    ids = {}
    for key in FRAME_KEYS:
        name = getattr(config, key)
        if not model.existFrame(name):
            raise RobotModelError(f"frame {name!r} ({key}) of {config.config_path} is not in {config.urdf_path.name}")
        ids[key] = model.getFrameId(name)
    frames = RobotFrames(**ids)
    multi_dof = [model.names[j] for j in range(2, model.njoints) if model.joints[j].nq != 1]
    if multi_dof:
        raise RobotModelError(
            f"joints {multi_dof} of {config.urdf_path.name} are not 1-dof; stepopt needs revolute/prismatic joints"
        )
    data = model.createData()
    q0 = reference_configuration(model, data, config, frames)
    q0.flags.writeable = False
    joint_names = tuple(model.names[j] for j in range(2, model.njoints))
    return Robot(config=config, model=model, data=data, frames=frames, joint_names=joint_names, q0=q0)
