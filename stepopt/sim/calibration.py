"""Hand-eye calibration of the head camera in simulation: a chessboard on the hand, N poses, Tsai.

The procedure of the paper's Fig. 5, with teleported joints (no dynamics):

1. the robot stands at its start configuration; a chessboard is fixed on one
   hand (:class:`~stepopt.sim.appearance.HandChessboard`, mount ``T_hand_board``
   unknown to the solver);
2. for each pose: draw a neck posture and a board pose in the camera around the
   reference pose (the board's pose with the arm at ``arm_seed``: the hand
   raised in front of the face): ±``rotation_range`` about each axis,
   ±``position_jitter`` along each; solve the arm's inverse kinematics for it
   with the *nominal* camera model (damped least squares on the arm joints,
   Pinocchio, from ``arm_seed``); keep it if the IK converges and the board is
   inside the image; teleport the joints, render the left camera with the *true*
   mount, detect the board (corners, PnP) and record ``A_i = T_head_hand`` from
   the encoders (Pinocchio FK, optionally with encoder noise) and ``B_i``;
3. Tsai–Lenz with the checks of :mod:`stepopt.perception.handeye`;
4. compare the result with the true mount (the simulation knows it).

:func:`calibrate_in_simulation` is what ``stepopt calibrate`` calls; its
``progress`` callback reports every attempt.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np
import pinocchio as pin
import pybullet as pb
from numpy.typing import NDArray

from stepopt.perception.chessboard import ChessboardSpec, DetectionParams, detect_board
from stepopt.perception.errors import CalibrationError
from stepopt.perception.extrinsic import Extrinsic
from stepopt.perception.handeye import HandEyeParams, HandEyeResult, HandEyeSample, calibrate_hand_eye, extrinsic_of
from stepopt.robot import Robot, load_robot
from stepopt.scene import Scene, parse_scene
from stepopt.sim.appearance import HandChessboard
from stepopt.sim.cameras import CameraParams, HeadStereoCamera, MountError
from stepopt.sim.world import World, WorldParams, build_world

IK_ACCEPT = 1e-3
"""An IK solution is used when its ``|log6|`` error is below this [m, rad] (the target is only a guide)."""
MAX_IK_STEP = 0.2
"""[rad] Largest joint step of one IK iteration (a full Gauss-Newton step overshoots far from the solution)."""


@dataclass(frozen=True)
class CalibrationRunParams:
    """How the simulated calibration moves the hand and what it solves with.

    Attributes:
        poses: Poses with a detected board to collect (15-20 recommended).
        side: The hand holding the board (``"left"`` or ``"right"``).
        camera: Camera settings (640x480: sharper corners).
        board: The chessboard.
        board_offset: Gap between the hand's face and the board [m].
        rotation_range: The board turns by up to this about each axis of its reference orientation [rad].
        position_jitter: Its centre moves by up to this along each camera axis [m].
        neck_yaw, neck_pitch: Ranges of the neck posture per pose [rad] (yaw toward the holding arm's side:
            the sign is flipped for the left hand).
        arm_seed: Arm posture every IK starts from (right arm, shoulder to wrist [rad]; mirrored for the
            left): the hand raised in front of the face, its back towards the head.
        attempts_per_pose: Attempts allowed per wanted pose (IK misses, boards not detected).
        ik_iterations: Damped least-squares iterations per pose.
        ik_tolerance: IK stops below this error ``|log6|`` [m, rad].
        ik_damping: Damping of the least squares.
        encoder_noise: Standard deviation of the joint angle errors in the encoder FK ``A_i`` [rad].
        seed: Random seed.
        hand_eye: Checks of the solver.
        detection: Corner detection settings.
    """

    poses: int = 18
    side: str = "right"
    camera: CameraParams = field(default_factory=CameraParams.accuracy)
    board: ChessboardSpec = ChessboardSpec()
    board_offset: float = 0.005
    rotation_range: float = math.radians(30.0)
    position_jitter: float = 0.04
    neck_yaw: tuple[float, float] = (-0.4, -0.1)
    neck_pitch: tuple[float, float] = (0.35, 0.65)
    arm_seed: tuple[float, ...] = (-1.37, 0.04, 1.52, -0.47, -0.87, -0.93)
    attempts_per_pose: int = 8
    ik_iterations: int = 300
    ik_tolerance: float = 1e-4
    ik_damping: float = 1e-4
    encoder_noise: float = 0.0
    seed: int = 0
    hand_eye: HandEyeParams = HandEyeParams()
    detection: DetectionParams = DetectionParams()

    def __post_init__(self) -> None:
        if self.poses < 3:
            raise CalibrationError(f"calibration.poses = {self.poses}: need at least 3 (15-20 recommended)")
        if self.side not in ("left", "right"):
            raise CalibrationError(f"calibration.side = {self.side!r} must be 'left' or 'right'")
        if not (0.0 <= self.rotation_range <= math.pi / 2 and self.position_jitter >= 0.0):
            raise CalibrationError(
                f"calibration.rotation_range {self.rotation_range} must lie in [0, π/2] [rad] "
                f"and position_jitter {self.position_jitter} be >= 0 [m]"
            )
        if self.attempts_per_pose < 1 or self.ik_iterations < 1:
            raise CalibrationError("calibration.attempts_per_pose and ik_iterations must be >= 1")


@dataclass(frozen=True)
class CalibrationProgress:
    """Reported after every attempt.

    Attributes:
        accepted: Poses with a detected board so far.
        wanted: Poses wanted.
        attempts: Attempts so far.
        outcome: Of this attempt: ``"detected"``, ``"ik_failed"``, ``"out_of_view"`` or ``"not_detected"``.
    """

    accepted: int
    wanted: int
    attempts: int
    outcome: str


@dataclass(frozen=True)
class CollectedSamples:
    """Calibration poses collected in simulation.

    Attributes:
        samples: ``(A_i, B_i)`` of each accepted pose.
        configurations: The (true) configuration of each accepted pose.
        outcomes: Attempt outcome -> count.
        reprojection_rms: PnP reprojection RMS of each accepted pose [px].
    """

    samples: list[HandEyeSample]
    configurations: list[NDArray[np.float64]]
    outcomes: dict[str, int]
    reprojection_rms: list[float]


@dataclass(frozen=True)
class SimCalibration:
    """A hand-eye calibration run in simulation, against the truth.

    Attributes:
        result: The solver's result.
        extrinsic: The calibrated extrinsic (what perception loads), its ``calibration`` holding the figures.
        true_T_head_cam: The true mount (nominal · mount error).
        nominal_T_head_cam: The URDF's mount.
        error_translation, error_rotation: Calibrated against true [m, rad].
        nominal_error_translation, nominal_error_rotation: Nominal against true [m, rad].
        collected: The poses.
    """

    result: HandEyeResult
    extrinsic: Extrinsic
    true_T_head_cam: pin.SE3
    nominal_T_head_cam: pin.SE3
    error_translation: float
    error_rotation: float
    nominal_error_translation: float
    nominal_error_rotation: float
    collected: CollectedSamples


def pose_error(T_est: pin.SE3, T_true: pin.SE3) -> tuple[float, float]:
    """``(|t|, angle)`` of ``T_est⁻¹ T_true`` [m, rad]."""
    E = T_est.inverse() * T_true
    return float(np.linalg.norm(E.translation)), float(np.linalg.norm(pin.log3(E.rotation)))


def board_mount(
    board: ChessboardSpec, hand_half_width: float = 0.03, offset: float = 0.005, hand_centre_z: float = -0.07
) -> pin.SE3:
    """``T_hand_board`` of a board on the hand's +x face: printed side facing +x, squares centred on the hand.

    Board axes in the hand frame: ``x_b = y_h``, ``y_b = -z_h``, ``z_b = -x_h`` (into the board).
    """
    R = np.column_stack([[0.0, 1.0, 0.0], [0.0, 0.0, -1.0], [-1.0, 0.0, 0.0]])
    centre = np.array([hand_half_width + offset, 0.0, hand_centre_z])
    return pin.SE3(R, centre - R @ board.centre)


def hand_link(world: World, side: str) -> str:
    """Name of the link carrying ``side``'s gripper frame (its parent in the URDF)."""
    cfg = world.robot.config
    gripper = cfg.right_gripper if side == "right" else cfg.left_gripper
    parent = int(pb.getJointInfo(world.body, world.link_index[gripper], physicsClientId=world.client)[16])
    return next(name for name, idx in world.link_index.items() if idx == parent)


