"""Online walking pattern generator: one preview-control step per control cycle.

:class:`PatternGenerator` holds the cart-table state, the step schedule and the
ZMP reference. Each :meth:`PatternGenerator.step` advances time by ``dt`` [s];
:meth:`PatternGenerator.sample` reports CoM, ZMP, feet and support phase at the
current time. :meth:`PatternGenerator.update_footprints` replaces the steps that
have not started: the preview controller keeps its state, so CoM position,
velocity and acceleration stay continuous; only the future ZMP reference (and
the future swing targets) change.

A step is *started* (committed) from its lift-off time on. An update that
changes a started step raises :class:`CommittedStepError`; an update that
repeats the committed steps unchanged is accepted.
"""

from __future__ import annotations

from collections.abc import Iterable, Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from stepopt.footsteps.step import Footstep, Side
from stepopt.walking.com_height import build_com_height
from stepopt.walking.errors import CommittedStepError, WalkingError
from stepopt.walking.gait import GaitParams, SwingArc
from stepopt.walking.preview import PreviewController
from stepopt.walking.schedule import Schedule, SupportPhase
from stepopt.walking.stance import Stance, as_stance, parse_footsteps
from stepopt.walking.swing import FootState, swing_state
from stepopt.walking.zmp_reference import ZmpReference, build_zmp_reference

COMMITTED_TOL = 1e-6
"""Tolerance [m, rad] within which a re-sent committed step counts as unchanged."""


@dataclass(frozen=True)
class WalkingSample:
    """Everything a controller needs at one control cycle.

    Attributes:
        t: Time since the start of the walk [s].
        com: CoM position ``(x, y, z)`` [m]; ``z = z_c`` except around steps that
            cross an obstacle (:mod:`stepopt.walking.com_height`).
        com_vel: CoM velocity [m/s].
        com_acc: CoM acceleration [m/s^2].
        zmp_ref: Reference ZMP ``(x, y)`` [m].
        zmp: ZMP of the cart-table model ``c - (z_c/g) c''`` [m].
        left: Left sole state.
        right: Right sole state.
        phase: Support phase.
        step_index: Index of the latest step that has started (-1 before the first);
            it stays ``i`` during the double support that follows step ``i``.
    """

    t: float
    com: np.ndarray
    com_vel: np.ndarray
    com_acc: np.ndarray
    zmp_ref: np.ndarray
    zmp: np.ndarray
    left: FootState
    right: FootState
    phase: SupportPhase
    step_index: int

    def foot(self, side: Side) -> FootState:
        """State of the ``side`` sole."""
        return self.left if side == "left" else self.right


