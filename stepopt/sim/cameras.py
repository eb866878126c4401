"""The robot's head stereo cameras, rendered by PyBullet's TinyRenderer (DIRECT mode).

The two cameras are the URDF's optical frames ``head_cam_left`` and
``head_cam_right`` (z forward, x right, y down), fixed on the ``head`` link, the
right one 0.14 m along the left one's x axis: a rectified pair with one
intrinsic matrix.

**Intrinsics.** The projection is PyBullet's ``computeProjectionMatrixFOV``
(vertical field of view ``fov_y``), so ``fx = fy = (H/2) / tan(fov_y/2)``. The
principal point follows from the GL matrix ``P`` (column-major 16-tuple) with
TinyRenderer's pixel convention: it samples pixel ``(i, j)`` (column, row) at
the GL window coordinates ``(i, H - 1 - j)``, pixel *corners* with y up, not
pixel centres. In OpenCV's convention (pixel centres at integers)::

    cx = W (1 - P[0, 2]) / 2,        cy = H (1 + P[1, 2]) / 2 - 1

which is ``(W/2, H/2 - 1)`` for a centred frustum, not ``((W-1)/2, (H-1)/2)``.
Half a pixel off costs 2-4 mm of depth-plane error at 2 m (see
``tests/test_perception_cameras.py``, which checks rendered chessboard corners
against this model).

**Mount error.** The cameras are rendered from their *true* pose,
``T_world_head · T_head_cam · E`` with ``T_head_cam`` the URDF's nominal mount
and ``E`` the :class:`MountError`, while every model of the robot (Pinocchio,
perception) keeps the nominal mount until a hand-eye calibration finds the
true one. The right camera stays rigidly at the nominal baseline from the left
one (the rig moves as a whole).

The head pose comes from PyBullet's link state: this module *is* the simulated
sensor. Perception itself never reads a pose from PyBullet.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
import pinocchio as pin
import pybullet as pb
from numpy.typing import NDArray

from stepopt.perception.camera_model import PinholeCamera, StereoRig
from stepopt.perception.images import StereoImages
from stepopt.sim.world import SimulationError, World

RIG_TOLERANCE = 1e-6
"""[m] and [rad]: the URDF's right camera must be a pure x translation of the left one (a rectified pair)."""


@dataclass(frozen=True)
class CameraParams:
    """Image size, optics and rate of the simulated head cameras.

    Attributes:
        width, height: Image size [px] (320x240 for closed-loop runs and CI, 640x480 for accuracy runs).
        fov_y: Vertical field of view [deg] (60°: ``f = 208 px`` at 240 rows, ``416 px`` at 480).
        near, far: Clipping planes [m] (they set the depth buffer's resolution only).
        rate: Frames per second the loop asks for [Hz].
        shadows: Render shadows (TinyRenderer's cost doubles; hue and saturation do not change).
        head_frame: The link the cameras are mounted on (the frame of the extrinsic ``T_head_cam``).
    """

    width: int = 320
    height: int = 240
    fov_y: float = 60.0
    near: float = 0.05
    far: float = 20.0
    rate: float = 5.0
    shadows: bool = False
    head_frame: str = "head"

    def __post_init__(self) -> None:
        if self.width < 16 or self.height < 16:
            raise SimulationError(f"camera.width x height = {self.width}x{self.height} must be at least 16x16 px")
        if not 1.0 <= self.fov_y <= 170.0:
            raise SimulationError(f"camera.fov_y = {self.fov_y} must lie in [1, 170] deg")
        if not (0.0 < self.near < self.far and math.isfinite(self.far)):
            raise SimulationError(f"camera.near = {self.near}, far = {self.far}: need 0 < near < far < inf [m]")
        if not (math.isfinite(self.rate) and self.rate > 0.0):
            raise SimulationError(f"camera.rate = {self.rate} must be > 0 [Hz]")

    @classmethod
    def accuracy(cls) -> CameraParams:
        """The 640x480 setting used for accuracy runs."""
        return cls(width=640, height=480)