class _ArmIK:
    """Damped least-squares IK of a hand frame over the joints between the head's and the hand's chains."""

    def __init__(self, robot: Robot, hand: str, head: str, params: CalibrationRunParams) -> None:
        m = robot.model
        self.model, self.data, self.params = m, m.createData(), params
        self.hand = m.getFrameId(hand)
        self.head = m.getFrameId(head)
        j_hand, j_head = m.frames[self.hand].parentJoint, m.frames[self.head].parentJoint
        arm = [j for j in m.supports[j_hand] if j not in set(m.supports[j_head])]
        self.idx_q = np.array([m.joints[j].idx_q for j in arm])
        self.idx_v = np.array([m.joints[j].idx_v for j in arm])
        if len(params.arm_seed) != len(arm):
            raise CalibrationError(
                f"calibration.arm_seed has {len(params.arm_seed)} angles; the arm from "
                f"{head} to {hand} has {len(arm)} joints ({[m.names[j] for j in arm]})"
            )
        # Mirror the right arm's seed for the left: joints about x or z change sign, joints about y do not.
        mirror = [-1.0 if params.side == "left" and m.joints[j].shortname()[-1] in "XZ" else 1.0 for j in arm]
        self.seed = np.array(params.arm_seed) * np.array(mirror)

    def solve(self, q: NDArray[np.float64], T_head_hand: pin.SE3) -> tuple[NDArray[np.float64], float]:
        """``(q, |log6 error|)`` moving the arm joints of ``q`` so that the hand is at ``T_head_hand``."""
        m, d, p = self.model, self.data, self.params
        q = q.copy()
        q[self.idx_q] = self.seed
        lo, hi = m.lowerPositionLimit[self.idx_q], m.upperPositionLimit[self.idx_q]
        err_norm = math.inf
        for _ in range(p.ik_iterations):
            pin.framesForwardKinematics(m, d, q)
            oMdes = d.oMf[self.head] * T_head_hand
            iMd = d.oMf[self.hand].actInv(oMdes)
            err = pin.log6(iMd).vector
            err_norm = float(np.linalg.norm(err))
            if err_norm < p.ik_tolerance:
                break
            J = pin.computeFrameJacobian(m, d, q, self.hand, pin.LOCAL)[:, self.idx_v]
            J = -pin.Jlog6(iMd.inverse()) @ J
            dv = -J.T @ np.linalg.solve(J @ J.T + p.ik_damping * np.eye(6), err)
            n = float(np.linalg.norm(dv))
            if n > MAX_IK_STEP:
                dv *= MAX_IK_STEP / n
            q[self.idx_q] = np.clip(q[self.idx_q] + dv, lo, hi)
        return q, err_norm


