"""The fewest steps that reach the goal: one search, shared by the footstep and whole-body planners.

Success is not monotonic in the step count (every count starts from its own laid
sequence), so the search tries counts upward from an estimate ``n0`` (``n0 … n0+5``, then
geometrically by 1.4), stops when more steps no longer bring the stance closer to the goal
(the goal is blocked), then tries fewer steps while they still reach it (the estimate is not
a strict lower bound): one at a time, or by bisection down to a lower bound when one is given
(an over-estimate of 10 steps costs 3–4 solves instead of 10). A fresh plan must reach the goal
with room to spare (``reached``); when none does but one reaches it within the tolerance
(``acceptable``), that one is returned rather than refusing a plan the planner promises.
"""

from __future__ import annotations

import math
from collections.abc import Callable
from typing import TypeVar

from stepopt.errors import InfeasibleError, PlanningTimeout

A = TypeVar("A")

NOTHING_VERIFIED = "no verified plan found: "
"""How the reason of an :class:`InfeasibleError` starts when no attempt passed the exact check."""


def search_step_count(
    attempt: Callable[[int], A],
    n0: int,
    n_max: int,
    reached: Callable[[A], bool],
    error: Callable[[A], float],
    time_left_ms: Callable[[], float],
    fewer: bool = True,
    describe: Callable[[int, A], str] = lambda m, a: str(m),
    verified: Callable[[A], bool] = lambda a: True,
    acceptable: Callable[[A], bool] | None = None,
    budget_ms: float = math.nan,
    tried_before: list[str] | None = None,
    lower: int | None = None,
    give_up: int | None = None,
    stall: int | None = None,
    progress: Callable[[A], float] | None = None,
    short_by: Callable[[A], int] | None = None,
) -> A:
    """The attempt with the fewest steps for which ``reached`` holds.

    Args:
        attempt: Solve (and verify) with ``m`` steps.
        n0: First count tried.
        n_max: Largest count.
        reached: The attempt reaches the goal as a fresh plan must.
        error: Its distance to the goal (``inf`` when unverified), to see whether more steps help.
        time_left_ms: The call's budget left [ms].
        fewer: Try fewer than the first count that reaches.
        describe: Why an attempt failed, for the error message.
        verified: The attempt passed the exact check.
        acceptable: Within the tolerance the planner promises (a fallback when none is ``reached``).
        budget_ms: The budget, for the timeout's message.
        tried_before: What the call tried before the search (for the timeout's message).
        lower: A count no plan can do with less (e.g. the straight line's body motion): when given,
            fewer steps are searched by bisection between it and the first count that reaches
            (``log₂`` solves instead of one per step); else one step fewer at a time.
        give_up: Stop after this many first counts without a verified plan (the seeds fail whatever the
            count; :class:`InfeasibleError` then starts with :data:`NOTHING_VERIFIED`, and the caller's
            fallback runs sooner); ``None``: the whole ascent.
        stall: Stop when, over this many counts in a row, none reached the goal and none after the first came
            20 % closer to it than the first (``progress``): the plans stop short of the goal or turn too
            little, a local minimum the caller's fallback may avoid; ``None``: the whole ascent.
        progress: How far an attempt ends from the goal for ``stall`` (``inf`` when unverified; default
            ``error``), e.g. with the heading error weighted in.
        short_by: For a verified attempt that does not reach, at least how many more steps it needs (e.g. its
            distance and turn to the goal over one step's reach): the ascent skips the counts below (the
            search for fewer steps comes back to them if the count it lands on reaches).

    Raises:
        InfeasibleError: no count reaches the goal (the message gives the closest verified plan).
        PlanningTimeout: the budget ran out first.
    """
    tried: dict[int, A] = {}
    order: list[str] = []

    def run(m: int) -> A | None:
        if m not in tried:
            if time_left_ms() <= 0.0:
                return None
            tried[m] = attempt(m)
            order.append(f"{m} steps")
        return tried[m]

    candidates = list(range(max(n0, 1), max(n0, 1) + 6))
    while candidates[-1] < n_max:
        candidates.append(min(n_max, int(math.ceil(candidates[-1] * 1.4))))
    candidates = [m for m in candidates if m <= n_max] or [n_max]
    best_m: int | None = None
    best_err = math.inf
    timed_out = False
    unverified = 0  # consecutive attempts without a verified plan, none verified before
    far: list[float] = []  # progress of each count tried
    i, queue = -1, list(candidates)
    while queue:
        m = queue.pop(0)
        i += 1
        a = run(m)
        if a is None:
            timed_out = True
            break
        if reached(a):
            best_m = m
            break
        if short_by is not None and verified(a) and queue:
            target = min(m + max(1, short_by(a)), n_max)
            queue = [target] + [c for c in queue if c > target]
        unverified = unverified + 1 if not verified(a) and unverified == i else unverified
        if give_up is not None and unverified >= give_up:
            break  # the seeds of this search fail at every count: the caller's fallback is the better bet
        far.append((progress or error)(a))
        if stall is not None and len(far) >= stall and min(far[-stall + 1 :]) > 0.8 * far[-stall]:
            break  # more steps stopped bringing the plans closer: the caller's fallback is the better bet
        err = error(a)
        if i >= 6 and not err < 0.8 * best_err:
            break  # more steps no longer bring the stance closer: the goal is blocked
        best_err = min(best_err, err)
    if best_m is not None and fewer:
        best_m = _fewest(run, reached, best_m, lower, tried)
    if best_m is not None:
        return tried[best_m]
    if acceptable is not None:
        ok = [m for m, a in tried.items() if acceptable(a)]
        if ok:
            return tried[min(ok)]
    if timed_out:
        raise PlanningTimeout(budget_ms, [*(tried_before or []), *order])
    done = [a for a in tried.values() if verified(a)]
    if done:
        a = min(done, key=error)
        raise InfeasibleError(
            f"goal not reachable with up to {max(tried)} steps: the best verified plan ends "
            f"{error(a):.3f} m from the goal (obstacles or step bounds block it)"
        )
    last = [describe(m, a) for m, a in list(tried.items())[-3:]]
    raise InfeasibleError(NOTHING_VERIFIED + ("; ".join(last) or "no solve ran"))


def _fewest(
    run: Callable[[int], A | None], reached: Callable[[A], bool], best: int, lower: int | None, tried: dict[int, A]
) -> int:
    """The fewest steps that reach below ``best`` (which does): success is taken as monotonic here, so
    the counts already tried and not reached bound the search from below."""
    below = [m for m, a in tried.items() if m < best and not reached(a)]
    if lower is None:
        lo = max(below, default=0)
        while best - 1 > lo:
            a = run(best - 1)
            if a is None or not reached(a):
                break
            best -= 1
        return best
    lo = max([lower - 1, *below])
    while best - lo > 1:
        mid = best - 1 if best - lo <= 3 else (lo + best) // 2
        a = run(mid)
        if a is None:
            break
        if reached(a):
            best = mid
        else:
            lo = mid
    return best