@dataclass(frozen=True)
class MountError:
    """How the true camera mount differs from the URDF's: ``T_head_cam_true = T_head_cam_nominal · E``.

    Attributes:
        translation: Translation of ``E`` [m], in the nominal optical frame.
        rotation: Rotation vector of ``E`` [rad], in the nominal optical frame.
    """

    translation: tuple[float, float, float] = (0.0, 0.0, 0.0)
    rotation: tuple[float, float, float] = (0.0, 0.0, 0.0)

    def __post_init__(self) -> None:
        for name in ("translation", "rotation"):
            v = getattr(self, name)
            if len(v) != 3 or not all(math.isfinite(float(x)) for x in v):
                raise SimulationError(f"camera mount error {name} = {v} must be 3 finite numbers")

    @classmethod
    def of_size(
        cls,
        distance: float,
        angle: float,
        direction: tuple[float, float, float] = (1.0, -1.0, 1.0),
        axis: tuple[float, float, float] = (1.0, 1.0, 1.0),
    ) -> MountError:
        """A mount error of ``distance`` [m] along ``direction`` and ``angle`` [rad] about ``axis`` (normalised)."""
        d, a = np.asarray(direction, dtype=float), np.asarray(axis, dtype=float)
        if np.linalg.norm(d) == 0.0 or np.linalg.norm(a) == 0.0:
            raise SimulationError("camera mount error: direction and axis must be non-zero vectors")
        t = distance * d / np.linalg.norm(d)
        w = angle * a / np.linalg.norm(a)
        return cls(tuple(float(x) for x in t), tuple(float(x) for x in w))  # type: ignore[arg-type]

    @property
    def transform(self) -> pin.SE3:
        """``E`` as an SE(3) placement."""
        return pin.SE3(pin.exp3(np.asarray(self.rotation, dtype=float)), np.asarray(self.translation, dtype=float))

    @property
    def distance(self) -> float:
        """Size of the translation [m]."""
        return float(np.linalg.norm(self.translation))

    @property
    def angle(self) -> float:
        """Size of the rotation [rad]."""
        return float(np.linalg.norm(self.rotation))


def projection_matrix(params: CameraParams) -> tuple[float, ...]:
    """PyBullet's GL projection (column-major 16-tuple) for ``params``: ``computeProjectionMatrixFOV``."""
    return tuple(pb.computeProjectionMatrixFOV(params.fov_y, params.width / params.height, params.near, params.far))


def intrinsics_from_projection(P16: tuple[float, ...] | list[float], width: int, height: int) -> PinholeCamera:
    """Pinhole intrinsics (OpenCV convention) of a GL projection rendered by TinyRenderer at ``width x height``.

    ``fx = P[0,0] W/2``, ``fy = P[1,1] H/2``, ``cx = W (1 - P[0,2])/2``, ``cy = H (1 + P[1,2])/2 - 1``
    (``P`` the row-major matrix; pybullet's tuple is column-major). The ``-1`` on ``cy`` is
    TinyRenderer's row convention (module docstring).
    """
    P = np.asarray(P16, dtype=float).reshape(4, 4).T
    return PinholeCamera(
        width=width,
        height=height,
        fx=float(P[0, 0] * width / 2.0),
        fy=float(P[1, 1] * height / 2.0),
        cx=float(width * (1.0 - P[0, 2]) / 2.0),
        cy=float(height * (1.0 + P[1, 2]) / 2.0 - 1.0),
    )


_OPTICAL_TO_GL = np.diag([1.0, -1.0, -1.0])


def view_matrix(T_world_optical: pin.SE3) -> list[float]:
    """PyBullet view matrix (column-major 16 floats) of a camera whose optical frame is ``T_world_optical``.

    GL's camera frame has y up and looks along -z: ``R_gl = R_optical · diag(1, -1, -1)``; the view matrix
    is ``T_world_gl⁻¹``.
    """
    T = np.eye(4)
    T[:3, :3] = T_world_optical.rotation @ _OPTICAL_TO_GL
    T[:3, 3] = T_world_optical.translation
    return np.linalg.inv(T).T.flatten().tolist()


def linear_depth(depth_buffer: NDArray[np.float64], near: float, far: float) -> NDArray[np.float64]:
    """Metric depth along the optical axis [m] of a GL depth buffer: ``Z = f n / (f - (f - n) z_b)``."""
    return far * near / (far - (far - near) * np.asarray(depth_buffer, dtype=float))


@dataclass(frozen=True)
class StereoRender:
    """One rendered stereo frame and, for tests and summaries only, the truth behind it.

    Attributes:
        images: The two RGB images (what perception gets).
        T_world_left: True world pose of the left optical frame (mount error included).
        depth_left: True depth along the left optical axis [m], ``(H, W)``, if asked for.
        segmentation_left: PyBullet's segmentation of the left image (body id of each pixel,
            ``-1`` for background), ``(H, W)``, if asked for.
    """

    images: StereoImages
    T_world_left: pin.SE3
    depth_left: NDArray[np.float64] | None = None
    segmentation_left: NDArray[np.int32] | None = None