def _random_rotation(rng: np.random.Generator, half_range: float) -> NDArray[np.float64]:
    """Rotation by independent uniform angles in ``[-half_range, half_range]`` about x, y and z."""
    a = rng.uniform(-half_range, half_range, 3)
    return pin.rpy.rpyToMatrix(float(a[0]), float(a[1]), float(a[2]))


def collect_samples(
    world: World,
    camera: HeadStereoCamera,
    board: HandChessboard,
    hand: str,
    params: CalibrationRunParams,
    progress: Callable[[CalibrationProgress], None] | None = None,
) -> CollectedSamples:
    """Move the hand through poses in view and record ``(A_i, B_i)`` (module docstring, step 2).

    The robot's joints are teleported (:meth:`World.set_configuration`); the board follows the hand.
    """
    robot = world.robot
    rng = np.random.default_rng(params.seed)
    head = camera.params.head_frame
    ik = _ArmIK(robot, hand, head, params)
    fk = robot.model.createData()
    X_nom = camera.T_head_left_nominal
    T_hand_board = board.T_hand_board
    q_start = robot.standing_at(world.scene.left, world.scene.right)
    i_yaw = 7 + robot.joint_names.index("neck_yaw")
    i_pitch = 7 + robot.joint_names.index("neck_pitch")
    flip = 1.0 if params.side == "right" else -1.0  # neck_yaw is given for the right hand
    samples: list[HandEyeSample] = []
    configs: list[NDArray[np.float64]] = []
    rms: list[float] = []
    outcomes = {"detected": 0, "ik_failed": 0, "out_of_view": 0, "not_detected": 0}
    corners_b = params.board.object_points()
    attempts = 0
    cam = camera.camera
    i_head, i_hand = robot.model.getFrameId(head), robot.model.getFrameId(hand)

    def head_hand(q: NDArray[np.float64]) -> pin.SE3:
        pin.framesForwardKinematics(robot.model, fk, q)
        return fk.oMf[i_head].inverse() * fk.oMf[i_hand]

    q_ref = q_start.copy()
    q_ref[ik.idx_q] = ik.seed
    q_ref[i_yaw], q_ref[i_pitch] = flip * float(np.mean(params.neck_yaw)), float(np.mean(params.neck_pitch))
    T_ref = X_nom.inverse() * head_hand(q_ref) * T_hand_board  # the board in the camera at the seed posture
    c_ref = T_ref.act(params.board.centre)
    while len(samples) < params.poses and attempts < params.poses * params.attempts_per_pose:
        attempts += 1
        q = q_start.copy()
        q[i_yaw] = flip * rng.uniform(*params.neck_yaw)
        q[i_pitch] = rng.uniform(*params.neck_pitch)
        R_cb = T_ref.rotation @ _random_rotation(rng, params.rotation_range)
        c = c_ref + rng.uniform(-params.position_jitter, params.position_jitter, 3)
        T_cam_board = pin.SE3(R_cb, c - R_cb @ params.board.centre)
        T_head_hand = X_nom * T_cam_board * T_hand_board.inverse()
        q, err = ik.solve(q, T_head_hand)
        outcome = "ik_failed"
        if err < IK_ACCEPT:
            T_cb = X_nom.inverse() * head_hand(q) * T_hand_board
            if not bool(np.all(cam.in_view(corners_b @ T_cb.rotation.T + T_cb.translation, margin=15.0))):
                outcome = "out_of_view"
            else:
                world.set_configuration(q)
                board.follow()
                det = detect_board(camera.render_left(), params.board, cam, params.detection)
                if det is None:
                    outcome = "not_detected"
                else:
                    outcome = "detected"
                    q_meas = q.copy()
                    if params.encoder_noise > 0.0:
                        q_meas[7:] += rng.normal(0.0, params.encoder_noise, len(q_meas) - 7)
                    samples.append(HandEyeSample(head_hand(q_meas), det.T_cam_board))
                    configs.append(q)
                    rms.append(det.reprojection_rms)
        outcomes[outcome] += 1
        if progress is not None:
            progress(CalibrationProgress(len(samples), params.poses, attempts, outcome))
    return CollectedSamples(samples, configs, outcomes, rms)


