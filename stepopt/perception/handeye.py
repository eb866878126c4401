"""Hand-eye calibration of the head camera with a chessboard on the hand (Tsai & Lenz 1989, OpenCV).

Frames: head ``H`` (the camera's mount link), camera optical frame ``C``, hand
``E``, board ``B``. For each pose ``i`` the encoders give
``A_i = T_H_E(q_i)`` (Pinocchio FK from head to hand) and the camera gives
``B_i = T_C_B`` (chessboard PnP). The unknowns are the mount ``X = T_H_C`` and
the board on the hand ``Y = T_E_B``::

    A_i Y = X B_i        so for a pair (i, j):   (A_j A_i⁻¹) X = X (B_j B_i⁻¹)

This is OpenCV's *eye-to-hand* case with base := head and gripper := hand:
``cv2.calibrateHandEye(R, t of A_i⁻¹, R, t of B_i, method=CALIB_HAND_EYE_TSAI)``
returns ``X`` ("cam2base").

**Checks.** OpenCV's Tsai uses every pair ``(i, j)`` but silently drops those
whose relative rotation lies outside about 17.2°–116.4°; when fewer than two
remain it logs an error and returns ``R = I, t = 0`` without raising. So before
solving, :func:`check_pose_set` counts the informative pairs (inside
``[min_pair_angle, max_pair_angle]``) and checks that their rotation axes are
not all parallel; after solving, the result must not be the identity and the
``AX = XB`` residual must be small. Each failure raises a
:class:`~stepopt.perception.errors.CalibrationError` saying what to change.

**Residuals.** Over the informative pairs, ``E_ij = (M_ij X)⁻¹ (X N_ij)`` with
``M_ij = A_j A_i⁻¹`` and ``N_ij = B_j B_i⁻¹``: RMS of its rotation angle and of
its translation. And the board's consistency on the hand: the spread of
``Y_i = A_i⁻¹ X B_i`` around their mean (RMS distance and angle).
"""

from __future__ import annotations

import itertools
import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from types import MappingProxyType

import cv2
import numpy as np
import pinocchio as pin
from numpy.typing import NDArray
from scipy.spatial.transform import Rotation

from stepopt.perception.errors import CalibrationError
from stepopt.perception.estimates import ExtrinsicSigma
from stepopt.perception.extrinsic import Extrinsic

TSAI_MIN_ANGLE = 2.0 * math.asin(0.15)
"""[rad] OpenCV's Tsai drops pairs with ``|2 sin(θ/2)| < 0.3``: θ < 17.25°."""
TSAI_MAX_ANGLE = 2.0 * math.asin(0.85)
"""[rad] ... and with ``|2 sin(θ/2)| > 1.7``: θ > 116.4°."""


@dataclass(frozen=True)
class HandEyeParams:
    """Checks of the hand-eye calibration.

    Attributes:
        min_poses: Fewest poses accepted.
        min_pairs: Fewest informative pose pairs (relative rotation inside the band below).
        min_pair_angle, max_pair_angle: The band [rad] (a little inside OpenCV's Tsai band).
        min_axis_spread: The informative pairs' rotation axes must span more than a line: the second
            singular value of their (sign-aligned) unit axes, over the first, must exceed this.
        max_residual_translation: Largest accepted ``AX = XB`` translation RMS [m].
        max_residual_rotation: Largest accepted ``AX = XB`` rotation RMS [rad].
    """

    min_poses: int = 6
    min_pairs: int = 10
    min_pair_angle: float = math.radians(17.5)
    max_pair_angle: float = math.radians(116.0)
    min_axis_spread: float = 0.2
    max_residual_translation: float = 0.01
    max_residual_rotation: float = math.radians(1.0)

    def __post_init__(self) -> None:
        if self.min_poses < 3 or self.min_pairs < 2:
            raise CalibrationError(
                f"hand-eye: min_poses {self.min_poses} must be >= 3, min_pairs "
                f"{self.min_pairs} >= 2 (Tsai needs two non-parallel motions)"
            )
        if not TSAI_MIN_ANGLE <= self.min_pair_angle < self.max_pair_angle <= TSAI_MAX_ANGLE:
            raise CalibrationError(
                f"hand-eye: the pair-angle band [{math.degrees(self.min_pair_angle):.1f}, "
                f"{math.degrees(self.max_pair_angle):.1f}] deg must lie inside OpenCV Tsai's "
                f"[{math.degrees(TSAI_MIN_ANGLE):.2f}, {math.degrees(TSAI_MAX_ANGLE):.2f}]"
            )


@dataclass(frozen=True)
class HandEyeSample:
    """One calibration pose.

    Attributes:
        T_head_hand: ``A_i``, the hand in the head frame from the encoders (FK).
        T_cam_board: ``B_i``, the board in the camera frame (PnP).
    """

    T_head_hand: pin.SE3
    T_cam_board: pin.SE3


