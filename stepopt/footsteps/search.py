"""Global footstep search: ARA* over footprints on the lattice, to seed the local NLP.

The NLP is local: its initial sequence decides which way round the obstacles the
plan goes (the paper's conclusion). This search finds that homotopy, and a step
count, by a graph search over footprints, where the stance-path seed of
:mod:`stepopt.footsteps.path` can only guess.

**States** are the last footprint ``(x, y, θ, side)`` on the grid of
:mod:`stepopt.footsteps.lattice`, plus, when bars are crossable, a flag (the last step
was short enough to stand beside a bar / was a stride over a bar) and, per bar, its
status: the footprints so far all lie wholly on its ``-`` or ``+`` side (it may still be
crossed), it was crossed and they now lie on the other side, or neither (it is an
obstacle to keep off). That is how the planner's NLP treats a crossed bar (every
footprint wholly on its assigned side of the bar's line), so a search plan is a
feasible point of that NLP.

**Successors** are the lattice moves of the other foot that pass the exact checks
(:mod:`stepopt.geometry.sat`): the new sole at least ``margins.obstacle + clearance``
from every hole and box and ``margins.bar + clearance`` from every bar (the sole's
distance to consecutive soles is built into the lattice). A step whose support-to-sole
segment crosses a bar's axis is the stride over it: it needs the longer crossing
bounds, a short step (``dx ≤ dx_max_beside_bar``) before it and after it, and the bar
must still be crossable; it is never the first nor the last step (the planner puts
the stride at ``1 ≤ j ≤ n - 2``). ``clearance`` (default 1 cm) covers the NLP's smooth
separations, which are conservative by up to ``(log N + log M)/k`` [m] (5.5 mm at
``k = 500`` for a sole and a box).

**Goal.** Expanding a footprint also tries to close the plan on the exact goal stance:
one step that makes the stance's midpoint and mean heading those of the goal (the
sole mirrored through the goal midpoint), or two steps onto the nominal goal stance
(``g ⊕ (0, ±w_nom/2, 0)``). These reach the goal exactly, so the NLP starts from a
feasible point at its goal and has only its lower-priority costs to improve. Where
neither fits (a cramped goal), a lattice step whose stance with the footprint is
within ``goal_xy`` / ``goal_theta`` of the goal also ends the search; the defaults
(1 cm, 0.02 rad: the planner's tolerance) make such a plan acceptable as it is, so
the NLP cannot end further from the goal than its seed.

**Search.** ARA* (Likhachev, Gordon, Thrun 2003): weighted A* with ``f = g + ε h``,
``ε`` lowered after each solution while the budget lasts, re-using the search tree.
Every edge costs one step; ``h`` is the admissible bound of :mod:`stepopt.footsteps.reach`,
so the returned plan has at most ``ε`` times the fewest steps on the lattice, and with
``ε = 1`` the fewest. Before searching, the relaxed reachability of
:func:`stepopt.footsteps.reach.reach_field` may prove that the goal cannot be reached
(``unreachable`` in milliseconds); otherwise, exhausting every lattice state inside the
search region without reaching the goal also answers ``unreachable``.
"""

from __future__ import annotations

import heapq
import math
import time
from dataclasses import dataclass, field
from typing import Any, Literal, Protocol

import numpy as np
from numpy.typing import NDArray

from stepopt.errors import SceneError
from stepopt.footsteps.bounds import StepBounds
from stepopt.footsteps.lattice import Lattice, LatticeParams, MoveTable, StepRules, build_lattice, move_table
from stepopt.footsteps.reach import (
    KAPPA,
    Grid,
    GuideBars,
    GuideParams,
    ProgressTable,
    StepExtents,
    free_raster,
    guide_field,
    progress_table,
    reach_field,
    turn_steps,
    turn_table,
)
from stepopt.footsteps.step import Footstep, Side
from stepopt.geometry.footprint import FootSize
from stepopt.geometry.obstacles import Bar
from stepopt.geometry.sat import (
    RoundedPolygons,
    point_polygon_distances,
    rect_halfplane_clearance,
    rect_polygon_overlaps,
)
from stepopt.geometry.se2 import wrap_angle
from stepopt.scene import Scene, StanceGoal

Status = Literal["found", "unreachable", "budget"]
FloatArray = NDArray[np.floating[Any]]
IntArray = NDArray[np.int64]

NORMAL, SHORT, AFTER = 0, 1, 2  # flag: last step long / short (may precede a stride) / a stride over a bar
BLOCKED, SIDE_NEG, SIDE_POS, CROSSED_NEG, CROSSED_POS = 0, 1, 2, 3, 4  # per-bar status
SIDE_NAMES: tuple[Side, Side] = ("left", "right")
SIGN = (1.0, -1.0)
M_MAX = 1000  # longest plan the turn bound is tabulated for [steps]
DENSE_STATES = 24_000_000  # up to this many states, costs-so-far live in an array (else a dict)


class ClearanceMargins(Protocol):
    """The verification margins [m] (:class:`stepopt.planner.config.Margins` fits)."""

    @property
    def feet(self) -> float: ...

    @property
    def obstacle(self) -> float: ...

    @property
    def bar(self) -> float: ...


@dataclass(frozen=True)
class SearchParams:
    """Parameters of the footstep search.

    Attributes:
        lattice: Resolution of the step set.
        epsilon: Initial ARA* inflation ``ε ≥ 1`` of the heuristic.
        epsilon_step: ``ε`` is lowered by this after each solution (anytime), down to 1.
        anytime: Keep improving after the first solution while the budget lasts.
        improve_time: Time allowed for improving after the first solution [s].
        max_expansions: Node budget.
        time_budget: Time budget of the whole search [s].
        padding: The search region is the bounding box of the start feet and the goal grown
            by this [m], then over the obstacles it meets (``detour``); ``unreachable`` means no path inside it.
        detour: The region covers the obstacles the padded box meets and this much beyond them [m] ...
        max_extension: ... up to this beyond the padded box [m].
        goal_xy: A lattice stance this close to the goal midpoint also ends the search [m].
        goal_theta: ... with its heading this close [rad].
        clearance: Extra distance beyond the verification margins [m] (module docstring).
        heuristic_resolution: Cell of the relaxed reachability grid [m].
        heuristic_subdivision: Its cells are rasterized in this many pixels a side (finer: a tighter bound).
        guide: Weight of the guide (an estimate of the steps along the shortest way a stance fits, turning
            to face it; not a bound) in the search order ``f = g + ε max(h, guide · h_guide)``. 0: order by
            the admissible bound alone, and the result's ``epsilon`` is ARA*'s suboptimality bound; > 0:
            much faster in traps, and no bound is claimed (``epsilon = inf``).
        guide_model: The guide's coarse stance model (cells, headings, step costs).
        cross_bars: Bars may be stepped over (else they are obstacles like holes).
        max_bars: At most this many bars are crossable (the others are obstacles).
        batch: Up to this many states are expanded together (one vectorized call for their successors).
        batch_slack: ... those whose key ``f`` is within this of the least [steps]. ``batch = 1`` is
            plain ARA* (one state at a time).
    """

    lattice: LatticeParams = field(default_factory=LatticeParams)
    epsilon: float = 1.25
    epsilon_step: float = 0.25
    anytime: bool = True
    improve_time: float = 0.01
    max_expansions: int = 50_000
    time_budget: float = 2.0
    padding: float = 1.5
    detour: float = 0.8
    max_extension: float = 2.0
    goal_xy: float = 0.01
    goal_theta: float = 0.02
    clearance: float = 0.01
    heuristic_resolution: float = 0.04
    heuristic_subdivision: int = 2
    guide: float = 1.0
    guide_model: GuideParams = field(default_factory=GuideParams)
    cross_bars: bool = True
    max_bars: int = 4
    batch: int = 16
    batch_slack: float = 0.5

    def __post_init__(self) -> None:
        if not self.epsilon >= 1.0:
            raise SceneError("search.epsilon", f"must be >= 1, got {self.epsilon}")
        if not self.epsilon_step > 0.0:
            raise SceneError("search.epsilon_step", f"must be > 0, got {self.epsilon_step}")
        for name in ("time_budget", "padding", "heuristic_resolution"):
            if not getattr(self, name) > 0.0:
                raise SceneError(f"search.{name}", f"must be > 0, got {getattr(self, name)}")
        for name in ("goal_xy", "goal_theta", "clearance", "improve_time", "detour", "max_extension"):
            if not getattr(self, name) >= 0.0:
                raise SceneError(f"search.{name}", f"must be >= 0, got {getattr(self, name)}")
        if self.heuristic_subdivision < 1:
            raise SceneError("search.heuristic_subdivision", f"must be >= 1, got {self.heuristic_subdivision}")
        if self.batch < 1:
            raise SceneError("search.batch", f"must be >= 1, got {self.batch}")
        if not self.batch_slack >= 0.0:
            raise SceneError("search.batch_slack", f"must be >= 0, got {self.batch_slack}")
        if self.max_expansions < 1:
            raise SceneError("search.max_expansions", f"must be >= 1, got {self.max_expansions}")