class PatternGenerator:
    """ZMP preview-control pattern generator stepping at ``params.dt``.

    Example::

        pg = PatternGenerator(Stance.from_pose(), plan["footsteps"])
        while not pg.finished:
            s = pg.step()          # advance by dt, then read CoM, feet, ZMP
            ...                    # pg.update_footprints(new_plan["footsteps"]) at any time
    """

    def __init__(
        self,
        start: Stance | Mapping,
        footsteps: Iterable[Footstep | Mapping] | Mapping = (),
        params: GaitParams = GaitParams(),
        arcs: Sequence[SwingArc | None] | None = None,
    ) -> None:
        """Start standing on ``start`` with the CoM at rest above its midpoint.

        Args:
            start: Start stance (or ``{"left": {x, y, theta}, "right": {...}}``).
            footsteps: Steps to take, in order, sides alternating (footsteps,
                plan dicts ``{"side", "x", "y", "theta"}``, or a plan ``{"footsteps": [...]}``).
            params: Gait parameters.
            arcs: Swing-arc override of each step (``None``: the gait's default arc).
        """
        self.params = params
        self._k = 0
        start = as_stance(start)
        steps = tuple(parse_footsteps(footsteps))
        self._schedule = Schedule.nominal(params, start, steps, None if arcs is None else tuple(arcs))
        self._ref = build_zmp_reference(self._schedule)
        self._height = build_com_height(self._schedule, self._ref.end_time)
        self._N = params.preview_steps
        self._offsets = np.arange(1, self._N + 1)
        window = self._ref((self._offsets - 1) * params.dt)
        self._ctrl = PreviewController(params, start.midpoint, window)

    # --- time and status -------------------------------------------------
    @property
    def t(self) -> float:
        """Current time [s] (``k dt``)."""
        return self._k * self.params.dt

    @property
    def tick(self) -> int:
        """Current sample index ``k``."""
        return self._k

    @property
    def schedule(self) -> Schedule:
        """Current step schedule (footprints and lift-off times)."""
        return self._schedule

    @property
    def zmp_reference(self) -> ZmpReference:
        """Current ZMP reference."""
        return self._ref

    @property
    def footsteps(self) -> tuple[Footstep, ...]:
        """All steps of the current plan, committed ones first."""
        return self._schedule.steps

    @property
    def end_time(self) -> float:
        """Time [s] at which the ZMP reference reaches the final stance midpoint."""
        return self._ref.end_time

    @property
    def finished(self) -> bool:
        """True once ``end_time + preview_horizon`` has passed (the CoM has settled)."""
        return self.t >= self.end_time + self.params.preview_horizon - 1e-9

    def committed_steps(self) -> list[Footstep]:
        """Steps that have started (lifted off); they can no longer change."""
        return list(self._schedule.steps[: self._schedule.n_started(self.t)])

    @property
    def n_committed(self) -> int:
        """Number of started steps."""
        return self._schedule.n_started(self.t)

    # --- stepping -----------------------------------------------------------
    def step(self) -> WalkingSample:
        """Advance the cart-table by one ``dt`` and return the new sample.

        ``u_k = -G_i Σe - G_x x_k - Σ_j G_p(j) p_ref(t_k + j dt)``, ``x_{k+1} = A x_k + B u_k``.
        """
        dt = self.params.dt
        future = self._ref((self._k + self._offsets) * dt)
        self._ctrl.advance(self._ref(self._k * dt), future)
        self._k += 1
        return self.sample()

    def sample(self) -> WalkingSample:
        """State at the current time (no side effect)."""
        t = self.t
        x = self._ctrl.x
        z, dz, ddz = self._height(t)
        sched = self._schedule
        return WalkingSample(
            t=t,
            com=np.array([x[0, 0], x[0, 1], z]),
            com_vel=np.array([x[1, 0], x[1, 1], dz]),
            com_acc=np.array([x[2, 0], x[2, 1], ddz]),
            zmp_ref=self._ref(t),
            zmp=self._ctrl.zmp.copy(),
            left=self.foot_state("left", t),
            right=self.foot_state("right", t),
            phase=sched.phase(t),
            step_index=sched.n_started(t) - 1,
        )

    def foot_state(self, side: Side, t: float | None = None) -> FootState:
        """Pose and velocity of the ``side`` sole at ``t`` [s] (default now) under the current plan."""
        t = self.t if t is None else t
        sched = self._schedule
        i = sched.swinging(t)
        if i >= 0 and sched.steps[i].side == side:
            return swing_state(
                sched.foot_before(i, side),
                sched.steps[i],
                sched.arc(i),
                t - float(sched.lift_off[i]),
                float(sched.single_support[i]),
            )
        return FootState.standing(sched.foot_before(sched.n_started(t), side))

    # --- replanning -----------------------------------------------------------
    def update_footprints(
        self,
        footsteps: Iterable[Footstep | Mapping] | Mapping,
        start_index: int | None = None,
        arcs: Sequence[SwingArc | None] | None = None,
    ) -> None:
        """Replace the steps that have not started.

        Args:
            footsteps: New steps, in order; ``footsteps[0]`` is walk step ``start_index``.
            start_index: Walk index of ``footsteps[0]``. Default: the number of
                committed steps (``footsteps`` are then only the future steps).
                Pass 0 to send a whole plan; the committed prefix must then be unchanged.
            arcs: Swing-arc override of each of ``footsteps`` (default: none); the arcs of
                started steps are kept.

        Raises:
            CommittedStepError: a step that has started is changed.
            WalkingError: ``start_index`` leaves a gap, or sides do not alternate.

        The first new step keeps its nominal lift-off time (previous touch-down plus
        the double support, see :meth:`GaitParams.double_support_of`) if the old
        plan had a step of the same side there (the ZMP is already heading to the
        right sole); otherwise (the walk was ending, or the side changed) the ZMP
        reference is re-anchored at its current value and the step lifts off no
        earlier than ``initial_double_support`` from now. Steps that keep their side
        and lift off within ``preview_horizon`` keep their timing and crossing flag
        (single support, the double support before them, ZMP roll, CoM height) even
        if they now cross a bar or no longer do:
        the preview controller has already acted on it, and retiming them would jolt
        the CoM; so does a double support under way.
        """
        t = self.t
        old = self._schedule
        nc = old.n_started(t)
        if start_index is None:
            start_index = nc
        if not (0 <= start_index <= nc):
            raise WalkingError(
                f"update_footprints: start_index {start_index} must be in [0, {nc}] "
                f"({nc} steps have started); resend the steps from index {nc} or earlier"
            )
        new = parse_footsteps(footsteps, first_index=start_index)
        new_arcs: tuple[SwingArc | None, ...] = (None,) * len(new) if arcs is None else tuple(arcs)
        if len(new_arcs) != len(new):
            raise WalkingError(f"update_footprints: {len(new)} steps but {len(new_arcs)} swing arcs")
        overlap = min(nc - start_index, len(new))
        if nc - start_index > len(new):
            raise CommittedStepError(
                start_index + len(new),
                f"update_footprints: steps {start_index}..{nc - 1} have started but the update "
                f"gives only {len(new)} step(s) from index {start_index}; a started step cannot be removed",
            )
        for j in range(overlap):
            i = start_index + j
            if not new[j].same_pose(old.steps[i], COMMITTED_TOL):
                raise CommittedStepError(
                    i,
                    f"update_footprints: step {i} has started (lifted off at {old.lift_off[i]:.3f} s, "
                    f"now {t:.3f} s) and cannot change from {old.steps[i].to_json()} to "
                    f"{new[j].to_json()}; keep it, or send only the steps from index {nc}",
                )
        future = new[overlap:]
        future_arcs = new_arcs[overlap:]
        committed = old.steps[:nc]
        if future and committed and future[0].side == committed[-1].side:
            raise WalkingError(
                f"footsteps[{nc}].side: {future[0].side!r} repeats the side of committed step "
                f"{nc - 1}; sides must alternate"
            )
        P = self.params
        lo = list(old.lift_off[:nc])
        anchor = None
        min_end = 0.0
        continues = bool(future) and nc < old.n and old.steps[nc].side == future[0].side
        last_td = float(old.touch_down[nc - 1]) if nc else 0.0
        in_ds = t > last_td  # the ZMP has left the support sole of the last step (or never stood on one)
        assert old.crossing is not None  # set by Schedule.__post_init__
        cross = [bool(c) for c in old.crossing[:nc]]
        if future:
            horizon = t + P.preview_horizon

            def frozen(j: int) -> bool:
                """Step j keeps its timing: the preview controller has already acted on it."""
                return continues and j < old.n and float(old.lift_off[j]) < horizon

            # sides alternate from the same committed step, so step j keeps its side when frozen
            for m in range(len(future)):
                cross.append(bool(old.crossing[nc + m]) if frozen(nc + m) else P.is_crossing(future_arcs[m]))
            if nc:
                nominal = last_td + P.double_support_of(cross[nc - 1], cross[nc])
            else:
                nominal = P.initial_double_support
            if continues and (in_ds or frozen(nc)):
                first = float(old.lift_off[nc])
            elif continues or not in_ds:
                first = nominal
            else:
                first = max(nominal, t + P.initial_double_support)
            for m in range(len(future)):
                j = nc + m
                if m == 0:
                    lo.append(first)
                elif frozen(j):
                    lo.append(float(old.lift_off[j]))
                else:
                    lo.append(lo[-1] + P.single_support_of(cross[j - 1]) + P.double_support_of(cross[j - 1], cross[j]))
        if not continues and in_ds:
            anchor = (t, self._ref(t))
            min_end = t + P.double_support
        assert old.arcs is not None
        self._schedule = Schedule(
            P,
            old.start,
            tuple(committed) + tuple(future),
            np.array(lo, dtype=float),
            np.array(cross, dtype=bool),
            tuple(old.arcs[:nc]) + tuple(future_arcs),
        )
        self._ref = build_zmp_reference(self._schedule, anchor=anchor, min_end=min_end)
        lam_now = self._height.lam_at(t)
        height = build_com_height(self._schedule, self._ref.end_time)
        if abs(height.lam_at(t) - lam_now) > 1e-9:
            height = height.with_anchor(t, lam_now, P.replan_height_hold)
        self._height = height