class HeadStereoCamera:
    """The head stereo pair of a :class:`~stepopt.sim.world.World`, rendered with TinyRenderer.

    Args:
        world: The simulated world (its robot must have the config's camera frames).
        params: Image size, field of view, rate.
        mount_error: True mount relative to the URDF's (:class:`MountError`).

    Raises:
        SimulationError: the camera or head frames are missing, or the URDF's pair is not rectified.
    """

    def __init__(
        self, world: World, params: CameraParams = CameraParams(), mount_error: MountError = MountError()
    ) -> None:
        self.world = world
        self.params = params
        self.mount_error = mount_error
        cfg, model = world.robot.config, world.robot.model
        for name in (params.head_frame, cfg.left_camera, cfg.right_camera):
            if not model.existFrame(name) or name not in world.link_index:
                raise SimulationError(f"camera: frame {name!r} is not a link of {cfg.urdf_path.name}")
        data = model.createData()
        pin.framesForwardKinematics(model, data, pin.neutral(model))
        head = data.oMf[model.getFrameId(params.head_frame)]
        left, right = data.oMf[model.getFrameId(cfg.left_camera)], data.oMf[model.getFrameId(cfg.right_camera)]
        self.T_head_left_nominal: pin.SE3 = head.inverse() * left
        T_lr = left.inverse() * right
        if (
            np.linalg.norm(pin.log3(T_lr.rotation)) > RIG_TOLERANCE
            or np.linalg.norm(T_lr.translation[1:]) > RIG_TOLERANCE
            or T_lr.translation[0] <= 0.0
        ):
            raise SimulationError(
                f"camera: {cfg.right_camera} must sit on the +x axis of {cfg.left_camera} with the "
                f"same orientation (a rectified pair); the URDF has {T_lr}"
            )
        self.baseline = float(T_lr.translation[0])
        self._head_link = world.link_index[params.head_frame]
        self._projection = projection_matrix(params)
        self.camera = intrinsics_from_projection(self._projection, params.width, params.height)
        self.rig = StereoRig(self.camera, self.baseline)

    @property
    def T_head_left_true(self) -> pin.SE3:
        """True mount of the left camera on the head: ``T_head_cam_nominal · E``."""
        return self.T_head_left_nominal * self.mount_error.transform

    def head_pose(self) -> pin.SE3:
        """World pose of the head link, from PyBullet's link state (the true state of the simulated robot)."""
        state = pb.getLinkState(
            self.world.body, self._head_link, computeForwardKinematics=True, physicsClientId=self.world.client
        )
        return pin.XYZQUATToSE3(np.array([*state[4], *state[5]]))

    def true_left_pose(self) -> pin.SE3:
        """True world pose of the left optical frame (truth: for tests, summaries and the renderer)."""
        return self.head_pose() * self.T_head_left_true

    def _render(self, T: pin.SE3, segmentation: bool) -> tuple[NDArray[np.uint8], NDArray, NDArray]:
        W, H = self.params.width, self.params.height
        flags = 0 if segmentation else pb.ER_NO_SEGMENTATION_MASK
        _, _, rgba, depth, seg = pb.getCameraImage(
            W,
            H,
            viewMatrix=view_matrix(T),
            projectionMatrix=self._projection,
            renderer=pb.ER_TINY_RENDERER,
            shadow=int(self.params.shadows),
            flags=flags,
            physicsClientId=self.world.client,
        )
        rgb = np.ascontiguousarray(np.reshape(np.asarray(rgba, dtype=np.uint8), (H, W, 4))[:, :, :3])
        return rgb, np.reshape(np.asarray(depth), (H, W)), np.reshape(np.asarray(seg), (H, W))

    def render_left(self) -> NDArray[np.uint8]:
        """The left camera's RGB image only (the hand-eye calibration needs no stereo)."""
        return self._render(self.true_left_pose(), False)[0]

    def render(self, stamp: float = 0.0, truth: bool = False) -> StereoRender:
        """Render both cameras from the robot's current link state.

        Args:
            stamp: Time stamp of the frame [s] (the simulation time).
            truth: Also return the left camera's depth [m] and segmentation (tests only; slower).
        """
        T_left = self.true_left_pose()
        T_right = T_left * pin.SE3(np.eye(3), np.array([self.baseline, 0.0, 0.0]))
        left, depth, seg = self._render(T_left, truth)
        right, _, _ = self._render(T_right, False)
        images = StereoImages(left, right, stamp)
        if not truth:
            return StereoRender(images, T_left)
        return StereoRender(
            images, T_left, linear_depth(depth, self.params.near, self.params.far), seg.astype(np.int32)
        )
