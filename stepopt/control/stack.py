"""Prioritized stack of tasks: equations (1)-(5) of the paper, with joint limits on top.

Tasks are grouped by priority (1 = highest; tasks sharing a priority are
stacked into one level). With ``ė*_i = ṡ*_i - K_i e_i`` and
``J_i`` the stacked Jacobian of level i, the velocity is built level by level::

    q̇_i = q̇_{i-1} + (J_i P_{i-1})^{+λ} (ė*_i - J_i q̇_{i-1})        (3)
    P_i = I - (J^A_i)^+ J^A_i,   J^A_i = [J_1; ...; J_i]              (4), (5)

computed in reduced coordinates: ``Z_i`` is an orthonormal basis of the range
of ``P_i`` (``P_i = Z_i Z_iᵀ``), ``(J_i P_{i-1})^{+λ} = Z_{i-1} (J_i Z_{i-1})^{+λ}``
and ``Z_i = Z_{i-1} V_null(J_i Z_{i-1})``, one SVD per level (see
:mod:`stepopt.control.linalg`). The null space is exact (rank tolerance),
only the inverse is damped, so a level never changes what the levels above
achieve: ``J_k q̇_i = J_k q̇_k`` for ``k < i`` up to rounding.

Joint limits (position and velocity, as the box ``lo <= q̇_j <= hi`` of
:mod:`stepopt.control.limits`) are the highest-priority inequality, enforced
inside every level by saturation in the null space (Flacco, De Luca and
Khatib, 2012): if a level's update would take a joint out of its box, the
joint that leaves it first along the update is fixed at its bound (an
equality of higher priority than the task), and the level is solved again
in the remaining freedom; if that is not enough after ``max_saturations``
joints, the level's task velocity is scaled down (largest feasible scale
over the sets of fixed joints tried). ``q̇_0`` is the box point nearest to zero, so every level starts
feasible and the returned ``q̇`` always satisfies the box. Without active
limits this is exactly (3).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
import pinocchio as pin

from stepopt.control.config import SolverConfig
from stepopt.control.errors import ControlError
from stepopt.control.kinematics import Kinematics
from stepopt.control.limits import JointLimits
from stepopt.control.linalg import DampedSvd, damped_svd
from stepopt.control.task import Task

_BOX_TOL = 1e-10  # [rad/s] slack on the velocity box before a joint counts as violating


@dataclass(frozen=True)
class LevelReport:
    """Diagnostics of one priority level after :meth:`StackOfTasks.solve`.

    Attributes:
        priority: The level's priority (1 = highest).
        tasks: Names of its tasks.
        dim: Stacked task dimension ``m``.
        error: ``|e|`` of the level (mixed units: m and rad).
        residual: ``|J q̇_i - ė*|`` after the level (0 if fully achieved).
        rank: Rank of ``J_i P_{i-1}`` (directions the level could act on).
        sigma_min: Smallest singular value of ``J_i P_{i-1}`` (0 if it has none).
        free_dofs: Dimension of the null space left to the levels below.
        saturated: Joints fixed at a velocity bound while solving this level.
        scale: Fraction of the level's update kept (< 1 only when saturation was not enough).
    """

    priority: int
    tasks: tuple[str, ...]
    dim: int
    error: float
    residual: float
    rank: int
    sigma_min: float
    free_dofs: int
    saturated: tuple[str, ...]
    scale: float


class StackOfTasks:
    """Strict hierarchy of equality tasks under joint limits, on a Pinocchio model.

    Example::

        sot = StackOfTasks(robot.model)
        sot.add(FrameTask(robot.model, "l_sole", gain=100.0), priority=1)
        sot.add(ComTask(gain=100.0), priority=2)
        sot.add(PostureTask(robot.model, robot.q0_joints, gain=2.0), priority=3)
        qd, levels = sot.solve(q, dt=0.005)
        q = sot.integrate(q, qd, dt=0.005)
    """

    def __init__(
        self, model: pin.Model, config: SolverConfig = SolverConfig(), limits: JointLimits | None = None
    ) -> None:
        """Args:
        model: Pinocchio model with a free-flyer root (``q̇[:6]`` unbounded).
        config: Damping, rank tolerance and limit handling.
        limits: Joint limits (default: from the model's URDF limits).
        """
        if model.joints[1].nv != 6:
            raise ControlError(
                "StackOfTasks needs a free-flyer root joint: build the model with pin.JointModelFreeFlyer()"
            )
        self.model = model
        self.config = config
        self.limits = JointLimits.from_model(model) if limits is None else limits
        self.kinematics = Kinematics(model)
        self._tasks: dict[Task, int] = {}
        self._joint_names = tuple(model.names[j] for j in range(2, model.njoints))

    # --- composition ----------------------------------------------------------
    def add(self, task: Task, priority: int) -> None:
        """Add ``task`` at ``priority`` (1 = highest), or move it there if already present."""
        if int(priority) != priority or priority < 1:
            raise ControlError(f"task {task.name!r}: priority {priority} must be an integer >= 1 (1 is the highest)")
        self._tasks[task] = int(priority)

    def remove(self, task: Task) -> None:
        """Remove ``task`` (no error if absent)."""
        self._tasks.pop(task, None)

    def __contains__(self, task: Task) -> bool:
        return task in self._tasks

    @property
    def levels(self) -> tuple[tuple[int, tuple[Task, ...]], ...]:
        """``(priority, tasks)`` from the highest priority down, tasks in insertion order."""
        out: dict[int, list[Task]] = {}
        for task, p in self._tasks.items():
            out.setdefault(p, []).append(task)
        return tuple((p, tuple(out[p])) for p in sorted(out))

    # --- resolution -------------------------------------------------------------
    def solve(self, q: np.ndarray, dt: float) -> tuple[np.ndarray, tuple[LevelReport, ...]]:
        """Velocity ``q̇`` (nv,) that realises the hierarchy at ``q`` for a period ``dt`` [s].

        ``dt`` only enters the joint-limit box (a step of ``dt`` must stay within limits).

        Returns:
            ``(q̇, reports)``: ``q̇`` in Pinocchio's convention (base twist in the
            base frame, then joint rates) and one :class:`LevelReport` per level.
        """
        if not dt > 0.0:
            raise ControlError(f"solve: dt = {dt} must be > 0 [s]")
        cfg = self.config
        kin = self.kinematics
        kin.update(q)
        nv = kin.nv
        qd = np.zeros(nv)
        Z = np.eye(nv)
        box = None
        saturated: tuple[int, ...]
        if cfg.limits:
            box = self.limits.velocity_box(kin.q, dt, cfg)
            qd[6:] = np.clip(0.0, box[0], box[1])
        reports = []
        for priority, tasks in self.levels:
            terms = [t.evaluate(kin) for t in tasks]
            J = terms[0].J if len(terms) == 1 else np.vstack([t.J for t in terms])
            v = np.concatenate([t.velocity for t in terms])
            e = np.concatenate([t.error for t in terms])
            M = J @ Z
            r = v - J @ qd
            svd = damped_svd(M, cfg.damping, cfg.singular_damping, cfg.singular_threshold, cfg.rank_tolerance)
            if box is None:
                u, saturated, scale = svd.solve(r), (), 1.0
            else:
                u, saturated, scale = self._saturate(qd, Z, M, r, svd, box)
            qd = qd + Z @ u
            Z = Z @ svd.null_basis()
            reports.append(
                LevelReport(
                    priority=priority,
                    tasks=tuple(t.name for t in tasks),
                    dim=M.shape[0],
                    error=float(np.linalg.norm(e)),
                    residual=float(np.linalg.norm(J @ qd - v)),
                    rank=svd.rank,
                    sigma_min=svd.sigma_min if svd.rank else 0.0,
                    free_dofs=Z.shape[1],
                    saturated=tuple(self._joint_names[j] for j in saturated),
                    scale=scale,
                )
            )
        if box is not None:
            qd[6:] = np.clip(qd[6:], box[0], box[1])  # removes rounding below _BOX_TOL only
        return qd, tuple(reports)

    def _saturate(
        self,
        qd: np.ndarray,
        Z: np.ndarray,
        M: np.ndarray,
        r: np.ndarray,
        svd: DampedSvd,
        box: tuple[np.ndarray, np.ndarray],
    ) -> tuple[np.ndarray, tuple[int, ...], float]:
        """Level update ``u`` in the basis ``Z`` keeping ``q̇ + Z u`` inside the joint box.

        Saturation in the null space (SNS, Flacco et al. 2012): fix the joint
        that leaves the box first at its bound, ``(q̇ + Z u)_j = b_j``, i.e.
        ``u = u₀ + N u'`` with ``u₀ = L⁺ c`` and ``N`` a basis of ``ker L`` (``L``:
        rows of ``Z`` of the fixed joints), solve ``u' = (M N)^{+λ} (s r - M u₀)``
        and repeat. ``s`` is the task scale: 1 while saturation suffices; for
        every set of fixed joints the largest feasible ``s`` in [0, 1] is
        recorded, and if no set reaches ``s = 1`` (the task asks more than the
        limits allow) the solution with the largest scale is returned.
        """
        cfg = self.config
        lo, hi = box
        qj = qd[6:]
        Zj = Z[6:]
        a = np.zeros(Z.shape[1])  # u(s) = a + s b for the current set of fixed joints
        b = svd.solve(r)
        best: tuple[float, np.ndarray, tuple[int, ...]] = (-1.0, a, ())
        locked: list[int] = []
        values: list[float] = []
        for _ in range(cfg.max_saturations + 1):
            w = qj + Zj @ (a + b)
            over = w > hi + _BOX_TOL
            under = w < lo - _BOX_TOL
            bad = over | under
            if not bad.any():
                return a + b, tuple(locked), 1.0
            s = _max_scale(qj + Zj @ a, Zj @ b, lo, hi)
            if s > best[0]:
                best = (s, a + s * b, tuple(locked))
            if len(locked) >= cfg.max_saturations:
                break
            start = qj + Zj @ a if s >= 0.0 else qj
            d = w - start
            with np.errstate(divide="ignore", invalid="ignore"):
                ratio = np.where(over, (hi - start) / d, (lo - start) / d)
            ratio[~bad] = np.inf
            j = int(np.argmin(ratio))
            if j in locked:
                break
            locked.append(j)
            values.append(float(hi[j] if over[j] else lo[j]))
            Ls = damped_svd(Zj[locked], 0.0, 0.0, 0.0, cfg.rank_tolerance)
            if Ls.rank < len(locked):
                break
            u0 = Ls.solve(np.asarray(values) - qj[locked])
            N = Ls.null_basis()
            inner = damped_svd(M @ N, cfg.damping, cfg.singular_damping, cfg.singular_threshold, cfg.rank_tolerance)
            a = u0 - N @ inner.solve(M @ u0)
            b = N @ inner.solve(r)
        s, u, fixed = best
        return u, fixed, max(s, 0.0)

    def integrate(self, q: np.ndarray, qd: np.ndarray, dt: float) -> np.ndarray:
        """``q ⊕ q̇ dt`` on the configuration manifold (``pinocchio.integrate``; quaternion kept unit)."""
        return pin.integrate(self.model, q, qd * dt)


def _max_scale(x0: np.ndarray, d: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> float:
    """Largest ``s`` in [0, 1] with ``lo <= x0 + s d <= hi``; -1 if ``x0`` itself is outside."""
    if np.any(x0 > hi + _BOX_TOL) or np.any(x0 < lo - _BOX_TOL):
        return -1.0
    with np.errstate(divide="ignore", invalid="ignore"):
        up = np.where(d > 0.0, (hi - x0) / d, np.inf)
        down = np.where(d < 0.0, (lo - x0) / d, np.inf)
    return float(np.clip(min(up.min(initial=np.inf), down.min(initial=np.inf), 1.0), 0.0, 1.0))
