"""The global fallback: the footstep search's plan as the seed of the local NLP (issue 12).

The NLP is local: a cold plan seeded along a stance path goes the way that path goes, and a
trap (a U-shaped wall, a gap off the straight line, a zigzag) leaves it in a local minimum. When
the stance-path seeds give no verified plan, :class:`GlobalSeeder` runs the lattice search of
:mod:`stepopt.footsteps.search` from the stance the committed steps leave: its plan is a feasible
point of the NLP at the goal (every footprint exact-checked with a clearance), with its step
count, the bars it strides over and each footprint's side of them, so the NLP only improves it.
When the search proves that no footstep sequence exists (the goal or the start enclosed, or no
path inside the search region), the planner answers ``infeasible`` at once, with that proof.
"""

from __future__ import annotations

import threading
from collections.abc import Hashable
from dataclasses import replace
from typing import TYPE_CHECKING

import numpy as np

from stepopt.errors import InfeasibleError
from stepopt.planner.config import PlannerConfig
from stepopt.planner.formulate import Request, unwrap_goal, with_crossings
from stepopt.planner.seed import Seed
from stepopt.scene import Scene

if TYPE_CHECKING:  # the search pulls SciPy's image and graph modules (0.6 s): imported on first use
    from stepopt.footsteps.search import FootstepSearch, SearchParams, SearchResult


_SEARCHES: dict[Hashable, FootstepSearch] = {}
_LOCK = threading.Lock()


def shared_search(config: PlannerConfig, params: SearchParams | None = None) -> FootstepSearch:
    """The footstep search of this process for ``config``'s step bounds and margins and ``params`` (default:
    ``SearchParams`` with ``config.global_epsilon``): one per process, so that every planner (one per
    client in the service) shares its lattice and tables (0.3 s to build)."""
    from stepopt.footsteps.search import FootstepSearch, SearchParams

    params = params or SearchParams(epsilon=config.global_epsilon)
    key = (config.bounds, config.margins, params)
    with _LOCK:
        if key not in _SEARCHES:
            _SEARCHES[key] = FootstepSearch(config.bounds, config.margins, params)
        return _SEARCHES[key]


class GlobalSeeder:
    """The footstep search of one planner (the process's :func:`shared_search`; its tables are built by
    :meth:`prepare` or on first use).

    Args:
        config: Planner parameters (step bounds, margins).
        params: Search parameters (its time budget is capped by the call's; default: ``SearchParams`` with
            ``config.global_epsilon``).
    """

    def __init__(self, config: PlannerConfig, params: SearchParams | None = None) -> None:
        self.config = config
        self._params = params
        self._search: FootstepSearch | None = None
        self.last: SearchResult | None = None
        """The last search's result (for diagnostics)."""
        self.runs = 0
        """How many searches ran (a plan was seeded by the search when this grew during its call)."""

    @property
    def search(self) -> FootstepSearch:
        """The search (its lattice and tables are built on its first run, then kept)."""
        if self._search is None:
            self._search = shared_search(self.config, self._params)
        return self._search

    def prepare(self) -> None:
        """Build the search's lattice and tables now (about 0.3 s once per process), not in a call."""
        search = self.search
        with _LOCK:
            search.prepare()

    def seed(self, req: Request, budget_s: float) -> tuple[Request, Seed] | None:
        """The search's plan as ``(request crossing its bars, seed)``; ``None`` when its budget ran out.

        Raises:
            InfeasibleError: the search proved there is no footstep plan (the reason gives the proof).
        """
        from stepopt.footsteps.seed import seed_from_search

        scene = _from_committed_stance(req)
        problem = self.search.problem(scene, first=req.next_side())
        problem.p = replace(problem.p, time_budget=max(min(problem.p.time_budget, budget_s), 1e-3))
        result = problem.run()
        self.last = result
        self.runs += 1
        if result.status == "unreachable":
            raise InfeasibleError(f"no footstep plan exists ({result.proof or 'search'}): {result.reason}")
        if result.status != "found" or not result.footsteps:
            return None
        fs = seed_from_search(result, scene)
        k = req.k
        req2 = with_crossings(req, [s.obstacle for s in fs.strides], self.config)
        poses = np.vstack([req.committed_poses, fs.poses])
        sides = []
        for c in req2.crossed:
            stride = next(s for s in fs.strides if s.obstacle == c.obstacle)
            sig = np.concatenate([np.full(k, stride.sides[0]), stride.sides])
            sides.append(sig)
        strides = tuple(k + next(s.step for s in fs.strides if s.obstacle == c.obstacle) for c in req2.crossed)
        goal = unwrap_goal(req.goal, float(fs.goal_heading))
        return req2, Seed(poses, goal, tuple(sides), strides)


def _from_committed_stance(req: Request) -> Scene:
    """The scene started from the stance the committed steps leave (the search plans from there)."""
    feet = {"left": req.scene.left, "right": req.scene.right}
    for c in req.committed:
        feet[c.side] = c.pose
    return replace(
        req.scene,
        left=np.asarray(feet["left"], dtype=float),
        right=np.asarray(feet["right"], dtype=float),
        first=req.next_side(),
    )
