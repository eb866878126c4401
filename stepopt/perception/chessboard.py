"""The calibration chessboard: its geometry, corner detection and pose (PnP).

Board frame: origin at the outer corner of the first (black) square, x along
its ``squares_x`` squares, y along its ``squares_y`` squares, z = x × y into the
board (the printed side faces -z). Its inner corners, in OpenCV's order (x
fastest), lie at ``((i + 1) s, (j + 1) s, 0)`` for ``i < squares_x - 1``,
``j < squares_y - 1`` with ``s`` the square size [m].

Odd x even squares (10 x 7 by default) make the pattern non-symmetric under a
half turn, so the corner order cannot flip between views.

Detection: ``cv2.findChessboardCorners`` then ``cv2.cornerSubPix``; corners are
reshaped to ``(N, 2)`` (OpenCV 4 returns ``(N, 1, 2)``, OpenCV 5 ``(N, 2)``).
Pose: ``cv2.solvePnP(SOLVEPNP_IPPE)`` refined by ``cv2.solvePnPRefineLM``, which
gives ``T_cam_board``.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import cast

import cv2
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray

from stepopt.perception.camera_model import PinholeCamera
from stepopt.perception.errors import PerceptionError


@dataclass(frozen=True)
class ChessboardSpec:
    """Geometry of a printed chessboard.

    Attributes:
        squares_x, squares_y: Number of squares along the board's x and y (one odd, one even).
        square: Side of a square [m].
        margin: White border around the squares [m] (the detector needs one).
    """

    squares_x: int = 10
    squares_y: int = 7
    square: float = 0.025
    margin: float = 0.025

    def __post_init__(self) -> None:
        if self.squares_x < 3 or self.squares_y < 3:
            raise PerceptionError(f"chessboard {self.squares_x}x{self.squares_y}: need at least 3x3 squares")
        if (self.squares_x + self.squares_y) % 2 == 0:
            raise PerceptionError(
                f"chessboard {self.squares_x}x{self.squares_y}: use odd x even squares, or the "
                "corner order is ambiguous under a half turn"
            )
        if not (self.square > 0.0 and self.margin >= 0.0):
            raise PerceptionError(f"chessboard square {self.square} must be > 0 and margin {self.margin} >= 0 [m]")

    @property
    def pattern_size(self) -> tuple[int, int]:
        """Inner corners ``(columns, rows)`` as OpenCV's ``patternSize``."""
        return self.squares_x - 1, self.squares_y - 1

    @property
    def size(self) -> tuple[float, float]:
        """Outer size ``(width, height)`` of the printed board, margin included [m]."""
        return self.squares_x * self.square + 2 * self.margin, self.squares_y * self.square + 2 * self.margin

    @property
    def centre(self) -> NDArray[np.float64]:
        """Centre of the squares in the board frame [m]."""
        return np.array([0.5 * self.squares_x * self.square, 0.5 * self.squares_y * self.square, 0.0])

    def object_points(self) -> NDArray[np.float64]:
        """Inner corners in the board frame ``(N, 3)`` [m], OpenCV's order (x fastest)."""
        nx, ny = self.pattern_size
        j, i = np.mgrid[0:ny, 0:nx]
        return np.column_stack([(i.ravel() + 1) * self.square, (j.ravel() + 1) * self.square, np.zeros(nx * ny)])


@dataclass(frozen=True)
class BoardDetection:
    """A chessboard seen in one image.

    Attributes:
        corners: Sub-pixel inner corners ``(N, 2)`` [px], OpenCV's order.
        T_cam_board: Pose of the board frame in the camera frame (PnP).
        reprojection_rms: RMS distance between the corners and the reprojected board [px].
    """

    corners: NDArray[np.float64]
    T_cam_board: pin.SE3
    reprojection_rms: float


@dataclass(frozen=True)
class DetectionParams:
    """Corner detection and refinement settings.

    Attributes:
        subpix_window: Half size of ``cornerSubPix``'s search window [px].
        subpix_iterations: Its iteration limit.
        subpix_epsilon: Its convergence threshold [px].
        max_reprojection_rms: A detection whose PnP reprojection RMS exceeds this is rejected [px].
    """

    subpix_window: int = 5
    subpix_iterations: int = 50
    subpix_epsilon: float = 1e-4
    max_reprojection_rms: float = 1.0