@dataclass(frozen=True)
class Residuals:
    """How well a solution fits the samples.

    Attributes:
        ax_xb_translation: RMS translation of ``(M X)⁻¹ (X N)`` over the informative pairs [m].
        ax_xb_rotation: RMS rotation angle of the same [rad].
        board_translation: RMS distance of ``Y_i = A_i⁻¹ X B_i`` to their mean [m].
        board_rotation: RMS angle of the ``Y_i`` to their mean [rad].
    """

    ax_xb_translation: float
    ax_xb_rotation: float
    board_translation: float
    board_rotation: float


@dataclass(frozen=True)
class HandEyeResult:
    """A hand-eye calibration.

    Attributes:
        T_head_cam: ``X``, the camera's mount on the head.
        T_hand_board: ``Y``, the board on the hand (mean of the ``Y_i``).
        poses: Samples used.
        pairs: Informative pairs (of ``poses (poses - 1) / 2``).
        pair_angles: Smallest and largest relative rotation over all pairs [rad].
        residuals: The fit's residuals.
        method: ``"tsai"``.
    """

    T_head_cam: pin.SE3
    T_hand_board: pin.SE3
    poses: int
    pairs: int
    pair_angles: tuple[float, float]
    residuals: Residuals
    method: str = "tsai"

    def summary(self) -> dict[str, float | int | str]:
        """JSON-able figures (mm and degrees)."""
        r = self.residuals
        return {
            "method": self.method,
            "poses": self.poses,
            "informative_pairs": self.pairs,
            "pair_angle_min_deg": math.degrees(self.pair_angles[0]),
            "pair_angle_max_deg": math.degrees(self.pair_angles[1]),
            "ax_xb_translation_rms_mm": 1e3 * r.ax_xb_translation,
            "ax_xb_rotation_rms_deg": math.degrees(r.ax_xb_rotation),
            "board_translation_rms_mm": 1e3 * r.board_translation,
            "board_rotation_rms_deg": math.degrees(r.board_rotation),
        }


def _angle(R: NDArray[np.float64]) -> float:
    return float(np.linalg.norm(pin.log3(R)))


def pair_motions(samples: Sequence[HandEyeSample]) -> list[tuple[int, int, pin.SE3, pin.SE3]]:
    """Every pair ``(i, j, M_ij = A_j A_i⁻¹, N_ij = B_j B_i⁻¹)``, ``i < j``."""
    return [
        (
            i,
            j,
            samples[j].T_head_hand * samples[i].T_head_hand.inverse(),
            samples[j].T_cam_board * samples[i].T_cam_board.inverse(),
        )
        for i, j in itertools.combinations(range(len(samples)), 2)
    ]


def pair_angles(samples: Sequence[HandEyeSample]) -> NDArray[np.float64]:
    """Relative rotation angles of the head-hand motions of every pair [rad]."""
    return np.array([_angle(M.rotation) for _, _, M, _ in pair_motions(samples)])


def check_pose_set(samples: Sequence[HandEyeSample], params: HandEyeParams = HandEyeParams()) -> int:
    """Number of informative pairs; raises when the set cannot give a reliable Tsai solution.

    Raises:
        CalibrationError: too few poses, too few pairs whose rotation lies in the band, or their rotation
            axes all (nearly) parallel.
    """
    n = len(samples)
    if n < params.min_poses:
        raise CalibrationError(f"hand-eye: {n} poses with a detected board; need at least {params.min_poses}")
    lo, hi = params.min_pair_angle, params.max_pair_angle
    axes = []
    for _, _, M, _ in pair_motions(samples):
        w = pin.log3(M.rotation)
        th = float(np.linalg.norm(w))
        if lo <= th <= hi:
            axes.append(w / th)
    angles = pair_angles(samples)
    if len(axes) < params.min_pairs:
        raise CalibrationError(
            f"hand-eye: only {len(axes)} of {len(angles)} pose pairs rotate the hand relative to the head by "
            f"{math.degrees(lo):.1f}-{math.degrees(hi):.1f} deg (the pairs span "
            f"{math.degrees(angles.min()):.1f}-{math.degrees(angles.max()):.1f} deg); need {params.min_pairs}. "
            "Spread the hand's orientations more (about ±30 deg about each axis); OpenCV's Tsai would return "
            "the identity"
        )
    U = np.array(axes)
    U = U * np.sign(U @ U[0])[:, None]
    s = np.linalg.svd(U, compute_uv=False)
    if s[1] / s[0] < params.min_axis_spread:
        raise CalibrationError(
            f"hand-eye: the poses rotate the hand about (nearly) one axis only (axis spread "
            f"{s[1] / s[0]:.3f} < {params.min_axis_spread}); rotate about two or three axes"
        )
    return len(axes)