@dataclass(frozen=True)
class SearchResult:
    """Outcome of :meth:`FootstepSearch.search`.

    Attributes:
        status: ``found``; ``unreachable`` (proved by the relaxed reachability, or every lattice
            state of the region exhausted: no path); ``budget`` (nodes or time ran out first).
        footsteps: The plan (not the start stance), headings unwrapped along the chain; for
            ``budget``, the footsteps to the expanded state nearest the goal (by the heuristic).
        crossings: ``(obstacle index, step index)`` of each stride over a bar.
        expanded: Expanded states.
        generated: Successors that passed every check.
        time_ms: Wall time [ms].
        reason: What was found or why not, for people.
        epsilon: The plan has at most ``epsilon`` times the fewest steps on the lattice.
        goal_error: Distance [m] and heading error [rad] of the plan's final stance to the goal.
        proof: For ``unreachable``: ``"enclosed"`` (no footstep sequence reaches the goal at
            all), ``"relaxed"`` (none inside the search region), ``"lattice"`` (none on the
            lattice inside the region).
    """

    status: Status
    footsteps: tuple[Footstep, ...]
    crossings: tuple[tuple[int, int], ...]
    expanded: int
    generated: int
    time_ms: float
    reason: str
    epsilon: float = float("inf")
    goal_error: tuple[float, float] = (float("nan"), float("nan"))
    proof: str = ""

    @property
    def crossing_steps(self) -> set[int]:
        """Step indices of the strides over bars (for :func:`stepopt.planner.verify.verify_plan`)."""
        return {j for _, j in self.crossings}

    def to_json(self) -> dict:
        return {
            "status": self.status,
            "footsteps": [f.to_json() for f in self.footsteps],
            "crossings": [{"obstacle": k, "step": j} for k, j in self.crossings],
            "expanded": self.expanded,
            "generated": self.generated,
            "time_ms": self.time_ms,
            "reason": self.reason,
            "epsilon": self.epsilon,
            "proof": self.proof,
            "goal_error": {"xy": self.goal_error[0], "theta": self.goal_error[1]},
        }


class FootstepSearch:
    """The footstep search for one robot: step bounds, margins and parameters; lattices built on first use.

    Args:
        bounds: The NLP's step bounds (every successor satisfies them).
        margins: The verification margins (``PlannerConfig.margins``).
        params: Search parameters.
    """

    def __init__(self, bounds: StepBounds, margins: ClearanceMargins, params: SearchParams = SearchParams()) -> None:
        self.bounds = bounds
        self.margins = margins
        self.params = params
        self.extents = StepExtents.from_bounds(bounds)
        self.turns = turn_table(self.extents, M_MAX)
        self._lattices: dict[FootSize, Lattice] = {}
        self._progress: dict[bool, ProgressTable] = {}
        self._closing: tuple[FloatArray, FloatArray] | None = None
        self._tables: dict[tuple[FootSize, bool], MoveTable] = {}

    def progress(self, bars: bool) -> ProgressTable:
        """The direction-aware distance bound (:func:`stepopt.footsteps.reach.progress_table`), built once."""
        if bars not in self._progress:
            self._progress[bars] = progress_table(self.bounds, self.extents, bars)
        return self._progress[bars]

    def closing_steps(self) -> tuple[FloatArray, FloatArray]:
        """Valid ordinary steps ``q`` (n×3) of each foot (0 left, 1 right), sampled densely: the last steps of a
        plan, from which the guide's goal sources are made (built once)."""
        if self._closing is None:
            b = self.bounds
            out = []
            for side in SIDE_NAMES:
                lo, hi = b.box(side)
                Q = (
                    np.array(
                        np.meshgrid(
                            np.linspace(lo[0], hi[0], 9),
                            np.linspace(lo[1], hi[1], 5),
                            np.linspace(lo[2], hi[2], 9),
                            indexing="ij",
                        )
                    )
                    .reshape(3, -1)
                    .T
                )
                Q = Q[StepRules(b, FootSize(), 0.0).valid(side, Q)]
                out.append(Q)
            self._closing = (out[0], out[1])
        return self._closing

    def lattice(self, foot: FootSize) -> Lattice:
        """The lattice for soles of size ``foot`` (built once, about 0.2 s)."""
        if foot not in self._lattices:
            self._lattices[foot] = build_lattice(
                self.bounds, foot, self.margins.feet + self.params.clearance, self.params.lattice
            )
        return self._lattices[foot]

    def prepare(self, foot: FootSize = FootSize()) -> None:
        """Build every table a search for soles ``foot`` needs (lattice, move tables, progress bounds, closing
        steps; about 0.2-0.4 s), so that the first search does not pay for them."""
        for bars in (False, True):
            self.progress(bars)
            self.move_table(foot, bars)
        self.closing_steps()

    def move_table(self, foot: FootSize, bars: bool) -> MoveTable:
        """The lattice's moves as padded arrays (:func:`stepopt.footsteps.lattice.move_table`), built once."""
        key = (foot, bars)
        if key not in self._tables:
            self._tables[key] = move_table(self.lattice(foot), bars)
        return self._tables[key]

    def search(self, scene: Scene, first: Side | None = None) -> SearchResult:
        """Search footsteps from ``scene``'s start stance to its stance goal.

        Args:
            scene: A scene with a stance goal (replans: the scene started from the stance the
                committed steps leave, :func:`stepopt.planning.stance_after`).
            first: The foot that steps first (default: ``scene.first``, else either).

        Raises:
            SceneError: the goal is not a stance goal.
        """
        if not isinstance(scene.goal, StanceGoal):
            raise SceneError("goal", "the footstep search needs a stance goal {x, y, theta}")
        return self.problem(scene, first).run()

    def problem(self, scene: Scene, first: Side | None = None) -> SearchProblem:
        """The state space of one search (for :meth:`SearchProblem.run`, or to inspect it)."""
        if not isinstance(scene.goal, StanceGoal):
            raise SceneError("goal", "the footstep search needs a stance goal {x, y, theta}")
        return SearchProblem(self, scene, first or scene.first)


@dataclass
class _Goal:
    """Best way found to close the plan: cost, the state it leaves from, the closing footprints."""

    g: float = float("inf")
    parent: int = 0
    tail: list[tuple[int, FloatArray]] = field(default_factory=list)