def _calibration_scene() -> Scene:
    return parse_scene(
        {
            "version": 1,
            "start": {"left": {"x": 0.0, "y": 0.095, "theta": 0.0}, "right": {"x": 0.0, "y": -0.095, "theta": 0.0}},
            "goal": {"x": 0.5, "y": 0.0, "theta": 0.0},
            "obstacles": [],
        }
    )


def collect_in_simulation(
    mount_error: MountError,
    params: CalibrationRunParams,
    robot: Robot,
    progress: Callable[[CalibrationProgress], None] | None = None,
) -> tuple[CollectedSamples, pin.SE3, pin.SE3]:
    """Build an empty world with the board on the hand and collect the poses (module docstring, steps 1-2).

    Returns:
        The samples, the true mount ``T_head_cam`` and the URDF's.
    """
    with build_world(_calibration_scene(), robot, WorldParams(ball_settle_time=0.0)) as world:
        camera = HeadStereoCamera(world, params.camera, mount_error)
        hand = hand_link(world, params.side)
        board = HandChessboard(
            world.client,
            world.body,
            world.link_index[hand],
            params.board,
            board_mount(params.board, offset=params.board_offset),
        )
        collected = collect_samples(world, camera, board, hand, params, progress)
        return collected, camera.T_head_left_true, camera.T_head_left_nominal


def calibrate_in_simulation(
    mount_error: MountError = MountError.of_size(0.02, math.radians(2.0)),
    params: CalibrationRunParams = CalibrationRunParams(),
    robot: Robot | None = None,
    progress: Callable[[CalibrationProgress], None] | None = None,
) -> SimCalibration:
    """Run the whole simulated calibration (module docstring) and compare with the true mount.

    Args:
        mount_error: The true mount's error against the URDF (the world config's camera mount error).
        params: Poses, board, camera, solver checks.
        robot: The robot model (default: :func:`stepopt.robot.load_robot`).
        progress: Called after every attempt.

    Raises:
        CalibrationError: too few poses could be collected, or the solver's checks fail (degenerate set,
            silent identity, residuals too large).
    """
    robot = load_robot() if robot is None else robot
    collected, X_true, X_nom = collect_in_simulation(mount_error, params, robot, progress)
    if len(collected.samples) < params.hand_eye.min_poses:
        raise CalibrationError(
            f"calibration: the board was detected in {len(collected.samples)} poses only "
            f"({collected.outcomes}); need {params.hand_eye.min_poses}: widen the pose ranges or allow "
            "more attempts"
        )
    result = calibrate_hand_eye(collected.samples, params.hand_eye)
    et, er = pose_error(result.T_head_cam, X_true)
    nt, nr = pose_error(X_nom, X_true)
    extra = {
        "simulation": {
            "error_translation_mm": 1e3 * et,
            "error_rotation_deg": math.degrees(er),
            "nominal_error_translation_mm": 1e3 * nt,
            "nominal_error_rotation_deg": math.degrees(nr),
            "mount_error": {"translation_m": list(mount_error.translation), "rotation_rad": list(mount_error.rotation)},
            "attempts": dict(collected.outcomes),
            "camera": f"{params.camera.width}x{params.camera.height}",
            "encoder_noise_rad": params.encoder_noise,
            "seed": params.seed,
        }
    }
    extrinsic = extrinsic_of(result, params.camera.head_frame, robot.config.left_camera, extra)
    return SimCalibration(result, extrinsic, X_true, X_nom, et, er, nt, nr, collected)