def _rms(v: list[float]) -> float:
    return float(np.sqrt(np.mean(np.square(v)))) if v else math.inf


def residuals(
    samples: Sequence[HandEyeSample], X: pin.SE3, params: HandEyeParams = HandEyeParams()
) -> tuple[Residuals, pin.SE3]:
    """Residuals of ``X`` on ``samples`` (module docstring) and the mean board-on-hand ``Y``."""
    et, er = [], []
    for _, _, M, N in pair_motions(samples):
        if params.min_pair_angle <= _angle(M.rotation) <= params.max_pair_angle:
            E = (M * X).inverse() * (X * N)
            et.append(float(np.linalg.norm(E.translation)))
            er.append(_angle(E.rotation))
    Ys = [s.T_head_hand.inverse() * X * s.T_cam_board for s in samples]
    t = np.array([Y.translation for Y in Ys])
    rots = Rotation.from_matrix(np.array([Y.rotation for Y in Ys]))
    r_mean = rots.mean()
    Y = pin.SE3(r_mean.as_matrix(), t.mean(axis=0))
    bt = float(np.sqrt(np.mean(np.sum((t - t.mean(axis=0)) ** 2, axis=1))))
    br = float(np.sqrt(np.mean((r_mean.inv() * rots).magnitude() ** 2)))
    return Residuals(_rms(et), _rms(er), bt, br), Y


def calibrate_hand_eye(samples: Sequence[HandEyeSample], params: HandEyeParams = HandEyeParams()) -> HandEyeResult:
    """Solve ``A_i Y = X B_i`` for the mount ``X = T_head_cam`` by Tsai–Lenz (OpenCV), with the checks.

    Raises:
        CalibrationError: a degenerate pose set (:func:`check_pose_set`), OpenCV's silent identity, or a
            residual above the limits of ``params``.
    """
    pairs = check_pose_set(samples, params)
    Ainv = [s.T_head_hand.inverse() for s in samples]
    R_g2b = [a.rotation for a in Ainv]
    t_g2b = [a.translation.reshape(3, 1) for a in Ainv]
    R_t2c = [s.T_cam_board.rotation for s in samples]
    t_t2c = [s.T_cam_board.translation.reshape(3, 1) for s in samples]
    R, t = cv2.calibrateHandEye(R_g2b, t_g2b, R_t2c, t_t2c, method=cv2.CALIB_HAND_EYE_TSAI)
    R, t = np.asarray(R, dtype=float), np.asarray(t, dtype=float).reshape(3)
    if not (np.all(np.isfinite(R)) and np.all(np.isfinite(t))):
        raise CalibrationError("hand-eye: OpenCV's Tsai returned a non-finite solution; spread the poses more")
    if np.allclose(R, np.eye(3), atol=1e-12) and np.allclose(t, 0.0, atol=1e-12):
        raise CalibrationError(
            "hand-eye: OpenCV's Tsai returned the identity (it found too few informative "
            "motions); include larger rotations between the poses"
        )
    X = pin.SE3(R, t)
    res, Y = residuals(samples, X, params)
    if res.ax_xb_translation > params.max_residual_translation or res.ax_xb_rotation > params.max_residual_rotation:
        raise CalibrationError(
            f"hand-eye: the solution does not fit the poses (AX = XB residual {1e3 * res.ax_xb_translation:.1f} mm, "
            f"{math.degrees(res.ax_xb_rotation):.2f} deg RMS; limits {1e3 * params.max_residual_translation:.1f} mm, "
            f"{math.degrees(params.max_residual_rotation):.2f} deg): check the frames, the board detections and "
            "that the joint angles were read when the images were taken"
        )
    angles = pair_angles(samples)
    return HandEyeResult(X, Y, len(samples), pairs, (float(angles.min()), float(angles.max())), res)


def extrinsic_of(
    result: HandEyeResult, head_frame: str, camera_frame: str, extra: Mapping[str, object] | None = None
) -> Extrinsic:
    """The calibrated :class:`~stepopt.perception.extrinsic.Extrinsic` of a result.

    Its uncertainty is the larger of the ``AX = XB`` residual and the board's spread on the hand, for the
    translation and for the rotation (in simulation the solution's true error is of that size).
    """
    info: dict[str, object] = dict(result.summary())
    info.update(extra or {})
    r = result.residuals
    sigma = ExtrinsicSigma(max(r.ax_xb_translation, r.board_translation), max(r.ax_xb_rotation, r.board_rotation))
    return Extrinsic(result.T_head_cam, head_frame, camera_frame, sigma, "calibrated", MappingProxyType(info))