class SearchProblem:
    """One search's state space: the scene's geometry and caches, successors, closings, heuristic, and the
    ARA* loop (:meth:`run`; see the module docstring). Made by :meth:`FootstepSearch.problem`."""

    def __init__(self, owner: FootstepSearch, scene: Scene, first: Side | None) -> None:
        self.t0 = time.perf_counter()
        p = owner.params
        self.p, self.scene, self.first = p, scene, first
        self.bounds, self.margins = owner.bounds, owner.margins
        self.lat = owner.lattice(scene.foot)
        self.rules = self.lat.rules
        self.half = scene.foot.half_extents
        self.goal = scene.goal.pose  # type: ignore[union-attr]
        self.w2 = 0.5 * owner.bounds.width_nominal
        lp = p.lattice
        self.h, self.K, self.dth = lp.xy_resolution, lp.headings, lp.dtheta
        self.cos = np.cos(np.arange(self.K) * self.dth)
        self.sin = np.sin(np.arange(self.K) * self.dth)

        obstacles = scene.obstacles
        hole_idx = [i for i, o in enumerate(obstacles) if not isinstance(o, Bar)]
        bar_idx = [i for i, o in enumerate(obstacles) if isinstance(o, Bar)]
        self.holes = RoundedPolygons.from_obstacles([obstacles[i] for i in hole_idx])
        self.bars = RoundedPolygons.from_obstacles([obstacles[i] for i in bar_idx])
        self.cross_idx = bar_idx[: p.max_bars] if p.cross_bars else []
        self.nb = len(self.cross_idx)
        self.bar_a = np.array([[obstacles[i].x0, obstacles[i].y0] for i in self.cross_idx]).reshape(-1, 2)  # type: ignore[union-attr]
        self.bar_b = np.array([[obstacles[i].x1, obstacles[i].y1] for i in self.cross_idx]).reshape(-1, 2)  # type: ignore[union-attr]
        d = self.bar_b - self.bar_a
        d = d / np.maximum(np.linalg.norm(d, axis=1, keepdims=True), 1e-12)
        self.bar_n = np.column_stack([-d[:, 1], d[:, 0]]) if self.nb else np.zeros((0, 2))
        self.bar_r = np.array([obstacles[i].radius for i in self.cross_idx])  # type: ignore[union-attr]
        self.m_hole = owner.margins.obstacle + p.clearance
        self.m_bar = owner.margins.bar + p.clearance

        # Region and caches.
        pts = np.array([scene.left[:2], scene.right[:2], self.goal[:2]])
        lo, hi = pts.min(axis=0) - p.padding, pts.max(axis=0) + p.padding
        lo, hi = self._extend_region(lo, hi, RoundedPolygons.from_obstacles(obstacles))
        self.i0, self.j0 = int(math.floor(lo[0] / self.h)), int(math.floor(lo[1] / self.h))
        self.NX = int(math.ceil(hi[0] / self.h)) - self.i0 + 1
        self.NY = int(math.ceil(hi[1] / self.h)) - self.j0 + 1
        self.free = np.zeros((self.NX, self.NY, self.K), dtype=np.uint8)  # 0 unknown, 1 free, 2 blocked
        self.cell_state = np.zeros((self.NX, self.NY), dtype=np.uint8)  # 0 unknown, 1 free, 2 blocked, 3 mixed
        self.barside = np.zeros((self.nb, self.NX, self.NY, self.K), dtype=np.int8)
        self.NF = 3 if self.nb else 1
        self.NS = 5**self.nb

        # Heuristic.
        ext = owner.extents
        self.dc, self.bonus_c, d1, self.bonus_1 = ext.per_step(self.nb > 0)
        self.e = ext.e
        self.T = owner.turns
        hr = p.heuristic_resolution
        shape = (int(math.ceil((hi[0] - lo[0]) / hr)) + 1, int(math.ceil((hi[1] - lo[1]) / hr)) + 1)
        feet = np.array([scene.left, scene.right])
        self.raster = raster = free_raster(
            Grid((lo[0], lo[1]), hr, shape),
            [obstacles[i] for i in hole_idx],
            self.half[1] + owner.margins.obstacle,
            feet[:, :2],
            sub=p.heuristic_subdivision,
        )
        d1_max = max(ext.d_1, ext.d_1_cross) if self.nb else ext.d_1
        self.field_p = reach_field(raster, 0.5 * d1_max, d1, self.goal[:2], 0.5 * ext.d_1 + p.goal_xy, feet[:, :2])
        self.guide = None
        if p.guide > 0.0:
            self.guide = guide_field(
                raster.grid,
                self.holes,
                self.half[1] + owner.margins.obstacle,
                self._closing_sources(owner.closing_steps()),
                p.guide_model,
                self._guide_bars(bar_idx),
            )
        self.e_tol = self.e + p.goal_xy
        self.prog = owner.progress(self.nb > 0)
        self.heading = np.arange(self.K) * self.dth
        kk = np.arange(self.K)
        self.off_x = np.array([SIGN[si] * self.w2 * self.sin for si in (0, 1)])  # (2, K)
        self.off_y = np.array([-SIGN[si] * self.w2 * self.cos for si in (0, 1)])
        dth = np.arctan2(np.sin(self.goal[2] - kk * self.dth), np.cos(self.goal[2] - kk * self.dth))
        self.turn_k = np.array([turn_steps(self.T, 1 - si, dth, p.goal_theta) for si in (0, 1)])
        self.table = owner.move_table(scene.foot, self.nb > 0)
        # a footprint further than this from the goal midpoint has no closing (one step of either kind, then
        # the nominal half width; the region closing's stance midpoint is within goal_xy of it)
        d1_any = max(ext.d_1, ext.d_1_cross) if self.nb else ext.d_1
        self.close_r = d1_any + self.w2 + p.goal_xy + 1e-6
        self.region_r = 0.5 * d1_any + p.goal_xy + 1e-6
        self.cell_i, _ = self.field_p.grid.cell((np.arange(self.NX) + self.i0) * self.h, np.zeros(self.NX))
        _, self.cell_j = self.field_p.grid.cell(np.zeros(self.NY), (np.arange(self.NY) + self.j0) * self.h)

        total = self.NX * self.NY * self.K * 2 * self.NF * self.NS
        self.dense = total <= DENSE_STATES
        self.gd = np.zeros(total if self.dense else 0, dtype=np.uint16)  # g + 1 (0: not reached)
        self.g: dict[int, float] = {}
        self.hv: dict[int, float] = {}
        self.ht: dict[int, float] = {}
        self.ho: dict[int, float] = {}  # the order term (the bound, or the guide)
        self.parent: dict[int, int] = {}
        self.best = _Goal()
        self.expanded = 0
        self.generated = 0
        self.starts: dict[int, tuple[int, FloatArray, int]] = {}  # key -> (side index, pose, status)

    def _extend_region(self, lo: FloatArray, hi: FloatArray, polys: RoundedPolygons) -> tuple[FloatArray, FloatArray]:
        """The region grown over the obstacles it meets, by ``detour`` beyond them (at most ``max_extension``
        beyond the padded box): a way round an obstacle that the padded box cuts (a U's arm) stays inside."""
        p = self.p
        if not polys.count or p.max_extension <= 0.0:
            return lo, hi
        V = polys.vertices
        blo = V.min(axis=1) - polys.radii[:, None]
        bhi = V.max(axis=1) + polys.radii[:, None]
        meet = np.all((blo <= hi) & (bhi >= lo), axis=1)
        if not meet.any():
            return lo, hi
        new_lo = np.maximum(np.minimum(lo, blo[meet].min(axis=0) - p.detour), lo - p.max_extension)
        new_hi = np.minimum(np.maximum(hi, bhi[meet].max(axis=0) + p.detour), hi + p.max_extension)
        return new_lo, new_hi

    def closing_footprints(self, steps: tuple[FloatArray, FloatArray]) -> list[tuple[int, FloatArray, int]]:
        """Footprints from which a plan closes on the goal: ``(foot si, poses (n×3), steps left)``.

        For each valid step ``q`` of the closing foot ``sj`` (``steps[sj]``): the footprint ``p`` of the
        other foot from which ``q`` is the mirrored closing (``θ_p = θ_g - q_θ/2``,
        ``p_xy = g - R(θ_p) q_xy / 2``: one step) and the one from which ``q`` lands on the nominal goal
        sole ``N_sj = g ⊕ (0, ±w/2)`` (``p = N_sj ⊕ q⁻¹``, then one step in place: two steps).
        """
        g = self.goal
        out = []
        for sj in (0, 1):
            q = steps[sj]
            th = g[2] - 0.5 * q[:, 2]
            c, s = np.cos(th), np.sin(th)
            out.append(
                (
                    1 - sj,
                    np.column_stack(
                        [g[0] - 0.5 * (c * q[:, 0] - s * q[:, 1]), g[1] - 0.5 * (s * q[:, 0] + c * q[:, 1]), th]
                    ),
                    1,
                )
            )
            nx_ = g[0] - math.sin(g[2]) * SIGN[sj] * self.w2
            ny_ = g[1] + math.cos(g[2]) * SIGN[sj] * self.w2
            th = g[2] - q[:, 2]
            c, s = np.cos(th), np.sin(th)
            out.append(
                (1 - sj, np.column_stack([nx_ - (c * q[:, 0] - s * q[:, 1]), ny_ - (s * q[:, 0] + c * q[:, 1]), th]), 2)
            )
        return out

    def _guide_bars(self, bar_idx: list[int]) -> GuideBars:
        """Every bar for the guide; those the search may cross are crossable (the rest are kept off)."""
        bars = [o for o in (self.scene.obstacles[i] for i in bar_idx) if isinstance(o, Bar)]
        return GuideBars(
            np.array([[o.x0, o.y0] for o in bars], dtype=np.float64).reshape(-1, 2),
            np.array([[o.x1, o.y1] for o in bars], dtype=np.float64).reshape(-1, 2),
            np.array([o.radius for o in bars], dtype=np.float64),
            np.array([i in self.cross_idx for i in bar_idx], dtype=bool),
            self.margins.bar,
            self.half[1] + self.margins.bar,
        )

    def _closing_sources(self, steps: tuple[FloatArray, FloatArray]) -> FloatArray:
        """The guide's sources (k×4): virtual stance centre, heading and steps left of each closing footprint."""
        out = []
        for si, P, cost in self.closing_footprints(steps):
            c, s = np.cos(P[:, 2]), np.sin(P[:, 2])
            out.append(
                np.column_stack(
                    [
                        P[:, 0] + SIGN[si] * self.w2 * s,
                        P[:, 1] - SIGN[si] * self.w2 * c,
                        P[:, 2],
                        np.full(len(P), float(cost)),
                    ]
                )
            )
        return np.vstack(out)

    # ------------------------------------------------------------ encoding
    def encode(
        self, ix: IntArray, iy: IntArray, k: IntArray, si: IntArray | int, flag: IntArray | int, st: IntArray | int
    ) -> IntArray:
        return ((((ix * self.NY + iy) * self.K + k) * 2 + si) * self.NF + flag) * self.NS + st

    def decode(self, key: int) -> tuple[int, int, int, int, int, int]:
        key, st = divmod(key, self.NS)
        key, flag = divmod(key, self.NF)
        key, si = divmod(key, 2)
        key, k = divmod(key, self.K)
        ix, iy = divmod(key, self.NY)
        return ix, iy, k, si, flag, st

    def pose_of(self, key: int) -> tuple[int, FloatArray, int, int]:
        """Side index, pose, flag and bar status of a state (start states are off the grid)."""
        if key < 0:
            si, pose, st = self.starts[key]
            return si, pose, NORMAL, st
        ix, iy, k, si, flag, st = self.decode(key)
        return si, np.array([(ix + self.i0) * self.h, (iy + self.j0) * self.h, k * self.dth]), flag, st

    # ------------------------------------------------------------ geometry
    def _fill(self, ix: IntArray, iy: IntArray, k: IntArray) -> None:
        """Obstacle checks of the soles at grid states, into the caches.

        A cell is first classified by the exact distance ``d`` of its centre to the obstacles (less their
        margins): ``d ≥ r`` (``r`` the sole's half diagonal) clears every heading, ``d < b`` (its half
        width: the sole contains that disc) blocks every heading, and only between are the soles checked
        exactly, heading by heading (:mod:`stepopt.geometry.sat`).
        """
        cs = self.cell_state[ix, iy]
        new = cs == 0
        if new.any():
            cells = np.unique(ix[new] * self.NY + iy[new])
            self._classify(cells // self.NY, cells % self.NY)
            cs = self.cell_state[ix, iy]
        mixed = np.nonzero(cs == 3)[0]
        if mixed.size == 0:
            return
        ix, iy, k = ix[mixed], iy[mixed], k[mixed]
        P = np.column_stack([(ix + self.i0) * self.h, (iy + self.j0) * self.h, k * self.dth])
        hit = np.zeros(len(P), dtype=bool)
        if self.holes.count:
            hit |= rect_polygon_overlaps(P, self.half, self.holes, self.m_hole).any(axis=1)
        if self.bars.count:
            hit |= rect_polygon_overlaps(P, self.half, self.bars, self.m_bar).any(axis=1)
        self.free[ix, iy, k] = np.where(hit, 2, 1)
        if self.nb:
            self.barside[:, ix, iy, k] = self._bar_codes(P)

    def _classify(self, cx: IntArray, cy: IntArray) -> None:
        """Classify cells (module :meth:`_fill`): 1 every heading free, 2 every heading blocked, 3 mixed."""
        pts = np.column_stack([(cx + self.i0) * self.h, (cy + self.j0) * self.h])
        clear = np.full(len(pts), np.inf)
        r = math.hypot(*self.half)
        for polys, margin in ((self.holes, self.m_hole), (self.bars, self.m_bar)):
            if not polys.count:
                continue
            gap = (
                np.hypot(pts[:, None, 0] - polys.centres[None, :, 0], pts[:, None, 1] - polys.centres[None, :, 1])
                - polys.reach[None]
                - margin
            )
            ii, jj = np.nonzero(gap < r)
            if ii.size:
                d = point_polygon_distances(pts[ii], polys.subset(jj)) - margin
                np.minimum.at(clear, ii, d)
        code = np.where(clear >= r + 1e-12, 1, np.where(clear < self.half[1] - 1e-12, 2, 3)).astype(np.uint8)
        self.cell_state[cx, cy] = code
        sure = np.nonzero(code != 3)[0]
        if sure.size:
            self.free[cx[sure], cy[sure], :] = code[sure, None]
            if self.nb:
                n = sure.size
                ks = np.tile(np.arange(self.K), n)
                P = np.column_stack([np.repeat(pts[sure], self.K, axis=0), ks * self.dth])
                self.barside[:, np.repeat(cx[sure], self.K), np.repeat(cy[sure], self.K), ks] = self._bar_codes(P)

    def _bar_codes(self, P: FloatArray, margin: float | None = None) -> NDArray[np.int8]:
        """``(nb, N)``: +1 / -1 where the sole lies wholly on the bar's ``±n`` side with the margin, else 0."""
        m = self.m_bar if margin is None else margin
        out = np.zeros((self.nb, len(P)), dtype=np.int8)
        for b in range(self.nb):
            pos = rect_halfplane_clearance(P, self.half, self.bar_a[b], self.bar_n[b]) - self.bar_r[b]
            neg = rect_halfplane_clearance(P, self.half, self.bar_a[b], -self.bar_n[b]) - self.bar_r[b]
            out[b] = np.where(pos >= m, 1, np.where(neg >= m, -1, 0))
        return out

    def _crosses(self, x0: float, y0: float, x1: FloatArray, y1: FloatArray) -> NDArray[np.bool_]:
        """``(nb, N)``: whether the segment from ``(x0, y0)`` to ``(x1, y1)`` meets each bar's axis segment.

        Orientation test: ``[A, B]`` and ``[P, Q]`` meet iff ``A, B`` are not strictly on one side of
        line ``PQ`` and ``P, Q`` are not strictly on one side of line ``AB``.
        """
        out = np.zeros((self.nb, np.size(x1)), dtype=bool)
        for b in range(self.nb):
            (px, py), (qx, qy) = self.bar_a[b], self.bar_b[b]
            ex, ey = qx - px, qy - py
            d1 = ex * (y0 - py) - ey * (x0 - px)
            d2 = ex * (y1 - py) - ey * (x1 - px)
            fx, fy = x1 - x0, y1 - y0
            d3 = fx * (py - y0) - fy * (px - x0)
            d4 = fx * (qy - y0) - fy * (qx - x0)
            out[b] = (d1 * d2 <= 0.0) & (d3 * d4 <= 0.0)
        return out

    def _transition(
        self,
        st: IntArray | int,
        flag: IntArray | int,
        sc: NDArray[np.int8],
        crosses: NDArray[np.bool_],
        normal: NDArray[np.bool_],
        crossing: NDArray[np.bool_],
        short: NDArray[np.bool_],
    ) -> tuple[NDArray[np.bool_], IntArray, IntArray]:
        """Which steps are allowed, with their new flag and bar status (module docstring).

        ``st`` and ``flag`` are the support's (one per step, or one for all).
        """
        n = normal.size
        st = np.asarray(st)
        flag = np.asarray(flag)
        ok = np.ones(n, dtype=bool)
        st2 = np.zeros(n, dtype=np.int64)
        stride = np.zeros(n, dtype=bool)
        for b in range(self.nb):
            code = (st // 5**b) % 5
            cr = crosses[b]
            side = (code == SIDE_NEG) | (code == SIDE_POS)
            s = np.where((code == SIDE_NEG) | (code == CROSSED_NEG), -1, 1)
            stay = side & (sc[b] == s) & ~cr
            cross = side & (sc[b] == -s) & cr
            ok &= np.where(code == BLOCKED, ~cr, np.where(side, ~cr | cross, (sc[b] == s) & ~cr))
            stride |= cross
            flipped = np.where(s < 0, CROSSED_POS, CROSSED_NEG)
            new = np.where(side, np.where(stay, code, np.where(cross, flipped, BLOCKED)), code)
            st2 += new * 5**b
        ok &= np.where(flag == AFTER, normal & short & ~stride, np.where(stride, crossing & (flag == SHORT), normal))
        flag2 = np.where(stride, AFTER, np.where(short, SHORT, NORMAL)) if self.nb else np.zeros(n, dtype=np.int64)
        return ok, flag2.astype(np.int64), st2

    def _check(
        self, support: FloatArray, flag: int, st: int, sj: int, poses: FloatArray
    ) -> tuple[NDArray[np.bool_], IntArray, IntArray]:
        """Exact checks of off-grid steps of foot ``sj`` from ``support`` (first steps, closing steps)."""
        P = np.asarray(poses, dtype=float).reshape(-1, 3)
        c, s = math.cos(support[2]), math.sin(support[2])
        dx, dy = P[:, 0] - support[0], P[:, 1] - support[1]
        Q = np.column_stack(
            [c * dx + s * dy, -s * dx + c * dy, np.arctan2(np.sin(P[:, 2] - support[2]), np.cos(P[:, 2] - support[2]))]
        )
        side = SIDE_NAMES[sj]
        normal = self.rules.valid(side, Q)
        crossing = self.rules.valid(side, Q, crossing=True) if self.nb else np.zeros(len(P), dtype=bool)
        short = self.rules.short(Q)
        ok = normal | crossing
        if self.holes.count:
            ok &= ~rect_polygon_overlaps(P, self.half, self.holes, self.m_hole).any(axis=1)
        if self.bars.count:
            ok &= ~rect_polygon_overlaps(P, self.half, self.bars, self.m_bar).any(axis=1)
        if self.nb:
            sc = self._bar_codes(P)
            crosses = self._crosses(float(support[0]), float(support[1]), P[:, 0], P[:, 1])
            ok2, flag2, st2 = self._transition(st, flag, sc, crosses, normal, crossing, short)
            return ok & ok2, flag2, st2
        return ok & normal, np.zeros(len(P), dtype=np.int64), np.zeros(len(P), dtype=np.int64)

    # ------------------------------------------------------------ heuristic
    def heuristic(
        self, x: FloatArray, y: FloatArray, th: FloatArray, si: IntArray | int, flag: IntArray | int
    ) -> tuple[FloatArray, FloatArray]:
        """Lower bounds on the steps left from footprints ``(x, y, θ)`` of foot ``si`` (reach module).

        Returns the integer bound (``inf`` where the relaxed reachability shows no way to the goal)
        and the continuous one it rounds up (used to break ties and to inflate).
        """
        x, y, th = np.asarray(x, float), np.asarray(y, float), np.asarray(th, float)
        sgn = np.where(np.asarray(si) == 0, 1.0, -1.0)
        cx, cy = x + sgn * self.w2 * np.sin(th), y - sgn * self.w2 * np.cos(th)
        dth = np.arctan2(np.sin(self.goal[2] - th), np.cos(self.goal[2] - th))
        m_turn = turn_steps(self.T, 1 - np.asarray(si), dth, self.p.goal_theta)
        h, cont, self._order = self._combine(
            cx, cy, th, si, self.field_p.lookup(x, y), m_turn, np.asarray(flag) == SHORT
        )
        return h, cont

    def _combine(
        self,
        cx: FloatArray,
        cy: FloatArray,
        th: FloatArray,
        si: IntArray | int,
        Gp: FloatArray,
        m_turn: NDArray[np.int64],
        short: NDArray[np.bool_],
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """``max`` of the distance (plain and direction-aware), reachability and turn bounds (reach module);
        the continuous distance bound (ties); and the search order ``max(h, guide)``."""
        ux, uy = self.goal[0] - cx, self.goal[1] - cy
        d = np.hypot(ux, uy)
        need = d - self.e_tol - np.where(short, self.bonus_c, 0.0)
        m_dist = need / self.dc
        need_dir = d - self.e_tol  # the progress table already lets every step be a stride
        m_dir = np.where(need_dir > 0.0, self.prog.lookup(1 - np.asarray(si), np.arctan2(uy, ux) - th, need_dir), 0)
        finite = np.isfinite(Gp)
        m_geo = (np.where(finite, Gp, 0.0) - KAPPA * np.where(short, self.bonus_1, 0.0)) / self.field_p.per_step
        cont = np.maximum(m_dist, 0.0)
        h = np.maximum(np.maximum(np.maximum(np.ceil(m_dist - 1e-9), np.ceil(m_geo - 1e-9)), m_turn), m_dir)
        h = np.where(finite, np.maximum(h, 0.0), np.inf)
        if self.guide is not None:
            est = self.guide.lookup(cx, cy, th)
            return h, cont, np.maximum(h, np.where(np.isfinite(est), self.p.guide * est, 0.0))
        return h, cont, h

    def _heuristic_grid(
        self, ix: IntArray, iy: IntArray, k: IntArray, sj: IntArray | int, flag: IntArray
    ) -> tuple[FloatArray, FloatArray, FloatArray]:
        """:meth:`_combine` of grid states (foot ``sj``), from tables per heading bin and cell."""
        cx = (ix + self.i0) * self.h + self.off_x[sj, k]
        cy = (iy + self.j0) * self.h + self.off_y[sj, k]
        Gp = self.field_p.distance[self.cell_i[ix], self.cell_j[iy]]
        return self._combine(cx, cy, self.heading[k], sj, Gp, self.turn_k[sj, k], flag == SHORT)

    # ------------------------------------------------------------ successors
    def successors(self, key: int) -> tuple[IntArray, FloatArray, IntArray, IntArray, int]:
        """Allowed successors of a state: keys, poses (n×3), flags, statuses, and the swinging foot."""
        si, pose, flag, st = self.pose_of(key)
        if key < 0:
            out = self._start_successors(pose, flag, st, 1 - si)
        else:
            out = self._expand(np.array([key], dtype=np.int64))
        _, keys, ix2, iy2, k2, _, flag2, st2 = out
        poses = np.column_stack([(ix2 + self.i0) * self.h, (iy2 + self.j0) * self.h, k2 * self.dth])
        if key < 0:
            poses[:, 2] = pose[2] + np.arctan2(np.sin(poses[:, 2] - pose[2]), np.cos(poses[:, 2] - pose[2]))
        return keys, poses, flag2, st2, 1 - si

    def _expand(self, parents: IntArray) -> tuple[IntArray, ...]:
        """Allowed successors of the grid states ``parents`` (keys ≥ 0), all in one vectorized pass.

        Returns, per successor: the index of its parent in ``parents``, its key, cells ``ix, iy``, heading
        bin, foot, flag and bar status.
        """
        NS, NF, K, NY = self.NS, self.NF, self.K, self.NY
        st, r = parents % NS, parents // NS
        fl, r = r % NF, r // NF
        si, r = r % 2, r // 2
        k, r = r % K, r // K
        iy, ix = r % NY, r // NY
        sj = 1 - si
        T = self.table
        ix2 = ix[:, None] + T.di[k, sj, fl]
        iy2 = iy[:, None] + T.dj[k, sj, fl]
        valid = T.valid[k, sj, fl] & (ix2 >= 0) & (ix2 < self.NX) & (iy2 >= 0) & (iy2 < NY)
        b, m = np.nonzero(valid)
        ix2, iy2 = ix2[b, m], iy2[b, m]
        kb, sb, fb = k[b], sj[b], fl[b]
        k2 = T.k2[kb, sb, fb, m]
        fr = self.free[ix2, iy2, k2]
        unknown = fr == 0
        if unknown.any():
            self._fill(ix2[unknown], iy2[unknown], k2[unknown])
            fr = self.free[ix2, iy2, k2]
        ok = fr == 1
        b, m, ix2, iy2, k2, kb, sb, fb = b[ok], m[ok], ix2[ok], iy2[ok], k2[ok], kb[ok], sb[ok], fb[ok]
        if self.nb:
            sc = self.barside[:, ix2, iy2, k2]
            x0, y0 = (ix[b] + self.i0) * self.h, (iy[b] + self.j0) * self.h
            crosses = self._crosses(x0, y0, (ix2 + self.i0) * self.h, (iy2 + self.j0) * self.h)
            ok, flag2, st2 = self._transition(
                st[b], fl[b], sc, crosses, T.normal[kb, sb, fb, m], T.crossing[kb, sb, fb, m], T.short[kb, sb, fb, m]
            )
            b, ix2, iy2, k2, sb, flag2, st2 = b[ok], ix2[ok], iy2[ok], k2[ok], sb[ok], flag2[ok], st2[ok]
        else:
            flag2 = st2 = np.zeros(b.size, dtype=np.int64)
        return b, self.encode(ix2, iy2, k2, sb, flag2, st2), ix2, iy2, k2, sb, flag2, st2

    def _start_successors(self, pose: FloatArray, flag: int, st: int, sj: int) -> tuple[IntArray, ...]:
        """Steps from an off-grid start sole: the body-frame samples, snapped to the grid (3×3), checked."""
        S = self.lat.samples[sj]
        c, s = math.cos(pose[2]), math.sin(pose[2])
        wx, wy = pose[0] + c * S[:, 0] - s * S[:, 1], pose[1] + s * S[:, 0] + c * S[:, 1]
        k = np.rint((pose[2] + S[:, 2]) / self.dth).astype(np.int64) % self.K
        bi = np.rint(wx / self.h).astype(np.int64) - self.i0
        bj = np.rint(wy / self.h).astype(np.int64) - self.j0
        nb = np.array([(a, b) for a in (-1, 0, 1) for b in (-1, 0, 1)])
        ix = (bi[:, None] + nb[None, :, 0]).ravel()
        iy = (bj[:, None] + nb[None, :, 1]).ravel()
        kk = np.repeat(k, 9)
        inb = (ix >= 0) & (ix < self.NX) & (iy >= 0) & (iy < self.NY)
        ix, iy, kk = ix[inb], iy[inb], kk[inb]
        code = (ix * self.NY + iy) * self.K + kk
        _, first = np.unique(code, return_index=True)
        ix, iy, kk = ix[first], iy[first], kk[first]
        # the grid heading nearest to the start heading plus the sample turn, unwrapped near the start
        th = pose[2] + np.arctan2(np.sin(kk * self.dth - pose[2]), np.cos(kk * self.dth - pose[2]))
        P = np.column_stack([(ix + self.i0) * self.h, (iy + self.j0) * self.h, th])
        ok, flag2, st2 = self._check(pose, flag, st, sj, P)
        ix, iy, kk, flag2, st2 = ix[ok], iy[ok], kk[ok], flag2[ok], st2[ok]
        sjv = np.full(ix.size, sj, dtype=np.int64)
        return (np.zeros(ix.size, dtype=np.int64), self.encode(ix, iy, kk, sj, flag2, st2), ix, iy, kk, sjv, flag2, st2)

    # ------------------------------------------------------------ goal
    def _stance_error(self, a: FloatArray, b: FloatArray) -> tuple[FloatArray, FloatArray]:
        """Goal error of stances (a = earlier sole, b = later), as :func:`stepopt.planner.verify.goal_error`."""
        mx, my = 0.5 * (a[:, 0] + b[:, 0]), 0.5 * (a[:, 1] + b[:, 1])
        th = a[:, 2] + 0.5 * np.arctan2(np.sin(b[:, 2] - a[:, 2]), np.cos(b[:, 2] - a[:, 2]))
        e_th = np.abs(np.arctan2(np.sin(th - self.goal[2]), np.cos(th - self.goal[2])))
        return np.hypot(mx - self.goal[0], my - self.goal[1]), e_th

    def closings(
        self,
        key: int,
        poses: FloatArray | None = None,
        flags: IntArray | None = None,
        max_cost: int = 2,
        region: bool = True,
    ) -> list[tuple[int, list[tuple[int, FloatArray]]]]:
        """Ways to end the plan right after state ``key``, cheapest first: ``(steps, [(foot, pose), …])``.

        A lattice successor whose stance with ``key`` is within the goal region (``region``; the
        successors ``poses``/``flags`` of :meth:`successors`, computed when not given), the sole
        mirrored through the goal midpoint (one step, exact), the nominal goal stance (two steps,
        exact). The last step is never a stride over a bar.
        """
        si, pose, flag, st = self.pose_of(key)
        sj = 1 - si
        out: list[tuple[int, list[tuple[int, FloatArray]]]] = []
        g = self.goal
        if region and math.hypot(pose[0] - g[0], pose[1] - g[1]) > self.region_r:
            region = False  # no stance with this footprint has its midpoint within goal_xy of the goal
        if region:
            if poses is None or flags is None:
                _, poses, flags, _, _ = self.successors(key)
            if poses.size:
                exy, eth = self._stance_error(np.broadcast_to(pose, poses.shape), poses)
                hit = np.nonzero((exy <= self.p.goal_xy) & (eth <= self.p.goal_theta) & (flags != AFTER))[0]
                if hit.size:
                    i = int(hit[np.argmin(exy[hit])])
                    out.append((1, [(sj, poses[i].copy())]))
        th_g = pose[2] + wrap_angle(g[2] - pose[2])
        mirrored = np.array([2 * g[0] - pose[0], 2 * g[1] - pose[1], pose[2] + 2 * wrap_angle(g[2] - pose[2])])
        if self._box_ok(pose, sj, mirrored):
            ok, fl, _ = self._check(pose, flag, st, sj, mirrored[None])
            if ok[0] and fl[0] != AFTER and self._at_goal(pose, mirrored):  # (|Δθ| > π/2 would double past π)
                out.append((1, [(sj, mirrored)]))
        if max_cost < 2 or out:
            return out
        c, s = math.cos(g[2]), math.sin(g[2])
        nominal = [
            np.array([g[0] - s * SIGN[side] * self.w2, g[1] + c * SIGN[side] * self.w2, th_g]) for side in (sj, si)
        ]
        if not self._box_ok(pose, sj, nominal[0]):
            return out
        ok, fl, st1 = self._check(pose, flag, st, sj, nominal[0][None])
        if ok[0]:
            ok2, fl2, _ = self._check(nominal[0], int(fl[0]), int(st1[0]), si, nominal[1][None])
            if ok2[0] and fl2[0] != AFTER and self._at_goal(nominal[0], nominal[1]):
                out.append((2, [(sj, nominal[0]), (si, nominal[1])]))
        return out

    def _box_ok(self, support: FloatArray, sj: int, pose: FloatArray) -> bool:
        """A necessary condition of :meth:`_check` in plain floats: the step from ``support`` to ``pose`` of foot
        ``sj`` is inside the box bounds and the coupled reach (with the crossing reach where bars may be
        crossed)."""
        b = self.bounds
        c, s = math.cos(support[2]), math.sin(support[2])
        ex, ey = pose[0] - support[0], pose[1] - support[1]
        dx, dy = c * ex + s * ey, -s * ex + c * ey
        dth = math.remainder(pose[2] - support[2], 2.0 * math.pi)
        sgn = SIGN[sj]
        reach = b.dx_max_crossing if self.nb else b.dx_max
        t = 1e-9
        if not (b.dx_min - t <= dx <= reach + t and b.width_min - t <= sgn * dy <= b.width_max + t):
            return False
        lo, hi = (-b.dtheta_in, b.dtheta_out) if sj == 0 else (-b.dtheta_out, b.dtheta_in)
        if not lo - t <= dth <= hi + t:
            return False
        return not b.coupled or dx / reach + (sgn * dy - b.width_nominal) / (b.width_max - b.width_nominal) <= 1 + t

    def _at_goal(self, a: FloatArray, b: FloatArray) -> bool:
        """Whether the stance of soles ``a`` then ``b`` is within the goal tolerances."""
        exy, eth = self._stance_error(a[None], b[None])
        return bool(exy[0] <= self.p.goal_xy + 1e-9 and eth[0] <= self.p.goal_theta + 1e-9)

    def _close(self, key: int, gk: float, hk: float, poses: FloatArray, flags: IntArray) -> None:
        """Offer the cheapest closing of state ``key`` that can still improve the plan (``h`` bounds its cost)."""
        if hk > 2 or gk + 1 >= self.best.g:
            return
        found = self.closings(key, poses, flags, max_cost=1 if gk + 2 >= self.best.g else 2, region=hk <= 1)
        if found:
            self._offer(gk + found[0][0], key, found[0][1])

    def _offer(self, g: float, parent: int, tail: list[tuple[int, FloatArray]]) -> None:
        if g < self.best.g:
            self.best = _Goal(g, parent, tail)

    # ------------------------------------------------------------ ARA*
    def start_keys(self) -> list[int]:
        """The start states: the start sole of the foot that does not step first (either, if not fixed)."""
        if not self.starts:
            firsts = [self.first] if self.first else ["left", "right"]
            for n, f in enumerate(firsts):
                si = 1 if f == "left" else 0  # the support: the other foot
                self.starts[-(n + 1)] = (si, self.scene.start_pose(SIDE_NAMES[si]).astype(float), self._start_status())
        return sorted(self.starts, reverse=True)

    def run(self) -> SearchResult:
        """ARA* from the start states (module docstring); the result says what was found or why not."""
        p = self.p
        starts = []
        for key in self.start_keys():
            si, pose, _, _ = self.pose_of(key)
            hh, tt = self.heuristic(pose[0:1], pose[1:2], pose[2:3], si, NORMAL)
            self.ho[key] = float(self._order[0])
            starts.append((key, float(hh[0]), float(tt[0])))
        if all(not math.isfinite(hk) for _, hk, _ in starts):
            proof = "enclosed" if self.field_p.enclosed else "relaxed"
            where = (
                (
                    "no footstep sequence reaches it: the goal lies in a region the soles cannot enter or leave "
                    "(relaxed reachability)"
                )
                if proof == "enclosed"
                else (
                    f"no footstep sequence reaches it within {p.padding} m of the start and goal "
                    f"(and {p.detour} m of the obstacles there; relaxed reachability)"
                )
            )
            return self._result("unreachable", [], f"goal unreachable: {where}", proof=proof)
        l_, r_ = self.scene.left, self.scene.right
        exy, eth = self._stance_error(r_[None], l_[None])
        if exy[0] <= p.goal_xy and eth[0] <= p.goal_theta:
            return self._result("found", [], "the start stance is at the goal", epsilon=1.0)

        eps = p.epsilon
        self.open: list[tuple[float, float, int]] = []
        self.lb: list[tuple[float, int]] = []
        # the lower bound min(g + h) over OPEN ∪ INCONS: with the guide, h is far below the order and the bound
        # would neither stop the search nor bound the result (epsilon = inf), so it is not kept
        self.track_bound = p.guide <= 0.0
        self.closed: set[int] = set()
        self.incons: set[int] = set()
        self.expanded_g: dict[int, float] = {}
        for key, hk, tk in starts:
            if math.isfinite(hk):
                self.g[key], self.hv[key], self.ht[key] = 0.0, hk, tk
                heapq.heappush(self.open, (eps * self.ho[key], tk, key))
                heapq.heappush(self.lb, (hk, key))
        found_eps = float("inf")
        first_found: float | None = None
        budget_hit = False
        while True:
            budget_hit = self._improve(eps, first_found)
            if self.best.g < float("inf"):
                found_eps = eps
                if first_found is None:
                    first_found = time.perf_counter()
            if budget_hit or self.best.g == float("inf") or not p.anytime or eps <= 1.0:
                break
            if self.best.g <= self._lower_bound():
                found_eps = 1.0
                break
            if time.perf_counter() - first_found > p.improve_time:  # type: ignore[operator]
                break
            eps = max(1.0, eps - p.epsilon_step)
            keys = {k for _, _, k in self.open if k not in self.closed} | self.incons
            self.open = [(self._gval(k) + eps * self.ho[k], self.ht[k], k) for k in keys]
            heapq.heapify(self.open)
            self.closed.clear()
            self.incons.clear()
        if self.best.g < float("inf"):
            lower = self._lower_bound()
            bound = min(found_eps, self.best.g / lower) if lower > 0 else found_eps
            if p.guide > 0.0:
                bound = math.inf  # the order was not the bound's: no suboptimality bound
            steps = self._path(self.best.parent, self.best.tail)
            return self._result("found", steps, f"{len(steps)} steps found", epsilon=max(bound, 1.0))
        if budget_hit:
            near = min(self.hv, key=lambda k: (self.hv[k], self.ht[k])) if self.hv else None
            steps = self._path(near, []) if near is not None and near >= 0 else []
            why = "node budget" if self.expanded >= p.max_expansions else "time budget"
            return self._result(
                "budget",
                steps,
                f"{why} exhausted after {self.expanded} expansions without reaching "
                f"the goal (increase SearchParams.max_expansions / time_budget)",
            )
        return self._result(
            "unreachable",
            [],
            f"goal unreachable: every lattice state within {p.padding} m of "
            f"the start and goal (and {p.detour} m of the obstacles there) was explored "
            f"({self.expanded} states) without reaching it",
            proof="lattice",
        )

    def _gval(self, key: int) -> float:
        """Cost so far [steps] of a reached state."""
        if key < 0 or not self.dense:
            return self.g[key]
        return float(self.gd[key]) - 1.0

    def _lower_bound(self) -> float:
        """``min (g + h)`` over the states reached and not expanded since: a lower bound on the fewest steps.

        (ARA*'s ``min over OPEN ∪ INCONS``; stale heap entries are dropped on the way; 0 when not tracked.)
        """
        if not self.track_bound:
            return 0.0
        lb = self.lb
        while lb:
            v, key = lb[0]
            gk = self._gval(key)
            if abs(v - (gk + self.hv[key])) < 1e-9 and self.expanded_g.get(key, math.inf) > gk:
                return v
            heapq.heappop(lb)
        return math.inf

    def _improve(self, eps: float, first_found: float | None) -> bool:
        """Expand until the goal's cost is at most the least key (ARA*'s ImprovePath) or at most ``ε`` times
        the lower bound; True on budget.

        Keys are ``f = g + ε h``; ties go to the state whose virtual centre is nearest the goal. Up to
        ``batch`` states whose keys are within ``batch_slack`` of the least are expanded together.
        """
        p = self.p
        open_, closed = self.open, self.closed
        heappop = heapq.heappop
        while open_:
            f, _, key = open_[0]
            if key in closed:
                heappop(open_)
                continue
            if self.best.g <= f:
                return False
            if self.best.g < math.inf and self.best.g <= eps * self._lower_bound():
                return False
            cap = min(f + p.batch_slack, self.best.g - 1e-9)
            batch: list[int] = []
            while open_ and len(batch) < p.batch:
                f1, _, k1 = open_[0]
                if f1 > cap:
                    break
                heappop(open_)
                if k1 not in closed:
                    closed.add(k1)
                    batch.append(k1)
            self.expanded += len(batch)
            if self.expanded >= p.max_expansions:
                return True
            now = time.perf_counter()
            if now - self.t0 > p.time_budget:
                return True
            if first_found is not None and now - first_found > p.improve_time:
                return True
            grid = [k1 for k1 in batch if k1 >= 0]
            for k1 in batch:
                if k1 < 0:
                    si, pose, flag, st = self.pose_of(k1)
                    self._relax([k1], self._start_successors(pose, flag, st, 1 - si), eps)
            if grid:
                self._relax(grid, self._expand(np.array(grid, dtype=np.int64)), eps)
        return False

    def _relax(self, parents: list[int], succ: tuple[IntArray, ...], eps: float) -> None:
        """Offer the closings of the expanded ``parents`` and push their successors ``succ`` (:meth:`_expand`)
        whose cost so far improves."""
        b, keys, ix2, iy2, k2, sj2, flag2, _ = succ
        gpar = [self._gval(k1) for k1 in parents]
        self.expanded_g.update(zip(parents, gpar))
        hv = self.hv
        g0, g1, r2 = self.goal[0], self.goal[1], self.close_r**2
        for n, k1 in enumerate(parents):
            gk = gpar[n]
            if hv[k1] > 2 or gk + 1 >= self.best.g:
                continue
            _, pose, _, _ = self.pose_of(k1)
            if (pose[0] - g0) ** 2 + (pose[1] - g1) ** 2 > r2:
                continue
            sel = np.nonzero(b == n)[0]
            poses = np.column_stack([(ix2[sel] + self.i0) * self.h, (iy2[sel] + self.j0) * self.h, k2[sel] * self.dth])
            self._close(k1, gk, hv[k1], poses, flag2[sel])
        if keys.size == 0:
            return
        h, tie, order = self._heuristic_grid(ix2, iy2, k2, sj2, flag2)
        g2 = np.asarray(gpar)[b] + 1.0
        keep = np.isfinite(h)
        if len(parents) > 1:  # the same state reached from several parents: keep the cheapest
            o = np.lexsort((g2, keys))
            ko = keys[o]
            first = np.ones(ko.size, dtype=bool)
            first[1:] = ko[1:] != ko[:-1]
            o = o[first & keep[o]]
        else:
            o = np.nonzero(keep)[0]
        keys, g2, h, tie, order, b = keys[o], g2[o], h[o], tie[o], order[o], b[o]
        if self.dense:
            old = self.gd[keys]
            better = (old == 0) | (old > g2 + 1.0)
            keys, g2, h, tie, order, b = keys[better], g2[better], h[better], tie[better], order[better], b[better]
            self.gd[keys] = g2 + 1.0
            klist = keys.tolist()
        else:
            g = self.g
            cheaper = [i for i, (kk, gg) in enumerate(zip(keys.tolist(), g2.tolist())) if g.get(kk, math.inf) > gg]
            keys, g2, h = keys[cheaper], g2[cheaper], h[cheaper]
            tie, order, b = tie[cheaper], order[cheaper], b[cheaper]
            klist = keys.tolist()
            g.update(zip(klist, g2.tolist()))
        if not klist:
            return
        self.generated += len(klist)
        tl, hl = tie.tolist(), h.tolist()
        pk = np.asarray(parents, dtype=np.int64)[b].tolist()
        self.parent.update(zip(klist, pk))
        hv.update(zip(klist, hl))
        self.ht.update(zip(klist, tl))
        order = np.maximum(order, 1.0)  # a state that is not a plan's end needs one step more at least
        self.ho.update(zip(klist, order.tolist()))
        open_, closed, incons = self.open, self.closed, self.incons
        heappush = heapq.heappush
        if self.track_bound:
            lb = self.lb
            for kk, v in zip(klist, (g2 + h).tolist()):
                heappush(lb, (v, kk))
        for kk, ff, tt in zip(klist, (g2 + eps * order).tolist(), tl):
            if kk in closed:
                if eps <= 1.0:  # A*: re-open (batches may expand a state before its cheapest parent)
                    closed.discard(kk)
                    heappush(open_, (ff, tt, kk))
                else:
                    incons.add(kk)
            else:
                heappush(open_, (ff, tt, kk))

    # ------------------------------------------------------------ output
    def _start_status(self) -> int:
        """Bar statuses of the start stance: on one side of a bar (both soles wholly), else blocked."""
        if not self.nb:
            return 0
        codes = self._bar_codes(np.array([self.scene.left, self.scene.right]), margin=0.0)
        st = 0
        for b in range(self.nb):
            a, c = int(codes[b, 0]), int(codes[b, 1])
            code = SIDE_POS if a == c == 1 else SIDE_NEG if a == c == -1 else BLOCKED
            st += code * 5**b
        return st

    def _path(self, last: int, tail: list[tuple[int, FloatArray]]) -> list[Footstep]:
        chain = []
        key = last
        while key >= 0:
            chain.append(key)
            key = self.parent[key]
        chain.append(key)
        chain.reverse()
        _, pose0, _, st0 = self.pose_of(chain[0])
        states = [self.pose_of(k) for k in chain[1:]]
        items = [(s, pz, st) for s, pz, _, st in states] + [(s, pz, -1) for s, pz in tail]
        out: list[Footstep] = []
        th_prev = float(pose0[2])
        crossings: list[tuple[int, int]] = []
        st_prev = st0
        for i, (s, pz, st) in enumerate(items):
            th = th_prev + wrap_angle(float(pz[2]) - th_prev)
            out.append(Footstep(SIDE_NAMES[s], float(pz[0]), float(pz[1]), th))
            th_prev = th
            if st >= 0:
                for b in range(self.nb):
                    was, now = (st_prev // 5**b) % 5, (st // 5**b) % 5
                    if was in (SIDE_NEG, SIDE_POS) and now in (CROSSED_NEG, CROSSED_POS):
                        crossings.append((self.cross_idx[b], i))
                st_prev = st
        self._crossings = tuple(crossings)
        return out

    def _result(
        self, status: Status, steps: list[Footstep], reason: str, epsilon: float = float("inf"), proof: str = ""
    ) -> SearchResult:
        err = (float("nan"), float("nan"))
        if steps or status == "found":
            feet = [self.scene.left, self.scene.right] + [f.pose for f in steps]
            e = self._stance_error(feet[-2][None], feet[-1][None])
            err = (float(e[0][0]), float(e[1][0]))
        return SearchResult(
            status,
            tuple(steps),
            getattr(self, "_crossings", ()),
            self.expanded,
            self.generated,
            1e3 * (time.perf_counter() - self.t0),
            reason,
            epsilon,
            err,
            proof,
        )