def _grey(image: NDArray[np.uint8]) -> NDArray[np.uint8]:
    if not isinstance(image, np.ndarray) or image.dtype != np.uint8 or image.ndim not in (2, 3):
        raise PerceptionError(
            f"chessboard image must be a uint8 grey (H, W) or RGB (H, W, 3) array, "
            f"got {getattr(image, 'shape', None)} {getattr(image, 'dtype', type(image).__name__)}"
        )
    if image.size == 0:
        raise PerceptionError("chessboard image is empty")
    # cvtColor keeps uint8; OpenCV's stubs type its result as MatLike.
    return image if image.ndim == 2 else cast(NDArray[np.uint8], cv2.cvtColor(image, cv2.COLOR_RGB2GRAY))


def find_corners(
    image: NDArray[np.uint8], board: ChessboardSpec, params: DetectionParams = DetectionParams()
) -> NDArray[np.float64] | None:
    """Inner corners ``(N, 2)`` [px] of ``board`` in an RGB or grey image, or ``None`` if it is not (fully) seen."""
    grey = _grey(image)
    found, corners = cv2.findChessboardCorners(
        grey, board.pattern_size, flags=cv2.CALIB_CB_ADAPTIVE_THRESH | cv2.CALIB_CB_NORMALIZE_IMAGE
    )
    if not found or corners is None:
        return None
    corners = np.ascontiguousarray(corners.reshape(-1, 1, 2), dtype=np.float32)
    w = params.subpix_window
    criteria = (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_MAX_ITER, params.subpix_iterations, params.subpix_epsilon)
    corners = cv2.cornerSubPix(grey, corners, (w, w), (-1, -1), criteria)
    out = np.asarray(corners, dtype=float).reshape(-1, 2)
    nx, ny = board.pattern_size
    return out if len(out) == nx * ny else None


def board_pose(corners: NDArray[np.float64], board: ChessboardSpec, camera: PinholeCamera) -> tuple[pin.SE3, float]:
    """``(T_cam_board, rms [px])`` from detected corners: IPPE PnP refined by Levenberg–Marquardt.

    Raises:
        PerceptionError: the corner count does not match the board, or PnP fails.
    """
    obj = board.object_points()
    img = np.asarray(corners, dtype=float).reshape(-1, 2)
    if len(img) != len(obj):
        raise PerceptionError(f"board pose: {len(img)} corners for a board with {len(obj)} inner corners")
    K, dist = camera.K, np.zeros(5)
    ok, rvec, tvec = cv2.solvePnP(obj, img, K, dist, flags=cv2.SOLVEPNP_IPPE)
    if not ok:
        raise PerceptionError("board pose: solvePnP failed on the detected corners")
    rvec, tvec = cv2.solvePnPRefineLM(obj, img, K, dist, rvec, tvec)
    proj, _ = cv2.projectPoints(obj, rvec, tvec, K, dist)
    rms = float(np.sqrt(np.mean(np.sum((proj.reshape(-1, 2) - img) ** 2, axis=1))))
    R, _ = cv2.Rodrigues(rvec)
    return pin.SE3(R, np.asarray(tvec, dtype=float).reshape(3)), rms


def detect_board(
    image: NDArray[np.uint8], board: ChessboardSpec, camera: PinholeCamera, params: DetectionParams = DetectionParams()
) -> BoardDetection | None:
    """The board's corners and pose in ``image``, or ``None`` when it is not detected or fits badly.

    Raises:
        PerceptionError: the image is not a uint8 grey/RGB array or differs from the camera's size.
    """
    grey = _grey(image)
    if grey.shape != camera.shape:
        raise PerceptionError(
            f"chessboard image is {grey.shape[1]}x{grey.shape[0]} px, the camera {camera.width}x{camera.height}"
        )
    corners = find_corners(grey, board, params)
    if corners is None:
        return None
    T, rms = board_pose(corners, board, camera)
    if rms > params.max_reprojection_rms:
        return None
    return BoardDetection(corners, T, rms)
